"""Hostile input on every public call (issue 26): the probe table of
hostile_probes.py run in worker processes, so that an abort or a hang fails
one probe, not the suite; plus hypothesis-generated shapes, dtypes and values
for the Camera, View, Grid and Field constructors and queries.

A probe passes when the call raises ValueError/TypeError/OSError/MemoryError
naming the argument (expect "error"), returns (expect "ok", with the same
result as the good call for non-contiguous, read-only and list inputs), or
either (expect "clean"). A PanicException, a "(please report)" RuntimeError,
any other exception type, a crash or a hang fails it.

LEAD_OWNED lists the probes that need the bounded allocations, Ctrl-C checks
and the capacity-overflow fix of issue 26 part A; FUZZ_OWNED those of the file
readers and writers (part C). They fail until that work is merged.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any, Dict, List, Tuple

import numpy as np
import pytest

import hostile_probes as hp

HERE = Path(__file__).resolve().parent
#: A worker's address-space limit: a size that does not fit fails the
#: allocation (an abort before bounded allocations, MemoryError after)
#: instead of taking the machine's memory.
WORKER_MEMORY_BYTES = 6 << 30
PROBE_TIMEOUT_S = 20.0
#: How long after SIGINT a long call must have raised KeyboardInterrupt.
INTERRUPT_GRACE_S = 10.0
WORKERS = 2

#: Probes that need issue 26 part A (the lead): bounded allocations for
#: sizes, Ctrl-C in long calls, the capacity-overflow panic.
LEAD_OWNED = {
    "Field.query_huge:points:size-3e8_points",
    "View:num_instances:size-1e09",
    "View:num_instances:size-1e12",
    "View.masks65535:masks:size-label65535",
    "Sim.render:channels:size-1e06",
    "Sim.render:channels:size-1e12",
    "Sim.render:grid_rows:size-1e06",
    "Sim.render_big_camera:camera:size-16384sq",
    "Sim.views:channels:size-1e12",
    "PushPlanner:samples:size-1e07",
    "PushPlanner:samples:size-1e12",
    "PushPlanner:horizon:size-1e09",
    "PushPlanner:iterations:size-1e12",
    "Tabletop:channels:size-1e09",
    "Tabletop:channels:size-1e12",
    "Tabletop.w1:channels:size-1e12",
    "Tabletop.render:grid_rows:size-1e06",
    "sample_keypoints:fine_step:size-tiny",
    "sample_keypoints:coarse_step:size-tiny",
    "Sim.step:n:hang-1e9_steps",
    "Sim.push:speed_m_s:hang-slow",
    "rearrange:samples:size-1e12",
    "rearrange:iterations:size-1e12",
    "benchmark_units:seeds:size-1e12",
    "push_data_shards:sequences:size-1e15",
    "generate_push_shard:count:size-1e12",
}
#: Probes of the file readers/writers (the fuzz helper's part).
FUZZ_OWNED = {
    "ReferenceLayout.load_frame:t:file-escape",
    "write_reference_frame:t:file-escape",
    "write_reference_frame:t:file-slash",
    "Replay.load:features:size-huge_map",
    "PushDynamics.load:path:file-not_a_model",
    "PushDynamics.load:path:file-empty",
    "PushDynamics.load:path:file-random",
    "PushDynamics.load:path:file-truncated",
    "Recorder.log_point_cloud:points:nan",
    "Recorder.log_point_cloud:points:inf",
    "Recorder.log_mesh:vertices:nan",
    "Recorder.log_mesh:vertices:inf",
    "Recorder.log_link_frames:links:nan",
    "Recorder.log_joint_states:positions:nan",
    "Recorder.log_joint_states:positions:inf",
    "Recorder.log_keypoints:points:nan",
    "Recorder.log_keypoints:points:inf",
    "Recorder.log_keypoints:radius_m:nan",
    "Recorder.log_keypoints:radius_m:inf-pos",
    "Recorder.log_keypoints:radius_m:inf-neg",
    "Recorder.log_keypoints:radius_m:range-negative",
    "Recorder.log_pushes:pushes:nan",
    "Recorder.log_pushes:pushes:inf",
}


def _limit_memory() -> None:  # pragma: no cover - runs in the child
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (WORKER_MEMORY_BYTES, WORKER_MEMORY_BYTES))


def _env() -> Dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), env.get("PYTHONPATH", "")])
    env.setdefault("RAYON_NUM_THREADS", "1")
    return env


def _run_range(indices: List[int], results: Dict[str, Dict[str, Any]]) -> None:
    """Runs probes `indices` (ascending) in workers, restarting after a
    crash or a hang (no answer within PROBE_TIMEOUT_S)."""
    todo = list(indices)
    while todo:
        proc = subprocess.Popen(
            [sys.executable, "-m", "hostile_probes", str(todo[0]), str(todo[-1] + 1)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=_env(),
            cwd=HERE,
            preexec_fn=_limit_memory,
            text=True,
        )
        assert proc.stdout is not None and proc.stderr is not None
        lines: "queue.Queue[str | None]" = queue.Queue()
        stderr_tail: List[str] = []

        def read_stdout(stream: Any = proc.stdout) -> None:
            for line in stream:
                lines.put(line)
            lines.put(None)

        def read_stderr(stream: Any = proc.stderr) -> None:
            for line in stream:
                stderr_tail.append(line)
                del stderr_tail[:-20]

        readers = [threading.Thread(target=f, daemon=True) for f in (read_stdout, read_stderr)]
        for th in readers:
            th.start()
        current: int | None = None
        while True:
            try:
                line = lines.get(timeout=PROBE_TIMEOUT_S)
            except queue.Empty:
                proc.kill()
                proc.wait()
                i = current if current is not None else todo[0]
                pid = hp.PROBES[i].id
                results[pid] = dict(id=pid, outcome="hang", type="", message=f"no answer in {PROBE_TIMEOUT_S} s", ok=False)
                todo = [j for j in todo if j > i]
                break
            if line is None:
                rc = proc.wait()
                for th in readers:
                    th.join(5)
                if current is not None:
                    pid = hp.PROBES[current].id
                    results[pid] = dict(id=pid, outcome="crash", type=f"exit {rc}", message="".join(stderr_tail)[-400:], ok=False)
                    todo = [j for j in todo if j > current]
                else:
                    todo = []
                break
            if line.startswith("S "):
                current = int(line[2:])
            elif line.startswith("R "):
                r = json.loads(line[2:])
                results[r["id"]] = r
                if current is not None:
                    todo = [j for j in todo if j > current]
                current = None


def _run_interrupt(i: int) -> Dict[str, Any]:
    """A long call ("hang" probes): SIGINT after 3 s must raise KeyboardInterrupt."""
    probe = hp.PROBES[i]
    # A child of a background job inherits SIGINT ignored, and Python then
    # installs no KeyboardInterrupt handler: install it (CI may run us so).
    code = (
        "import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
        f"import hostile_probes as h; p = h.PROBES[{i}]; print('S', flush=True); p.run(h.ENV)"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=_env(), cwd=HERE, text=True, preexec_fn=_limit_memory)
    assert proc.stdout is not None
    proc.stdout.readline()
    time.sleep(3.0)
    if proc.poll() is not None:
        _, err = proc.communicate()
        outcome = "ok" if proc.returncode == 0 else "error"
        return dict(id=probe.id, outcome=outcome, type=f"exit {proc.returncode}", message=err[-300:], ok=proc.returncode == 0 or "Error" in err)
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=INTERRUPT_GRACE_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return dict(id=probe.id, outcome="hang", type="", message=f"ignored SIGINT for {INTERRUPT_GRACE_S} s", ok=False)
    ok = "KeyboardInterrupt" in err
    return dict(id=probe.id, outcome="interrupted" if ok else "error", type=f"exit {proc.returncode}", message=err[-300:], ok=ok)


_RESULTS: Dict[str, Dict[str, Any]] = {}


def _all_results() -> Dict[str, Dict[str, Any]]:
    if _RESULTS:
        return _RESULTS
    normal = [i for i, p in enumerate(hp.PROBES) if p.cls != "hang"]
    size = -(-len(normal) // WORKERS)
    chunks = [normal[k * size:(k + 1) * size] for k in range(WORKERS)]
    threads = [threading.Thread(target=_run_range, args=(c, _RESULTS)) for c in chunks if c]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for i, p in enumerate(hp.PROBES):
        if p.cls == "hang":
            _RESULTS[p.id] = _run_interrupt(i)
    return _RESULTS


IDS = [p.id for p in hp.PROBES]


def test_probe_ids_are_unique() -> None:
    dup = [k for k, n in Counter(IDS).items() if n > 1]
    assert not dup
    assert set(LEAD_OWNED) <= set(IDS), sorted(set(LEAD_OWNED) - set(IDS))
    assert set(FUZZ_OWNED) <= set(IDS), sorted(set(FUZZ_OWNED) - set(IDS))


@pytest.mark.parametrize("probe_id", IDS)
def test_probe(probe_id: str) -> None:
    r = _all_results().get(probe_id)
    assert r is not None, f"{probe_id}: no result"
    probe = next(p for p in hp.PROBES if p.id == probe_id)
    owner = " [LEAD_OWNED]" if probe_id in LEAD_OWNED else " [FUZZ_OWNED]" if probe_id in FUZZ_OWNED else ""
    assert r["ok"], f"{probe_id}{owner}: expected {probe.expect}, got {r['outcome']} {r['type']}: {r['message']}"


def test_summary(capsys: pytest.CaptureFixture[str]) -> None:
    """Counts the probes by class and outcome (printed; shown with -s or -rP)."""
    results = _all_results()
    by_class: Dict[str, Counter[str]] = {}
    for p in hp.PROBES:
        by_class.setdefault(p.cls, Counter())[results[p.id]["outcome"]] += 1
    lines = [f"{len(hp.PROBES)} probes of {len(hp.ENTRIES)} public calls"]
    for cls, c in sorted(by_class.items()):
        lines.append(f"  {cls:10s} {sum(c.values()):4d}  " + ", ".join(f"{k} {v}" for k, v in sorted(c.items())))
    failed = [p.id for p in hp.PROBES if not results[p.id]["ok"]]
    lines.append(f"failing: {len(failed)} (lead-owned {len([f for f in failed if f in LEAD_OWNED])}, fuzz-owned {len([f for f in failed if f in FUZZ_OWNED])})")
    report = "\n".join(lines)
    print(report)
    with capsys.disabled():
        sys.stdout.write("\n" + report + "\n")
    assert len(hp.PROBES) > 500


# --------------------------------------------------------------------------- hypothesis


HYPOTHESIS = r'''
import sys
import numpy as np
import d3fields
from hypothesis import given, settings, strategies as st, HealthCheck
from hypothesis.extra import numpy as hnp

CLEAN = (ValueError, TypeError, MemoryError)
SETTINGS = settings(derandomize=True, max_examples=int(sys.argv[2]), deadline=None, database=None,
                    suppress_health_check=list(HealthCheck))
floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64), st.integers(-10, 10))
dtypes = st.sampled_from([np.float32, np.float64, np.float16, np.int32, np.uint16, np.int64, np.bool_, np.complex64])

def clean(fn, *args, names=(), **kw):
    try:
        return fn(*args, **kw)
    except CLEAN as e:
        msg = " ".join([str(e), *map(str, getattr(e, "__notes__", []))])
        assert "internal error" not in msg, msg
        assert not names or any(n in msg for n in names), (names, msg)
        return None

def arrays(max_dims=3):
    return hnp.arrays(dtypes, hnp.array_shapes(min_dims=0, max_dims=max_dims, min_side=0, max_side=5),
                      elements=None)

@SETTINGS
@given(fx=floats, fy=floats, cx=floats, cy=floats, width=st.integers(-2, 40), height=st.integers(-2, 40),
       pose=hnp.arrays(np.float64, st.sampled_from([(4, 4), (3, 4), (4,), (4, 4, 1)]), elements=floats))
def camera(fx, fy, cx, cy, width, height, pose):
    names = ("fx", "fy", "cx", "cy", "width", "height", "world_to_camera", "intrinsics", "pose")
    try:
        cam = d3fields.Camera(fx, fy, cx, cy, width, height, pose)
    except (ValueError, TypeError, OverflowError) as e:
        msg = " ".join([str(e), *map(str, getattr(e, "__notes__", []))])
        assert "internal error" not in msg and any(n in msg for n in names), msg
        return
    assert cam.width == width and np.isfinite(cam.world_to_camera).all()

@SETTINGS
@given(depth=arrays(), features=arrays(), masks=arrays(), color=st.none() | arrays(),
       num_instances=st.none() | st.integers(0, 5))
def view(depth, features, masks, color, num_instances):
    cam = d3fields.Camera(4.0, 4.0, 1.5, 1.5, 4, 4, np.eye(4))
    clean(d3fields.View, cam, depth, features, masks, color=color, num_instances=num_instances,
          names=("depth", "features", "masks", "color", "num_instances", "label"))

@SETTINGS
@given(depth=hnp.arrays(np.float32, (4, 4), elements=st.floats(width=32)),
       features=hnp.arrays(np.float32, st.tuples(st.integers(1, 4), st.integers(1, 4), st.integers(1, 3)), elements=st.floats(width=32)),
       masks=hnp.arrays(np.uint16, (4, 4), elements=st.integers(0, 3)),
       points=hnp.arrays(np.float32, st.tuples(st.integers(0, 6), st.just(3)), elements=st.floats(width=32)),
       mu=floats, delta=floats, min_d=floats, max_d=floats)
def field(depth, features, masks, points, mu, delta, min_d, max_d):
    cam = d3fields.Camera(4.0, 4.0, 1.5, 1.5, 4, 4, np.eye(4))
    v = clean(d3fields.View, cam, depth, features, masks, names=("depth", "features", "masks"))
    if v is None:
        return
    f = clean(d3fields.Field, [v], mu=mu, delta=delta, min_depth_m=min_d, max_depth_m=max_d,
              names=("mu", "delta", "min_depth_m", "max_depth_m"))
    if f is None:
        return
    out = clean(f.query, points, names=("points",))
    if out is not None:
        assert out["d"].shape == (len(points),)
        assert np.isfinite(points).all()
    clean(f.geometry, points, names=("points",))
    clean(f.backward, points, grad_d=np.ones(len(points), np.float32), names=("points", "grad_d"))

@SETTINGS
@given(bounds=hnp.arrays(np.float64, st.sampled_from([(2, 3), (3, 2), (2,), (2, 3, 1)]), elements=floats),
       step=st.one_of(floats, st.floats(1e-3, 1.0)))
def grid(bounds, step):
    g = clean(d3fields.Grid, bounds, step, names=("bounds", "step"))
    if g is not None:
        assert len(g) == int(np.prod(g.dims)) and len(g) <= 10**9

@SETTINGS
@given(eye=hnp.arrays(np.float64, 3, elements=floats), target=hnp.arrays(np.float64, 3, elements=floats),
       up=hnp.arrays(np.float64, 3, elements=floats))
def look_at(eye, target, up):
    cam = clean(d3fields.Camera.look_at, 10.0, 10.0, 5.0, 5.0, 10, 10, eye, target, up, names=("eye", "target", "up"))
    if cam is not None:
        assert np.isfinite(cam.world_to_camera).all()

globals()[sys.argv[1]]()
print("passed")
'''


@pytest.mark.parametrize("name", ["camera", "view", "field", "grid", "look_at"])
def test_hypothesis(name: str) -> None:
    """Hypothesis (derandomized, 150 examples) in a subprocess: generated
    shapes, dtypes and float values raise only clean errors naming an
    argument, and whatever is accepted is finite."""
    pytest.importorskip("hypothesis", reason="hypothesis is in requirements-test.txt")
    proc = subprocess.run([sys.executable, "-c", HYPOTHESIS, name, "150"], capture_output=True, text=True, timeout=180, env=_env(), preexec_fn=_limit_memory)
    assert proc.returncode == 0 and "passed" in proc.stdout, proc.stdout[-3000:] + proc.stderr[-3000:]
