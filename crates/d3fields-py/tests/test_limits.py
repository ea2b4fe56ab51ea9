"""Sizes that come from the caller are checked against the documented caps
(d3fields_core::limits and the planner's) before anything is allocated:
each of these used to abort the interpreter ("memory allocation of N bytes
failed") or take gigabytes; now each raises MemoryError (or ValueError)
naming the argument. Each runs in its own interpreter under a 6 GB address
space limit, so that a regression fails one test instead of the suite."""

from __future__ import annotations

import resource
import subprocess
import sys

import pytest

PRELUDE = """
import numpy as np
import d3fields
from d3fields.synthetic import Tabletop, corner_cameras
def small_view(**kw):
    cam = corner_cameras(width=64, height=48)[0]
    masks = kw.pop("masks", np.zeros((48, 64), np.uint16))
    return d3fields.View(cam, np.ones((48, 64), np.float32), np.zeros((4, 4, 8), np.float32), masks, **kw)
def planner(**kw):
    net = d3fields.PushDynamics.load()
    cost = d3fields.GoalCost(4, [(d3fields.reference_camera(), np.arange(4), np.zeros((4, 2)), np.ones(4))])
    return d3fields.PushPlanner(net, cost, np.ones(4, np.int64), **kw)
"""

# (call, exception, words the message must contain)
CASES = {
    "label_65535": (
        "m = np.zeros((48, 64), np.uint16); m[0, 0] = 65535; small_view(masks=m)",
        "MemoryError",
        ["masks", "65536 instance channels"],
    ),
    "num_instances": ("small_view(num_instances=10**9)", "MemoryError", ["num_instances", "MAX_INSTANCES"]),
    "probability_channels": (
        "small_view(masks=np.zeros((1, 1, 5000), np.float32))",
        "MemoryError",
        ["num_instances", "5000"],
    ),
    "feature_channels": (
        "cam = corner_cameras(width=64, height=48)[0]; "
        "d3fields.View(cam, np.ones((48, 64), np.float32), np.zeros((1, 1, 5000), np.float32), np.zeros((48, 64), np.uint16))",
        "MemoryError",
        ["descriptors", "MAX_CHANNELS"],
    ),
    "query_output": (
        "f = d3fields.Field([small_view(num_instances=4096)]); f.query(np.zeros((300_000, 3), np.float32), masks=True)",
        "MemoryError",
        ["points", "GB"],
    ),
    "camera_pixels": ("d3fields.Camera(600.0, 600.0, 8191.5, 8191.5, 16384, 16384, np.eye(4))", "MemoryError", ["MAX_IMAGE_PIXELS"]),
    "render_channels": ("s = d3fields.Sim(); s.render(s.cameras[0][1], channels=10**6)", "MemoryError", ["channels", "4096"]),
    "tabletop_channels": ("Tabletop(10**9)", "MemoryError", ["channels", "MAX_CHANNELS"]),
    "planner_samples": ("planner(samples=10**12)", "MemoryError", ["samples", "MAX_SAMPLES"]),
    "planner_samples_1e7": ("planner(samples=10**7)", "MemoryError", ["samples"]),
    "planner_iterations": ("planner(iterations=10**12)", "ValueError", ["iterations", "MAX_ITERATIONS"]),
    "rearrange_iterations": ("d3fields.rearrange(iterations=10**12)", "ValueError", ["iterations", "MAX_ITERATIONS"]),
    "push_data_shards": ("d3fields.push_data_shards(10**15)", "ValueError", ["sequences", "MAX_SCENES"]),
    "generate_push_shard": (
        "d3fields.generate_push_shard(['box'], 0, 10**12, 0.1)",
        "ValueError",
        ["count", "MAX_SCENES"],
    ),
    "benchmark_seeds": ("d3fields.benchmark_units(seeds=10**12)", "ValueError", ["seeds", "MAX_BENCH_SEEDS"]),
    "planner_horizon": ("planner(horizon=10**9)", "MemoryError", ["horizon", "MAX_HORIZON"]),
    "fine_step": (
        "scene = Tabletop(8, 0); f = d3fields.Field([scene.render(c) for c in corner_cameras(width=64, height=48)]); "
        "d3fields.sample_keypoints(f, 1, [[-0.3, -0.3, -0.05], [0.3, 0.3, 0.2]], fine_step=1e-7)",
        "MemoryError",
        ["fine_step", "MAX_DENSE_NODES"],
    ),
    "push_too_slow": ("d3fields.Sim().push([0.0, 0.0], [0.1, 0.0], speed_m_s=1e-6)", "ValueError", ["speed_m_s", "120 s"]),
}

SCRIPT = """
try:
    {call}
except {exc} as e:
    print("raised", e)
else:
    print("no error")
"""

ADDRESS_SPACE_BYTES = 6 * 1024**3


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE_BYTES, ADDRESS_SPACE_BYTES))


@pytest.mark.parametrize("name", sorted(CASES))
def test_size_over_cap_raises(name: str) -> None:
    call, exc, words = CASES[name]
    child = subprocess.run(
        [sys.executable, "-c", PRELUDE + SCRIPT.format(call=call, exc=exc)],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=_limit_memory,
    )
    assert child.returncode == 0, (child.returncode, child.stdout, child.stderr[-2000:])
    assert child.stdout.startswith("raised"), (child.stdout, child.stderr[-2000:])
    for word in words:
        assert word in child.stdout, (word, child.stdout)
