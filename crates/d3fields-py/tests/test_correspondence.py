"""Goal-image correspondence (Eq. 7) against numpy."""

import numpy as np
import pytest

import d3fields


def softmax_points(goal_feats: np.ndarray, width: int, height: int, desc: np.ndarray, scale: float):
    h, w, c = goal_feats.shape
    ii, jj = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    centres = np.stack([(jj + 0.5) * width / w - 0.5, (ii + 0.5) * height / h - 0.5], axis=-1).reshape(-1, 2)
    alpha = np.linalg.norm(goal_feats.reshape(-1, 1, c) - desc[None], axis=2)  # (cells, n)
    beta = np.exp(-scale * (alpha - alpha.min(axis=0)))
    beta /= beta.sum(axis=0)
    pts = beta.T @ centres
    spread = np.sqrt(np.sum(beta.T * np.sum((centres[None] - pts[:, None]) ** 2, axis=2), axis=1))
    return pts, beta.max(axis=0), spread


def test_correspondence_matches_numpy() -> None:
    rng = np.random.default_rng(0)
    feats = rng.standard_normal((3, 4, 5)).astype(np.float32)
    goal = d3fields.GoalImage(feats, 40, 30)
    assert goal.cell_center(1, 2) == pytest.approx((24.5, 14.5))
    assert goal.cell_width == pytest.approx(10.0)
    desc = (feats[1, 2] + 0.1 * rng.standard_normal((6, 5))).astype(np.float32)
    out = d3fields.goal_correspondence(goal, desc, scale=3.0)
    pts, conf, spread = softmax_points(feats.astype(np.float64), 40, 30, desc.astype(np.float64), 3.0)
    np.testing.assert_allclose(out["points"], pts, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(out["confidence"], conf, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(out["spread"], spread, rtol=1e-3, atol=1e-3)


def test_correspondence_restricted_to_instance() -> None:
    feats = np.zeros((2, 2, 2), np.float32)
    labels = np.zeros((20, 20), np.uint16)
    labels[10:, 10:] = 3  # cell (1, 1) carries label 3
    goal = d3fields.GoalImage(feats, 20, 20, labels)
    out = d3fields.goal_correspondence(goal, np.zeros((1, 2)), instance=3)
    np.testing.assert_allclose(out["points"][0], [14.5, 14.5], atol=1e-4)


def test_correspondence_errors() -> None:
    goal = d3fields.GoalImage(np.zeros((2, 2, 3)), 20, 20)
    with pytest.raises(ValueError, match=r"`keypoint_descriptors` has shape \(4, 2\), expected \(n, 3\)"):
        d3fields.goal_correspondence(goal, np.zeros((4, 2)))
    with pytest.raises(TypeError, match=r"`goal`: expected a d3fields.GoalImage"):
        d3fields.goal_correspondence("goal", np.zeros((4, 3)))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"`labels` has shape \(20, 19\), expected \(20, 20\)"):
        d3fields.GoalImage(np.zeros((2, 2, 3)), 20, 20, np.zeros((20, 19), np.uint16))
    with pytest.raises(TypeError, match=r"`labels` has dtype float64"):
        d3fields.GoalImage(np.zeros((2, 2, 3)), 20, 20, np.zeros((20, 20)))
    with pytest.raises(ValueError, match=r"grid of at most"):
        d3fields.GoalImage(np.zeros((30, 2, 3)), 20, 20)
