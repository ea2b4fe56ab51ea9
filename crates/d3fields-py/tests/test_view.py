"""View: construction from numpy, conversions, round trips of every array."""

import numpy as np
import pytest

import d3fields
from conftest import plane_view


def camera(h: int = 6, w: int = 8) -> d3fields.Camera:
    return d3fields.Camera(10.0, 10.0, (w - 1) / 2, (h - 1) / 2, w, h, np.eye(4))


def test_round_trip_all_arrays() -> None:
    rng = np.random.default_rng(1)
    depth = rng.uniform(0.5, 1.5, (6, 8)).astype(np.float32)
    feats = rng.standard_normal((3, 4, 5)).astype(np.float32)
    labels = rng.integers(0, 3, (6, 8)).astype(np.uint16)
    color = rng.uniform(0, 1, (6, 8, 3)).astype(np.float32)
    v = d3fields.View(camera(), depth, feats, labels, color=color, num_instances=4)
    assert (v.height, v.width, v.channels, v.num_instances, v.grid_shape) == (6, 8, 5, 4, (3, 4))
    assert v.has_color and v.features_dtype == "float32"
    np.testing.assert_array_equal(v.depth, depth)
    np.testing.assert_array_equal(v.features, feats)
    np.testing.assert_array_equal(v.masks, labels)
    assert v.masks.dtype == np.uint16
    np.testing.assert_array_equal(v.color, color)
    assert v.camera.width == 8
    assert "View(" in repr(v)


def test_float64_int_and_non_contiguous_inputs_are_converted() -> None:
    rng = np.random.default_rng(2)
    depth64 = rng.uniform(0.5, 1.5, (8, 6)).T  # (6, 8), Fortran order, float64
    feats = rng.standard_normal((3, 4, 10))[:, :, ::2]  # non-contiguous float64
    labels = rng.integers(0, 3, (6, 8))  # int64
    v = d3fields.View(camera(), depth64, feats, labels.tolist())
    np.testing.assert_array_equal(v.depth, depth64.astype(np.float32))
    np.testing.assert_array_equal(v.features, feats.astype(np.float32))
    np.testing.assert_array_equal(v.masks, labels.astype(np.uint16))
    assert v.num_instances == labels.max() + 1


def test_probability_masks() -> None:
    probs = np.random.default_rng(3).uniform(0, 1, (3, 4, 2)).astype(np.float32)
    v = d3fields.View(camera(), np.ones((6, 8)), np.zeros((3, 4, 1)), probs)
    assert v.num_instances == 2
    np.testing.assert_array_equal(v.masks, probs)
    assert v.masks.dtype == np.float32


def test_float16_features_are_stored_as_f16() -> None:
    feats = np.random.default_rng(4).standard_normal((3, 4, 2)).astype(np.float16)
    v = d3fields.View(camera(), np.ones((6, 8)), feats, np.zeros((6, 8), np.uint16))
    assert v.features_dtype == "float16"
    np.testing.assert_array_equal(v.features, feats.astype(np.float32))


def test_rendered_view_round_trips_through_numpy(tabletop) -> None:
    """Arrays read out of a rendered view rebuild an identical field."""
    field, views = tabletop
    rebuilt = [d3fields.View(v.camera, v.depth, v.features, v.masks, v.color, v.num_instances) for v in views]
    pts = np.random.default_rng(5).uniform(-0.3, 0.3, (500, 3)).astype(np.float32)
    a = field.query(pts, color=True)
    b = d3fields.Field(rebuilt).query(pts, color=True)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


def test_plane_view_shapes(plane) -> None:
    assert plane.grid_shape == (6, 8) and plane.num_instances == 2
    assert plane_view(channels=2).channels == 2


def test_view_is_immutable(plane) -> None:
    d = plane.depth
    d[:] = 5.0
    assert plane.depth[0, 0] == pytest.approx(1.0)


def test_tabletop_accessors() -> None:
    from d3fields.synthetic import Tabletop

    scene = Tabletop(4, 1)
    assert scene.channels == 4 and scene.table_z == 0.0 and len(scene.boxes) == 3
    lo, hi = scene.boxes[0]
    assert isinstance(lo, tuple) and len(lo) == 3 and all(a < b for a, b in zip(lo, hi))
    moved = scene.with_motion(1, 0.5, (0.01, 0.02, 0.0))
    assert moved.motions[1] == (0.5, (0.01, 0.02, 0.0)) and scene.motions[1] == (0.0, (0.0, 0.0, 0.0))
    p = np.array([[0.1, 0.1, 0.03]])
    np.testing.assert_allclose(moved.world_to_object(1, moved.object_to_world(1, p)), p, atol=1e-12)
    hit = scene.cast([0.0, 0.0, 1.0], [0.0, 0.0, -1.0])
    assert hit is not None and hit[1] == 0 and hit[0] == pytest.approx(1.0)
    assert scene.descriptor(np.zeros((5, 3))).shape == (5, 4)
    assert len(Tabletop.w1(4, 0).boxes) == 4
