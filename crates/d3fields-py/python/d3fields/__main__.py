"""``python -m d3fields`` and the ``d3fields`` command: what is installed.

``d3fields --version`` prints one line, ``d3fields <version> (SIMD:
<level>)``, the level being what the extension detected on this CPU
(:func:`d3fields.simd_level`). Without arguments it prints that line, then
the Python, the platform, numpy and the packages of each optional extra with
their installed versions (read from the installed metadata; nothing
optional is imported): what a bug report needs.
"""

from __future__ import annotations

import argparse
import platform
import re
import sys
from importlib import metadata
from typing import Dict, List, Optional, Sequence

import d3fields


def version_line() -> str:
    """``d3fields <version> (SIMD: <level>)``."""
    return f"d3fields {d3fields.__version__} (SIMD: {d3fields.simd_level()})"


def installed(name: str) -> str:
    """``name version``, or ``name not installed``."""
    try:
        return f"{name} {metadata.version(name)}"
    except metadata.PackageNotFoundError:
        return f"{name} not installed"


def extras() -> Dict[str, List[str]]:
    """The packages of each optional extra, from the installed metadata
    (empty when d3fields runs from a source tree without metadata)."""
    try:
        requirements = metadata.requires("d3fields") or []
    except metadata.PackageNotFoundError:
        return {}
    by_extra: Dict[str, List[str]] = {}
    for requirement in requirements:
        extra = re.search(r"extra\s*==\s*['\"]([^'\"]+)['\"]", requirement)
        name = re.match(r"[A-Za-z0-9._-]+", requirement)
        if extra and name:
            by_extra.setdefault(extra.group(1), []).append(name.group(0))
    return by_extra


def report() -> List[str]:
    """The lines ``d3fields`` prints without arguments."""
    lines = [
        version_line(),
        f"python {platform.python_version()} ({platform.python_implementation()}) on {platform.platform()}",
        installed("numpy"),
    ]
    for extra, names in extras().items():
        lines.append(f"extra {extra}: " + ", ".join(installed(n) for n in names))
    return lines


def main(argv: Optional[Sequence[str]] = None) -> int:
    """The command line: ``d3fields [--version]``."""
    parser = argparse.ArgumentParser(
        prog="d3fields",
        description="Print the installed d3fields version, the SIMD level it detected and its environment.",
    )
    parser.add_argument("--version", action="version", version=version_line())
    parser.parse_args(argv)
    print("\n".join(report()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
