"""The reference-camera cost (Eq. 8) against closed form and finite differences."""

import numpy as np
import pytest

import d3fields


def cam() -> d3fields.Camera:
    return d3fields.Camera(100.0, 100.0, 50.0, 50.0, 100, 100, np.eye(4))


def test_cost_closed_form_and_gradient() -> None:
    cost = d3fields.GoalCost(2, [(cam(), [0, 1], [[50.0, 50.0], [60.0, 50.0]], [1.0, 0.5])])
    assert cost.n_keypoints == 2 and cost.num_terms == 1
    s = np.array([[0.1, 0.0, 1.0], [0.1, 0.0, 1.0]])
    # Both project to (60, 50): term 0 is 10 px off (w = 1), term 1 on goal.
    assert cost.cost(s) == pytest.approx(100.0, rel=1e-5)
    c, g = cost.cost_and_gradient(s)
    assert c == pytest.approx(100.0, rel=1e-5)
    np.testing.assert_allclose(g[0], [2 * 10 * 100, 0.0, 2 * 10 * -10], rtol=1e-4)
    np.testing.assert_allclose(g[1], 0.0, atol=1e-3)
    # Finite differences on a generic point.
    s2 = np.array([[0.05, -0.02, 0.9], [-0.03, 0.04, 1.1]])
    _, g2 = cost.cost_and_gradient(s2)
    eps = 1e-3
    for i in range(2):
        for a in range(3):
            sp, sm = s2.copy(), s2.copy()
            sp[i, a] += eps
            sm[i, a] -= eps
            fd = (cost.cost(sp) - cost.cost(sm)) / (2 * eps)
            assert g2[i, a] == pytest.approx(fd, rel=2e-2, abs=0.5)


def test_cost_batch() -> None:
    cost = d3fields.GoalCost(2, [(cam(), [0, 1], [[50.0, 50.0], [60.0, 50.0]], [1.0, 0.5])])
    sets = np.random.default_rng(0).uniform([-0.1, -0.1, 0.8], [0.1, 0.1, 1.2], (7, 2, 3))
    batch = cost.cost_batch(sets)
    assert batch.shape == (7,)
    np.testing.assert_allclose(batch, [cost.cost(s) for s in sets], rtol=1e-6)


def test_cost_errors() -> None:
    with pytest.raises(ValueError, match=r"term 0: `keypoint_indices`: index 2 ≥ 2 keypoints"):
        d3fields.GoalCost(2, [(cam(), [2], [[0.0, 0.0]], [1.0])])
    with pytest.raises(ValueError, match=r"`terms\[0\].goal_px` has shape \(2, 2\), expected \(1, 2\)"):
        d3fields.GoalCost(2, [(cam(), [0], [[0.0, 0.0], [1.0, 1.0]], [1.0])])
    with pytest.raises(TypeError, match=r"`terms\[0\]`: expected a tuple"):
        d3fields.GoalCost(2, [cam()])  # type: ignore[list-item]
    with pytest.raises(TypeError, match=r"`terms\[0\]\[0\]`: expected a d3fields.Camera"):
        d3fields.GoalCost(2, [("cam", [0], [[0.0, 0.0]], [1.0])])  # type: ignore[list-item]
    cost = d3fields.GoalCost(2, [(cam(), [0], [[0.0, 0.0]], [1.0])])
    with pytest.raises(ValueError, match=r"`keypoints` has shape \(3, 3\), expected \(2, 3\)"):
        cost.cost(np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"`sets` has shape \(4, 3\), expected \(B, 2, 3\)"):
        cost.cost_batch(np.zeros((4, 3)))
