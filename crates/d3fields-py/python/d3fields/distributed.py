"""The success benchmark and push-data generation on Ray.

Rust stays the engine and Python only schedules: every work unit is a plain,
picklable value — a benchmark episode ``{"task", "seed", "dynamics"}`` from
:func:`d3fields.benchmark_units`, a push-data shard ``{"name", "categories",
"seed_base", "count", "push_length_m"}`` from :func:`d3fields.push_data_shards`
— and its result is one too (an episode record dict, a shard's safetensors
bytes). A unit's result depends only on its spec, so the table and JSON of
:func:`run_benchmark` equal ``rearrange_bench``'s on the same seeds (timings
aside), and the same shard is the same bytes wherever it runs.

* :func:`run_benchmark` — the benchmark's table and JSON, formatted by the
  same Rust function as ``rearrange_bench``.
* :func:`generate_push_data` — shards that ``cargo run --release --example
  train_dynamics -- --data DIR`` trains from; the workers return bytes and the
  driver writes them, so workers need no shared file system.

``address=None`` starts a local Ray (nothing to set up; ``num_cpus`` caps
it); ``address="auto"`` joins the cluster this machine is part of and
``address="ray://HEAD:10001"`` a remote one (its workers need the same
``d3fields`` installed). A unit that raises or whose worker dies is run once
more; if it fails again it is reported in ``failures``, never dropped
silently. ``ray`` is imported only inside these functions (``pip install
d3fields[ray]``).
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from . import _core

__all__ = [
    "UnitFailure",
    "UnitRetry",
    "BenchmarkResult",
    "PushDataResult",
    "run_benchmark",
    "generate_push_data",
    "overhead_per_unit_s",
    "warm_up",
]

# Runs a unit at most this many times.
MAX_ATTEMPTS = 2
# A hook called in the worker before each unit: (unit, attempt) -> None.
UnitHook = Callable[[Dict[str, Any], int], None]


@dataclass(frozen=True)
class UnitRetry:
    """A unit attempt that failed and was run again."""

    unit: Dict[str, Any]
    attempt: int
    error: str


@dataclass(frozen=True)
class UnitFailure:
    """A unit that failed on every attempt: it has no result."""

    unit: Dict[str, Any]
    attempts: int
    error: str


@dataclass
class _Schedule:
    """What the scheduler saw: results in unit order (None: failed), and timings."""

    results: List[Any]
    unit_s: List[float]
    retries: List[UnitRetry]
    failures: List[UnitFailure]
    wall_s: float


@dataclass
class BenchmarkResult:
    """The benchmark's table and JSON (byte for byte ``rearrange_bench``'s
    format), the episode records, the skipped pairs, the units that failed
    and were retried, and timings: ``wall_s`` (the driver's, from the first
    submission to the last result) and ``unit_s`` (each unit's own run time
    in its worker, in unit order; 0 for a failed unit)."""

    table: str
    json: str
    units: List[Dict[str, Any]]
    episodes: List[Dict[str, Any]]
    skipped: List[str]
    failures: List[UnitFailure] = field(default_factory=list)
    retries: List[UnitRetry] = field(default_factory=list)
    wall_s: float = 0.0
    unit_s: List[float] = field(default_factory=list)


@dataclass
class PushDataResult:
    """The shard files written (in shard order), the units that failed and
    were retried, and timings as in :class:`BenchmarkResult`."""

    paths: List[Path]
    shards: List[Dict[str, Any]]
    failures: List[UnitFailure] = field(default_factory=list)
    retries: List[UnitRetry] = field(default_factory=list)
    wall_s: float = 0.0
    unit_s: List[float] = field(default_factory=list)


def _episode_unit(unit: Dict[str, Any], settings: Dict[str, Any], attempt: int, hook: Optional[UnitHook]) -> Tuple[Any, float]:
    """One benchmark episode, in a worker: its record and its run time (s)."""
    if hook is not None:
        hook(unit, attempt)
    started = time.perf_counter()
    record = _core.benchmark_episode(unit["task"], unit["seed"], unit["dynamics"], ids=unit.get("ids", "sim"), **settings)
    return record, time.perf_counter() - started


def _shard_unit(unit: Dict[str, Any], settings: Dict[str, Any], attempt: int, hook: Optional[UnitHook]) -> Tuple[Any, float]:
    """One push-data shard, in a worker: its bytes and its run time (s)."""
    if hook is not None:
        hook(unit, attempt)
    started = time.perf_counter()
    data = _core.generate_push_shard(**unit, **settings)
    return data, time.perf_counter() - started


def _ray(address: Optional[str], num_cpus: Optional[int], runtime_env: Optional[Dict[str, Any]], threads: int) -> Any:
    """Ray, started (or joined) unless this process already has it.

    The workers get ``RAYON_NUM_THREADS=threads`` (one Rust thread per unit
    CPU, so units on one node do not fight over cores) and, on a local Ray,
    this process's ``PYTHONPATH`` so that they import the same d3fields."""
    try:
        import ray
    except ImportError as e:  # pragma: no cover - the message is the point
        raise ImportError("d3fields.distributed needs Ray: pip install 'd3fields[ray]'") from e
    if ray.is_initialized():
        return ray
    env = dict(runtime_env or {})
    env_vars = {"RAYON_NUM_THREADS": str(threads), **env.get("env_vars", {})}
    if address is None and os.environ.get("PYTHONPATH"):
        env_vars.setdefault("PYTHONPATH", os.environ["PYTHONPATH"])
    env["env_vars"] = env_vars
    kwargs: Dict[str, Any] = dict(address=address, runtime_env=env, include_dashboard=False, log_to_driver=False)
    if address is None:
        kwargs["num_cpus"] = num_cpus
    ray.init(**kwargs)
    return ray


def _progress(done: int, total: int, label: str, enabled: bool) -> None:
    if not enabled:
        return
    if sys.stderr.isatty():
        print(f"\r{label}: {done}/{total}", end="\n" if done == total else "", file=sys.stderr, flush=True)
    else:
        print(f"{label}: {done}/{total}", file=sys.stderr, flush=True)


def _schedule(
    ray: Any,
    fn: Callable[..., Tuple[Any, float]],
    units: Sequence[Dict[str, Any]],
    settings: Dict[str, Any],
    *,
    threads: int,
    max_in_flight: Optional[int],
    hook: Optional[UnitHook],
    progress: bool,
    label: str,
) -> _Schedule:
    """Runs `fn` on every unit on Ray, each unit at most MAX_ATTEMPTS times;
    at most `max_in_flight` at once (None: twice the cluster's CPUs, so every
    worker has its next unit queued and `ray.wait` stays short)."""
    remote = ray.remote(num_cpus=threads, max_retries=0)(fn)
    results: List[Any] = [None] * len(units)
    unit_s = [0.0] * len(units)
    retries: List[UnitRetry] = []
    failures: List[UnitFailure] = []
    queue = [(i, 0) for i in range(len(units))]
    queue.reverse()
    pending: Dict[Any, Tuple[int, int]] = {}
    limit = max_in_flight or max(2 * int(ray.cluster_resources().get("CPU", 1)), 1)
    done = 0
    started = time.perf_counter()
    while queue or pending:
        while queue and len(pending) < limit:
            i, attempt = queue.pop()
            pending[remote.remote(units[i], settings, attempt, hook)] = (i, attempt)
        (ref,), _ = ray.wait(list(pending), num_returns=1)
        i, attempt = pending.pop(ref)
        try:
            results[i], unit_s[i] = ray.get(ref)
        except Exception as e:  # a RayTaskError (the unit raised) or a dead worker
            message = f"{type(e).__name__}: {e}".strip()
            if attempt + 1 < MAX_ATTEMPTS:
                retries.append(UnitRetry(dict(units[i]), attempt, message))
                queue.append((i, attempt + 1))
                continue
            failures.append(UnitFailure(dict(units[i]), attempt + 1, message))
        done += 1
        _progress(done, len(units), label, progress)
    return _Schedule(results, unit_s, retries, failures, time.perf_counter() - started)


def run_benchmark(
    tasks: Optional[Sequence[str]] = None,
    seeds: Optional[int] = None,
    dynamics: Optional[Sequence[str]] = None,
    *,
    first_seed: Optional[int] = None,
    push_budget: Optional[int] = None,
    samples: Optional[int] = None,
    iterations: Optional[int] = None,
    address: Optional[str] = None,
    num_cpus: Optional[int] = None,
    max_in_flight: Optional[int] = None,
    out_dir: Optional[str | os.PathLike[str]] = None,
    runtime_env: Optional[Dict[str, Any]] = None,
    progress: bool = True,
    _unit_hook: Optional[UnitHook] = None,
) -> BenchmarkResult:
    """The success benchmark on Ray: every episode of
    :func:`d3fields.benchmark_units` (``tasks``, ``seeds`` seeds from
    ``first_seed``, ``dynamics``; None: the Rust defaults, every task) run as
    one unit with ``push_budget``, ``samples`` and ``iterations``, and the
    table and JSON of :func:`d3fields.benchmark_report` (written to
    ``out_dir/rearrange_bench.md`` and ``.json`` when given, as
    ``rearrange_bench --out`` does). ``max_in_flight`` caps the units running
    at once (e.g. 1 to measure one worker; None: twice the cluster's CPUs,
    the rest wait on the driver); ``runtime_env`` is passed to
    ``ray.init``. Progress goes to stderr."""
    units, skipped = _core.benchmark_units(tasks, dynamics, first_seed, seeds)
    settings = dict(push_budget=push_budget, samples=samples, iterations=iterations)
    ray = _ray(address, num_cpus, runtime_env, 1)
    s = _schedule(ray, _episode_unit, units, settings, threads=1, max_in_flight=max_in_flight, hook=_unit_hook,
                  progress=progress, label="episodes")
    episodes = [r for r in s.results if r is not None]
    table, text = _core.benchmark_report(units, episodes)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "rearrange_bench.md").write_text(table)
        (out / "rearrange_bench.json").write_text(text)
    return BenchmarkResult(table, text, units, episodes, skipped, s.failures, s.retries, s.wall_s, s.unit_s)


def generate_push_data(
    categories: Optional[Sequence[str]],
    sequences: int,
    out_dir: str | os.PathLike[str],
    *,
    shard_size: Optional[int] = None,
    seed_base: Optional[int] = None,
    push_length_m: Optional[float] = None,
    address: Optional[str] = None,
    num_cpus: Optional[int] = None,
    max_in_flight: Optional[int] = None,
    runtime_env: Optional[Dict[str, Any]] = None,
    progress: bool = True,
    _unit_hook: Optional[UnitHook] = None,
) -> PushDataResult:
    """Simulates ``sequences`` push scenes (categories cycled, None: the
    objects' data set's) as the shards of :func:`d3fields.push_data_shards`
    on Ray, and writes each shard's bytes to ``out_dir/shard-*.safetensors``
    plus ``out_dir/shards.json`` (the shard specs and any failures). Train
    on them with ``train_dynamics -- --data OUT_DIR``."""
    shards = _core.push_data_shards(sequences, categories, shard_size, seed_base, push_length_m)
    ray = _ray(address, num_cpus, runtime_env, 1)
    s = _schedule(ray, _shard_unit, shards, {}, threads=1, max_in_flight=max_in_flight, hook=_unit_hook,
                  progress=progress, label="shards")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for shard, data in zip(shards, s.results):
        if data is not None:
            path = out / shard["name"]
            path.write_bytes(data)
            paths.append(path)
    manifest = {"shards": shards, "failures": [f.__dict__ for f in s.failures]}
    (out / "shards.json").write_text(json.dumps(manifest, indent=2))
    return PushDataResult(paths, shards, s.failures, s.retries, s.wall_s, s.unit_s)


def overhead_per_unit_s(wall_s: float, unit_s: Sequence[float], workers: int = 1) -> float:
    """Ray's cost per unit (scheduling, transfer, idle time) from a run's
    timings: the driver's wall time times the workers that were busy, minus
    the units' own run times, per unit. Exact with ``workers=1`` (a run with
    ``max_in_flight=1``); with more it also counts the workers' idle time at
    the end of the run."""
    if not unit_s:
        return 0.0
    return (wall_s * workers - sum(unit_s)) / len(unit_s)


def _import_d3fields() -> int:
    import d3fields  # noqa: F401  (the import is the warm-up)

    # Busy for a moment, so that the next warm-up task lands on another worker.
    time.sleep(0.5)
    return os.getpid()


def warm_up(
    workers: int,
    *,
    address: Optional[str] = None,
    num_cpus: Optional[int] = None,
    runtime_env: Optional[Dict[str, Any]] = None,
) -> int:
    """Starts Ray (as :func:`run_benchmark` would) and ``workers`` worker
    processes that have imported d3fields, so that a timed run does not count
    their start; returns the number of distinct worker processes seen."""
    ray = _ray(address, num_cpus, runtime_env, 1)
    remote = ray.remote(num_cpus=1)(_import_d3fields)
    return len(set(ray.get([remote.remote() for _ in range(workers)])))
