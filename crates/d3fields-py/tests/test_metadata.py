"""What the installed wheel says it is (`pip show d3fields`, the wheel's
METADATA): the license and its texts, the Python versions, the optional
extras, the long description and the console script."""

from __future__ import annotations

import re
from importlib import metadata
from pathlib import Path

import d3fields

CRATE = Path(__file__).resolve().parents[1]


def dist_metadata() -> metadata.PackageMetadata:
    return metadata.metadata("d3fields")


def test_version_is_the_extensions() -> None:
    assert metadata.version("d3fields") == d3fields.__version__


def test_license_expression_and_texts_are_shipped() -> None:
    md = dist_metadata()
    assert md["License-Expression"] == "MIT OR Apache-2.0"
    shipped = {Path(f).name for f in md.get_all("License-File") or []}
    assert {"LICENSE-MIT", "LICENSE-APACHE", "NOTICE"} <= shipped, shipped
    files = {Path(str(f)).name: f for f in metadata.files("d3fields") or [] if ".dist-info" in str(f)}
    for name, start in (("LICENSE-MIT", "MIT License"), ("LICENSE-APACHE", "Apache License"), ("NOTICE", "d3fields")):
        assert name in files, sorted(files)
        assert files[name].read_text().lstrip().startswith(start), name


def test_python_versions() -> None:
    md = dist_metadata()
    assert md["Requires-Python"] == ">=3.9"
    minors = sorted(
        int(m.group(1)) for c in md.get_all("Classifier") or [] if (m := re.fullmatch(r"Programming Language :: Python :: 3\.(\d+)", c))
    )
    assert minors and minors[0] == 9, minors
    assert minors == list(range(9, minors[-1] + 1)), f"a gap in the Python classifiers: {minors}"


def test_extras_and_their_requirements() -> None:
    md = dist_metadata()
    assert {"models", "ray"} <= set(md.get_all("Provides-Extra") or [])
    requires = metadata.requires("d3fields") or []
    def of(extra: str) -> set[str]:
        return {r.split(";")[0].strip().split("<")[0].split(">")[0].split("=")[0] for r in requires if re.search(rf"extra\s*==\s*['\"]{extra}['\"]", r)}
    assert {"torch", "transformers", "pillow"} <= of("models")
    assert of("ray") == {"ray"}


def test_long_description_is_the_crate_readme() -> None:
    md = dist_metadata()
    assert md["Description-Content-Type"].startswith("text/markdown")
    readme = (CRATE / "README.md").read_text(encoding="utf-8")
    body = md["Description"] or md.get_payload()  # type: ignore[attr-defined]
    assert body.strip() == readme.strip()


def test_console_script_entry_point() -> None:
    scripts = {ep.name: ep.value for ep in metadata.entry_points(group="console_scripts") if ep.name == "d3fields"}
    assert scripts == {"d3fields": "d3fields.__main__:main"}
