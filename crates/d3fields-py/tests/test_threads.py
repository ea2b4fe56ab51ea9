"""The GIL is released during heavy calls: two Python threads query one field
concurrently and both get the right results, and the interpreter keeps
running Python code while a query is in flight."""

import threading
import time

import numpy as np

import d3fields


def big_points(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform([-0.35, -0.35, -0.05], [0.35, 0.35, 0.2], (n, 3)).astype(np.float32)


def test_two_threads_query_concurrently(tabletop) -> None:
    field, _ = tabletop
    inputs = [big_points(20_000, 1), big_points(20_000, 2)]
    expected = [field.query(p, color=True) for p in inputs]
    results: dict = {}
    errors: list = []
    barrier = threading.Barrier(2)

    def work(k: int) -> None:
        try:
            barrier.wait()
            for _ in range(3):
                results[k] = field.query(inputs[k], color=True)
        except Exception as e:  # pragma: no cover - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    for k in range(2):
        for key in expected[k]:
            np.testing.assert_array_equal(results[k][key], expected[k][key])


def test_gil_is_released_during_query(tabletop) -> None:
    """While a worker thread runs one long query, the main thread keeps
    ticking; with the GIL held it would stall for the whole query."""
    field, _ = tabletop
    pts = big_points(200_000, 3)
    t0 = time.perf_counter()
    field.query(pts)
    duration = time.perf_counter() - t0

    started = threading.Event()
    done = threading.Event()

    def work() -> None:
        started.set()
        field.query(pts)
        done.set()

    worker = threading.Thread(target=work)
    worker.start()
    started.wait()
    ticks, last, max_gap = 0, time.perf_counter(), 0.0
    while not done.is_set():
        now = time.perf_counter()
        max_gap = max(max_gap, now - last)
        last = now
        ticks += 1
        time.sleep(0.001)
    worker.join()
    assert ticks > 5, f"main thread ticked {ticks} times during a {duration:.3f} s query"
    assert max_gap < max(0.5 * duration, 0.05), f"main thread stalled {max_gap:.3f} s during a {duration:.3f} s query"


def test_threads_backward_and_geometry(tabletop) -> None:
    field, _ = tabletop
    pts = big_points(10_000, 4)
    gd = np.ones(len(pts), dtype=np.float32)
    want_g = field.backward(pts, grad_d=gd)
    want_d = field.geometry(pts)[0]
    out: dict = {}

    def back() -> None:
        out["g"] = field.backward(pts, grad_d=gd)

    def geom() -> None:
        out["d"] = field.geometry(pts)[0]

    ts = [threading.Thread(target=back), threading.Thread(target=geom)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    np.testing.assert_array_equal(out["g"], want_g)
    np.testing.assert_array_equal(out["d"], want_d)


# Objects with mutable state wait their turn under contention instead of
# failing with "Already borrowed"; the results equal the serial ones.


def _run_threads(*targets) -> list:
    errors: list = []
    barrier = threading.Barrier(len(targets))

    def wrap(target):
        def run() -> None:
            try:
                barrier.wait()
                target()
            except Exception as e:  # reported below
                errors.append(e)

        return run

    threads = [threading.Thread(target=wrap(t)) for t in targets]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return errors


def test_sim_step_waits_for_render() -> None:
    sim = d3fields.Sim(seed=3)
    serial = d3fields.Sim(seed=3)
    camera = sim.cameras[0][1]
    renders: list = []

    def render() -> None:
        for _ in range(6):
            renders.append(sim.render(camera, grid_rows=12, grid_cols=16)["depth"])

    def step() -> None:
        for _ in range(6):
            sim.step(20)

    errors = _run_threads(render, step)
    assert not errors, errors
    assert len(renders) == 6
    serial.step(120)
    assert sim.steps == serial.steps
    for instance in range(1, sim.num_labels - 1):
        np.testing.assert_array_equal(sim.pose(instance), serial.pose(instance))


def test_tracker_steps_wait_their_turn(tabletop) -> None:
    field, _ = tabletop
    bounds = [[-0.35, -0.35, -0.05], [0.35, 0.35, 0.2]]
    kp = d3fields.sample_keypoints(field, 1, bounds, count=32)
    shared, serial = d3fields.Tracker(iterations=20), d3fields.Tracker(iterations=20)
    shared.add(kp)
    serial.add(kp)
    errors = _run_threads(lambda: shared.step(field), lambda: shared.step(field), lambda: shared.points(0))
    assert not errors, errors
    serial.step(field)
    serial.step(field)
    np.testing.assert_array_equal(shared.points(0), serial.points(0))


def test_planner_commands_wait_their_turn() -> None:
    net = d3fields.PushDynamics.load()
    cam = d3fields.reference_camera()
    cost = d3fields.GoalCost(4, [(cam, np.arange(4), np.full((4, 2), 300.0), np.ones(4))])
    ids = np.ones(4, np.int64)
    keypoints = np.array([[0.0, 0.0, 0.02], [0.05, 0.0, 0.02], [0.0, 0.05, 0.02], [0.05, 0.05, 0.02]], np.float32)
    params = dict(samples=64, horizon=3, iterations=2, seed=5)
    shared = d3fields.PushPlanner(net, cost, ids, **params)  # type: ignore[arg-type]
    serial = d3fields.PushPlanner(net, cost, ids, **params)  # type: ignore[arg-type]
    out: list = []
    errors = _run_threads(
        lambda: out.append(shared.command(keypoints)),
        lambda: out.append(shared.command(keypoints)),
        lambda: shared.costs,
    )
    assert not errors, errors
    expected = [serial.command(keypoints), serial.command(keypoints)]
    # Whichever thread went first got the first command.
    assert sorted(map(tuple, out)) == sorted(map(tuple, expected))
