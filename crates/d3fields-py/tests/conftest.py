"""Shared scenes for the d3fields binding tests."""

from __future__ import annotations

import os
from typing import Any, Generator, List, Tuple

import numpy as np
import pytest

import d3fields
from d3fields.synthetic import Tabletop, corner_cameras

@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[Any]) -> Generator[None, Any, None]:
    """In CI (`CI` set), a skip is a failure: everything the suite needs,
    torch and transformers for the model tests included, `make test`
    installs (requirements-test.txt)."""
    outcome = yield
    report = outcome.get_result()
    if os.environ.get("CI") and report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        report.outcome = "failed"
        report.longrepr = f"skipped in CI (make test installs everything the suite needs): {reason}"


# The golden scene: keep in step with examples/golden.rs.
GOLDEN = dict(channels=8, seed=7, width=80, height=60, f=75.0, distance=0.8, height_m=0.6, grid_rows=6, grid_cols=8)
GOLDEN_BOUNDS = np.array([[-0.3, -0.3, -0.05], [0.3, 0.3, 0.15]], dtype=np.float32)
GOLDEN_STEP = 0.025


def tabletop_views(simd: str | None = None) -> Tuple[d3fields.Field, List[d3fields.View]]:
    """The golden tabletop seen by the four corner cameras, and its field."""
    g = GOLDEN
    scene = Tabletop(g["channels"], g["seed"])
    cams = corner_cameras(g["width"], g["height"], g["f"], g["distance"], g["height_m"])
    views = [scene.render(c, g["grid_rows"], g["grid_cols"], True) for c in cams]
    return d3fields.Field(views, simd=simd), views


@pytest.fixture(scope="session")
def tabletop() -> Tuple[d3fields.Field, List[d3fields.View]]:
    return tabletop_views()


@pytest.fixture(scope="session")
def tabletop_scalar() -> Tuple[d3fields.Field, List[d3fields.View]]:
    return tabletop_views("scalar")


def plane_view(depth_m: float = 1.0, size: Tuple[int, int] = (12, 16), channels: int = 4) -> d3fields.View:
    """A camera at the origin (identity pose) looking along +z at the wall
    z = depth_m: constant depth, constant features, every label 1 of M = 2."""
    h, w = size
    cam = d3fields.Camera(20.0, 20.0, (w - 1) / 2, (h - 1) / 2, w, h, np.eye(4))
    depth = np.full((h, w), depth_m, dtype=np.float32)
    feats = np.broadcast_to(np.arange(1, channels + 1, dtype=np.float32), (h // 2, w // 2, channels))
    masks = np.ones((h, w), dtype=np.uint16)
    return d3fields.View(cam, depth, np.ascontiguousarray(feats), masks, num_instances=2)


@pytest.fixture()
def plane() -> d3fields.View:
    return plane_view()


@pytest.fixture(scope="session")
def tiny_model_folders(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The tiny random-weight Dinov2 / Grounding DINO / SAM folders of
    tiny_models.py, written once per session ({"dinov2", "detector", "sam"})."""
    pytest.importorskip("torch", reason="needs torch and transformers (pip install -r crates/d3fields-py/requirements-test.txt)")
    pytest.importorskip("transformers", reason="needs torch and transformers (pip install -r crates/d3fields-py/requirements-test.txt)")
    import tiny_models

    return tiny_models.write_all(tmp_path_factory.mktemp("models"))
