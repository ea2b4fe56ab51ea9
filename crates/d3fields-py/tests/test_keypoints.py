"""Keypoint sampling and farthest-point sampling on the W1 tabletop."""

import numpy as np
import pytest

import d3fields
from d3fields.synthetic import Tabletop, w1_cameras


def w1_field(scene: Tabletop) -> d3fields.Field:
    views = [scene.render(c, 24, 32, False) for c in w1_cameras(320, 240, 300.0)]
    return d3fields.Field(views)


def box_bounds(scene: Tabletop, k: int) -> np.ndarray:
    lo, hi = (np.array(v) for v in scene.boxes[k])
    return np.array([lo - [0.03, 0.03, 0.02], hi + [0.03, 0.03, 0.03]])


def test_keypoints_on_the_instance() -> None:
    scene = Tabletop.w1(32, 3)
    field = w1_field(scene)
    kp = d3fields.sample_keypoints(field, 2, box_bounds(scene, 1))
    assert len(kp) == 100 and kp.instance == 2 and kp.channels == 32
    assert kp.points.shape == (100, 3) and kp.descriptors.shape == (100, 32)
    d, valid = field.geometry(kp.points)
    assert valid.all() and np.abs(d).max() < 0.005
    lo, hi = (np.array(v) for v in scene.boxes[1])
    outside = np.linalg.norm(np.maximum(np.maximum(lo - kp.points, kp.points - hi), 0.0), axis=1)
    assert outside.max() < 0.012
    np.testing.assert_array_equal(kp.descriptors, field.query(kp.points, masks=False)["features"])
    again = d3fields.sample_keypoints(field, 2, box_bounds(scene, 1))
    np.testing.assert_array_equal(again.points, kp.points)


def test_keypoints_errors() -> None:
    scene = Tabletop.w1(8, 3)
    field = w1_field(scene)
    with pytest.raises(ValueError):
        d3fields.sample_keypoints(field, 2, [[5, 5, 5], [5.1, 5.1, 5.1]])
    with pytest.raises(ValueError, match=r"`bounds` has shape \(3,\), expected \(2, 3\)"):
        d3fields.sample_keypoints(field, 2, [0, 0, 0])
    with pytest.raises(TypeError):
        d3fields.sample_keypoints("field", 2, box_bounds(scene, 1))  # type: ignore[arg-type]


def test_farthest_point_sampling() -> None:
    pts = np.random.default_rng(0).uniform(-1, 1, (500, 3)).astype(np.float32)
    idx = d3fields.farthest_point_sampling(pts, 20, seed=1)
    assert idx.shape == (20,) and idx.dtype == np.int64 and len(set(idx.tolist())) == 20
    # Each pick is the farthest from the ones before it.
    chosen = [int(idx[0])]
    for k in range(1, 20):
        dist = np.min(np.linalg.norm(pts[:, None] - pts[chosen][None], axis=2), axis=1)
        assert dist[idx[k]] == pytest.approx(dist.max(), rel=1e-5)
        chosen.append(int(idx[k]))
    assert d3fields.farthest_point_sampling(pts[:3], 10).shape == (3,)
    assert d3fields.farthest_point_sampling(np.zeros((0, 3)), 10).shape == (0,)


def test_keypoints_constructor() -> None:
    kp = d3fields.Keypoints(1, np.zeros((4, 3)), np.ones((4, 2)))
    assert len(kp) == 4 and kp.channels == 2
    with pytest.raises(ValueError, match=r"`descriptors` has shape \(3, 2\), expected \(4, C\)"):
        d3fields.Keypoints(1, np.zeros((4, 3)), np.ones((3, 2)))
