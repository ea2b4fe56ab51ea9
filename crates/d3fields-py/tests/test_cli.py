"""`d3fields --version` / `python -m d3fields`: the version and the SIMD
level the extension detected, checked against the installed metadata and,
on Linux x86-64, against the CPU flags the kernel reports."""

from __future__ import annotations

import platform
import shutil
import subprocess
import sys
import sysconfig
from importlib import metadata
from pathlib import Path

import pytest

import d3fields
from d3fields.__main__ import main


def expected_version_line() -> str:
    return f"d3fields {metadata.version('d3fields')} (SIMD: {d3fields.simd_level()})"


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(list(args), capture_output=True, text=True, timeout=120, check=False)


def test_python_m_version_prints_the_installed_version_and_simd_level() -> None:
    r = run(sys.executable, "-m", "d3fields", "--version")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == expected_version_line()


def test_console_script_is_installed_and_agrees() -> None:
    script = shutil.which("d3fields", path=sysconfig.get_path("scripts")) or shutil.which("d3fields")
    assert script, "the d3fields console script is not installed"
    r = run(script, "--version")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == expected_version_line()


def test_report_names_python_numpy_and_every_extra(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == expected_version_line()
    assert lines[1].startswith(f"python {platform.python_version()} ")
    assert lines[2] == f"numpy {metadata.version('numpy')}"
    extras = {line.split(":")[0].removeprefix("extra ") for line in lines[3:]}
    assert {"models", "ray"} <= extras
    ray_line = next(line for line in lines if line.startswith("extra ray:"))
    try:
        ray = f"ray {metadata.version('ray')}"
    except metadata.PackageNotFoundError:
        ray = "ray not installed"
    assert ray in ray_line


def test_unknown_argument_is_a_usage_error() -> None:
    r = run(sys.executable, "-m", "d3fields", "--no-such-flag")
    assert r.returncode == 2
    assert "usage: d3fields" in r.stderr


def test_simd_level_is_what_a_field_picks() -> None:
    camera = d3fields.synthetic.corner_cameras(16, 12, 15.0, 0.8, 0.6)[0]
    view = d3fields.synthetic.Tabletop(4, 1).render(camera, 3, 4)
    assert d3fields.Field([view]).simd == d3fields.simd_level()


@pytest.mark.skipif(
    not (sys.platform == "linux" and platform.machine() == "x86_64"), reason="reads /proc/cpuinfo's x86 flags"
)
def test_simd_level_matches_the_cpu_flags() -> None:
    flags_line = next(line for line in Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("flags"))
    flags = set(flags_line.split(":", 1)[1].split())
    avx2 = {"avx2", "fma", "f16c"} <= flags
    expected = "avx512" if avx2 and "avx512f" in flags else "avx2" if avx2 else "scalar"
    assert d3fields.simd_level() == expected
