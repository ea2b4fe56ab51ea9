"""The package surface: public names, docstrings on every class, method and
function, and the typed-package marker."""

import inspect
from pathlib import Path

import d3fields
from d3fields import features, models, synthetic


def public(module):
    return [getattr(module, n) for n in module.__all__ if not n.startswith("_")]


def test_every_public_item_is_documented() -> None:
    missing = []
    for module in (d3fields, features, models, synthetic):
        assert module.__doc__, module.__name__
        for obj in public(module):
            if inspect.ismodule(obj) or not (inspect.isclass(obj) or callable(obj)):
                continue
            if not (obj.__doc__ or "").strip():
                missing.append(obj.__name__)
            if inspect.isclass(obj):
                for name, member in vars(obj).items():
                    if name.startswith("_") or not (callable(member) or isinstance(member, (property, staticmethod))
                                                    or type(member).__name__ == "getset_descriptor"):
                        continue
                    if not (getattr(member, "__doc__", None) or "").strip():
                        missing.append(f"{obj.__name__}.{name}")
    assert not missing, f"undocumented: {missing}"


def test_typed_package_ships_stubs() -> None:
    root = Path(d3fields.__file__).parent
    assert (root / "py.typed").exists()
    assert (root / "_core.pyi").exists()


def test_version_and_limits() -> None:
    assert d3fields.__version__.count(".") == 2
    assert d3fields.MAX_VIEWS >= 4
