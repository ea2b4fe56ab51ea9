"""Ctrl-C stops long calls: each call below would run for hours, gets SIGINT
a moment after it starts, and must raise KeyboardInterrupt within seconds,
leaving its object usable. Each runs in its own interpreter so that a call
that ignored the signal fails one test (by its timeout) instead of hanging
the suite."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

# A shell that starts a job in the background leaves SIGINT ignored, and the
# child would inherit that: install Python's own Ctrl-C handler explicitly.
PRELUDE = """
import signal
signal.signal(signal.SIGINT, signal.default_int_handler)
import sys, time
import numpy as np
import d3fields
from d3fields.synthetic import Tabletop, corner_cameras
"""

# Each script sets things up, prints "ready", then makes the long call; on
# KeyboardInterrupt it checks the object still answers and prints "interrupted".
CALLS = {
    "sim_step": """
sim = d3fields.Sim(seed=0)
before = sim.steps
print("ready", flush=True)
try:
    sim.step(10**9)
except KeyboardInterrupt:
    taken = sim.steps - before
    assert 0 < taken < 10**9, taken
    sim.render(sim.cameras[0][1])  # still usable
    print("interrupted", taken, flush=True)
""",
    "tracker_step": """
scene = Tabletop(8, 0)
field = d3fields.Field([scene.render(c) for c in corner_cameras(width=64, height=48)])
kp = d3fields.sample_keypoints(field, 1, [[-0.3, -0.3, -0.05], [0.3, 0.3, 0.2]], count=16)
tracker = d3fields.Tracker(iterations=10**8)
tracker.add(kp)
print("ready", flush=True)
try:
    tracker.step(field)
except KeyboardInterrupt:
    assert tracker.points(0).shape == (len(kp), 3)
    print("interrupted", flush=True)
""",
    "planner_command": """
net = d3fields.PushDynamics.load()
cam = d3fields.reference_camera()
cost = d3fields.GoalCost(4, [(cam, np.arange(4), np.full((4, 2), 300.0), np.ones(4))])
# 65 536 rounds (MAX_ITERATIONS, the most a planner takes): about a minute.
planner = d3fields.PushPlanner(net, cost, np.ones(4, np.int64), samples=64, horizon=2, iterations=65536)
keypoints = np.array([[0.0, 0.0, 0.02], [0.05, 0.0, 0.02], [0.0, 0.05, 0.02], [0.05, 0.05, 0.02]], np.float32)
print("ready", flush=True)
try:
    planner.command(keypoints)
except KeyboardInterrupt:
    assert planner.nominal.shape == (2, 4)
    print("interrupted", flush=True)
""",
    "rearrange": """
print("ready", flush=True)
try:
    d3fields.rearrange("push_single", seed=0, push_budget=10**6, iterations=65536)
except KeyboardInterrupt:
    print("interrupted", flush=True)
""",
}


@pytest.mark.parametrize("name", sorted(CALLS))
def test_ctrl_c_interrupts_long_call(name: str) -> None:
    child = subprocess.Popen(
        [sys.executable, "-c", PRELUDE + CALLS[name]],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout is not None
        line = child.stdout.readline()
        assert line.strip() == "ready", (line, child.stderr.read() if child.stderr else "")
        time.sleep(1.0)  # well inside the call
        sent = time.monotonic()
        os.kill(child.pid, signal.SIGINT)
        out, err = child.communicate(timeout=60)
        waited = time.monotonic() - sent
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == 0, (child.returncode, out, err)
    assert out.startswith("interrupted"), (out, err)
    # Not a wall-clock claim about speed: the call would otherwise run for
    # hours; 60 s of slack covers a loaded 2-core machine.
    assert waited < 60


def test_interrupt_error_is_keyboard_interrupt_in_process() -> None:
    """In this interpreter too (the signal module's own Ctrl-C emulation)."""
    import _thread
    import faulthandler
    import threading

    import d3fields

    import signal

    sim = d3fields.Sim(seed=1)
    timer = threading.Timer(0.5, _thread.interrupt_main)
    # interrupt_main does nothing while SIGINT is ignored (a background job).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    # Should the interrupt be ignored, end the run loudly instead of hanging CI.
    faulthandler.dump_traceback_later(300, exit=True)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.step(10**9)
    finally:
        timer.cancel()
        faulthandler.cancel_dump_traceback_later()
        signal.signal(signal.SIGINT, previous)
    assert sim.steps > 360
