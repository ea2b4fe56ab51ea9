"""PushDynamics and PushPlanner: the same numbers as the Rust crates (golden
files written by examples/mppi_golden.rs, bit for bit), the shipped model,
bounds, determinism, and the error paths."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import d3fields

GOLDEN_DIR = Path(__file__).parent / "data" / "mppi_golden"
SHIPPED = Path(__file__).resolve().parents[2] / "d3fields-mppi" / "assets" / "push_dynamics.safetensors"

# The planner of the golden run: keep in step with examples/mppi_golden.rs.
PUSH = ([-0.05, 0.0], [0.03, 0.01])
FOCAL, WIDTH, HEIGHT = 300.0, 128, 96
GOLDEN_PLANNER = dict(
    samples=64, horizon=2, lambda_=50.0, noise_std_m=0.03, bounds=[[-0.15] * 4, [0.15] * 4],
    iterations=2, chunk_size=16, seed=7, running_weight=0.5, terminal_weight=1.0,
)
COMMANDS = 3


def golden(name: str) -> np.ndarray:
    return np.load(GOLDEN_DIR / f"{name}.npy")


@pytest.fixture(scope="module")
def net() -> d3fields.PushDynamics:
    return d3fields.PushDynamics.load(GOLDEN_DIR / "net.safetensors")


def goal_cost() -> d3fields.GoalCost:
    cam = d3fields.Camera(FOCAL, FOCAL, (WIDTH - 1) / 2, (HEIGHT - 1) / 2, WIDTH, HEIGHT, golden("world_to_camera"))
    idx = golden("goal_indices")
    return d3fields.GoalCost(len(golden("instance_ids")), [(cam, idx, golden("goal_px"), np.ones(len(idx), np.float32))])


# --- the same numbers as Rust ------------------------------------------------


def test_apply_matches_rust(net: d3fields.PushDynamics) -> None:
    out = net.apply(golden("keypoints"), golden("instance_ids"), *PUSH)
    assert out.dtype == np.float32 and out.shape == golden("keypoints").shape
    np.testing.assert_array_equal(out, golden("apply"))
    assert not np.array_equal(out, golden("keypoints"))


def test_planner_matches_rust(net: d3fields.PushDynamics) -> None:
    ids = golden("instance_ids")
    planner = d3fields.PushPlanner(net, goal_cost(), ids, **GOLDEN_PLANNER)  # type: ignore[arg-type]
    state = golden("keypoints")
    actions = []
    for _ in range(COMMANDS):
        u = planner.command(state)
        assert u.dtype == np.float32 and u.shape == (4,)
        state = net.apply(state, ids, u[:2], u[2:])
        actions.append(u)
    np.testing.assert_array_equal(np.array(actions), golden("actions"))
    np.testing.assert_array_equal(state, golden("final_keypoints"))
    np.testing.assert_array_equal(planner.nominal, golden("nominal"))
    np.testing.assert_array_equal(planner.costs, golden("costs"))


# --- behaviour ---------------------------------------------------------------


def test_shipped_model_is_embedded_and_pushes_forward() -> None:
    shipped = d3fields.PushDynamics.load()
    assert shipped.hidden >= 8 and shipped.num_params > 1000
    kp = np.array([[0.015 * i, 0.015 * j, 0.02] for i in range(3) for j in range(4)], np.float32)
    ids = np.ones(len(kp), np.int64)
    out = shipped.apply(kp, ids, [-0.05, 0.0225], [0.05, 0.0225])
    moved = (out - kp).mean(axis=0)
    assert moved[0] > 0.01 and abs(moved[1]) < 0.5 * moved[0], moved  # along the push
    far = shipped.apply(kp, ids, [0.3, 0.3], [0.35, 0.3])  # the pusher never comes near
    assert np.abs(far - kp).max() < np.abs(out - kp).max()
    if SHIPPED.exists():  # in the source tree: the embedded bytes are the file's
        from_file = d3fields.PushDynamics.load(SHIPPED)
        np.testing.assert_array_equal(from_file.apply(kp, ids, [-0.05, 0.0225], [0.05, 0.0225]), out)


def test_substeps_and_parameters(net: d3fields.PushDynamics) -> None:
    assert net.substeps([0.0, 0.0], [0.1, 0.0]) == 5
    d = d3fields.PushDynamics.load(GOLDEN_DIR / "net.safetensors", step_length_m=0.05, max_substeps=3, pusher_height_m=0.01, rigid=True)
    assert (d.step_length_m, d.max_substeps, d.pusher_height_m, d.rigid) == (pytest.approx(0.05), 3, pytest.approx(0.01), True)
    assert d.substeps([0.0, 0.0], [1.0, 0.0]) == 3
    # Rigid projection: each instance moves rigidly (pairwise distances kept).
    kp, ids = golden("keypoints"), golden("instance_ids")
    out = d.apply(kp, ids, *PUSH)
    for inst in (1, 2):
        a, b = kp[ids == inst].astype(np.float64), out[ids == inst].astype(np.float64)
        da = np.linalg.norm(a[:, None] - a[None], axis=-1)
        db = np.linalg.norm(b[:, None] - b[None], axis=-1)
        np.testing.assert_allclose(db, da, atol=1e-5)


def test_bounds_determinism_and_reset(net: d3fields.PushDynamics) -> None:
    ids = golden("instance_ids")
    kp = golden("keypoints")
    params = dict(GOLDEN_PLANNER, bounds=[[-0.1, -0.05, 0.0, -0.02], [0.0, 0.05, 0.08, 0.02]], noise_std_m=[0.2, 0.2, 0.2, 0.2])
    p = d3fields.PushPlanner(net, goal_cost(), ids, **params)  # type: ignore[arg-type]
    first = p.command(kp)
    lo, hi = np.array(params["bounds"], np.float32)
    samples = p.sampled_actions
    assert samples.shape == (64, 2, 4)
    assert (samples >= lo).all() and (samples <= hi).all()
    assert (first >= lo).all() and (first <= hi).all()
    assert (p.nominal >= lo).all() and (p.nominal <= hi).all()
    w = p.weights
    assert w.shape == (64,) and abs(float(w.sum()) - 1.0) < 1e-4
    # The same arguments give the same pushes; reset() replays them.
    q = d3fields.PushPlanner(net, goal_cost(), ids, **params)  # type: ignore[arg-type]
    np.testing.assert_array_equal(q.command(kp), first)
    second = p.command(kp)
    p.reset()
    np.testing.assert_array_equal(p.command(kp), first)
    np.testing.assert_array_equal(p.command(kp), second)
    other = d3fields.PushPlanner(net, goal_cost(), ids, **dict(params, seed=8))  # type: ignore[arg-type]
    assert not np.array_equal(other.command(kp), first)
    p.set_nominal(np.full((2, 4), 5.0))
    np.testing.assert_array_equal(p.nominal, np.broadcast_to(hi, (2, 4)))
    assert (p.samples, p.horizon, p.n_keypoints) == (64, 2, len(ids))


def test_planning_reduces_the_goal_cost() -> None:
    """With the shipped model: plan pushes of instance 1 towards its goal and
    check, through the model, that the goal cost falls."""
    dyn = d3fields.PushDynamics.load()
    ids, kp, cost = golden("instance_ids"), golden("keypoints"), goal_cost()
    planner = d3fields.PushPlanner(dyn, cost, ids, samples=128, horizon=1, lambda_=20.0, noise_std_m=0.04,
                                   bounds=[[-0.15] * 4, [0.15] * 4], iterations=3, seed=1)
    before = cost.cost(kp)
    state = kp
    for _ in range(2):
        u = planner.command(state)
        state = dyn.apply(state, ids, u[:2], u[2:])
    assert cost.cost(state) < 0.7 * before, (before, cost.cost(state))


def test_two_threads_plan_concurrently(net: d3fields.PushDynamics) -> None:
    """command releases the GIL: two planners in two threads give the pushes
    they give one after the other."""
    import threading

    ids, kp = golden("instance_ids"), golden("keypoints")
    params = dict(GOLDEN_PLANNER, samples=128, iterations=3)
    expected = [d3fields.PushPlanner(net, goal_cost(), ids, **dict(params, seed=s)).command(kp) for s in (1, 2)]  # type: ignore[arg-type]
    planners = [d3fields.PushPlanner(net, goal_cost(), ids, **dict(params, seed=s)) for s in (1, 2)]  # type: ignore[arg-type]
    results: list = [None, None]

    def run(i: int) -> None:
        results[i] = planners[i].command(kp)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for got, want in zip(results, expected):
        np.testing.assert_array_equal(got, want)


# --- errors ------------------------------------------------------------------


def test_errors(net: d3fields.PushDynamics, tmp_path: Path) -> None:
    kp, ids = golden("keypoints"), golden("instance_ids")
    with pytest.raises(ValueError, match=r"`keypoints` has shape \(24, 2\), expected \(N, 3\)"):
        net.apply(kp[:, :2], ids, *PUSH)
    with pytest.raises(ValueError, match=r"`instance_ids` has shape \(23,\), expected \(24,\)"):
        net.apply(kp, ids[:-1], *PUSH)
    with pytest.raises(TypeError, match="`instance_ids` has dtype float64"):
        net.apply(kp, ids.astype(np.float64), *PUSH)
    with pytest.raises(ValueError, match="`instance_ids`: id -1"):
        net.apply(kp, -ids.astype(np.int64), *PUSH)
    with pytest.raises(ValueError, match=r"`start` has shape \(3,\), expected \(2,\)"):
        net.apply(kp, ids, [0.0, 0.0, 0.0], PUSH[1])
    with pytest.raises(ValueError, match="`end`: must be finite"):
        net.apply(kp, ids, PUSH[0], [np.nan, 0.0])
    with pytest.raises(ValueError, match="`keypoints`: must be finite"):
        net.apply(np.full((24, 3), np.inf), ids, *PUSH)
    with pytest.raises(ValueError, match="instance_ids"):
        net.apply(np.zeros((0, 3)), np.zeros(0, np.uint32), *PUSH)
    with pytest.raises(ValueError, match="`step_length_m`"):
        d3fields.PushDynamics.load(step_length_m=0.0)
    with pytest.raises(ValueError, match="`max_substeps`"):
        d3fields.PushDynamics.load(max_substeps=0)
    with pytest.raises(OSError):
        d3fields.PushDynamics.load(tmp_path / "missing.safetensors")
    (tmp_path / "bad.safetensors").write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ")
    with pytest.raises(ValueError, match="safetensors"):
        d3fields.PushDynamics.load(tmp_path / "bad.safetensors")

    cost = goal_cost()
    with pytest.raises(ValueError, match=r"`instance_ids` has shape \(3,\), expected \(24,\) \(cost.n_keypoints\)"):
        d3fields.PushPlanner(net, cost, [1, 1, 1])
    with pytest.raises(ValueError, match="lambda"):
        d3fields.PushPlanner(net, cost, ids, lambda_=0.0)
    with pytest.raises(ValueError, match="samples"):
        d3fields.PushPlanner(net, cost, ids, samples=0)
    with pytest.raises(ValueError, match=r"`bounds` has shape \(4,\), expected \(2, 4\)"):
        d3fields.PushPlanner(net, cost, ids, bounds=[0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="bounds"):
        d3fields.PushPlanner(net, cost, ids, bounds=[[0.1] * 4, [0.0] * 4])
    with pytest.raises(ValueError, match=r"`noise_std_m` has shape \(3,\), expected \(4,\)"):
        d3fields.PushPlanner(net, cost, ids, noise_std_m=[0.1, 0.1, 0.1])
    with pytest.raises(ValueError, match="noise_covariance|positive definite"):
        d3fields.PushPlanner(net, cost, ids, noise_covariance=-np.eye(4))
    with pytest.raises(ValueError, match="running_weight"):
        d3fields.PushPlanner(net, cost, ids, running_weight=-1.0)
    with pytest.raises(ValueError, match="u_init"):
        d3fields.PushPlanner(net, cost, ids, bounds=[[-0.1] * 4, [0.1] * 4], u_init=[1.0, 0.0, 0.0, 0.0])
    with pytest.raises(TypeError):
        d3fields.PushPlanner("net", cost, ids)  # type: ignore[arg-type]
    planner = d3fields.PushPlanner(net, cost, ids, samples=8)
    with pytest.raises(ValueError, match=r"`keypoints` has shape \(23, 3\), expected \(24, 3\)"):
        planner.command(kp[:-1])
    with pytest.raises(ValueError, match="`keypoints`: must be finite"):
        planner.command(np.full((24, 3), np.nan))
    with pytest.raises(ValueError, match=r"`nominal` has shape \(2, 4\), expected \(1, 4\)"):
        planner.set_nominal(np.zeros((2, 4)))
