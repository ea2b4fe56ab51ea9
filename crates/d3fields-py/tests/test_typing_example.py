"""The stubs: the example script runs, it passes `mypy --strict`, and
`stubtest` finds the stubs match the extension (mypy comes with
requirements-test.txt, which `make test` installs)."""

import math
import subprocess
import sys
from pathlib import Path

import pytest

import typing_example

HERE = Path(__file__).parent


def test_typing_example_runs() -> None:
    assert math.isfinite(typing_example.main())


def test_typing_example_passes_mypy_strict() -> None:
    api = pytest.importorskip("mypy.api", reason="needs mypy (pip install -r crates/d3fields-py/requirements-test.txt)")
    stdout, stderr, status = api.run(["--strict", "--no-incremental", str(HERE / "typing_example.py")])
    assert status == 0, stdout + stderr


def test_stubs_match_the_extension() -> None:
    pytest.importorskip("mypy", reason="needs mypy (pip install -r crates/d3fields-py/requirements-test.txt)")
    r = subprocess.run([sys.executable, "-m", "mypy.stubtest", "d3fields._core"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
