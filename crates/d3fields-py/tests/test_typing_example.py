"""The mypy example script runs (its types are checked separately by
`mypy --strict tests/typing_example.py`)."""

import math

import typing_example


def test_typing_example_runs() -> None:
    assert math.isfinite(typing_example.main())
