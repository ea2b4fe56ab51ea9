"""d3fields.distributed on a local Ray with 2 CPUs: the benchmark on Ray
equals the one-process benchmark (the code `rearrange_bench` runs) byte for
byte except timings, push-data shards are the same bytes as in-process and
train-ready, a unit that raises is retried once and then reported, and a
worker killed mid-unit is retried and the run completes."""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path
from typing import Any, Dict, Iterator

import pytest

import d3fields
from d3fields import distributed

ray = pytest.importorskip("ray", reason="ray is installed by requirements-test.txt (make test-python)")

# Tiny episodes: one push, a small planner.
TINY = dict(push_budget=1, samples=8, iterations=1)
TIMING = re.compile(r'"(mean_planning_s|wall_s)": [-+0-9.eE]+')


@pytest.fixture(scope="module", autouse=True)
def local_ray() -> Iterator[None]:
    """One local Ray for the module; its workers import this d3fields (the
    test's PYTHONPATH) and get this module's hooks by value."""
    package_root = str(Path(d3fields.__file__).resolve().parent.parent)
    path = os.pathsep.join(p for p in [package_root, os.environ.get("PYTHONPATH", "")] if p)
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": {"PYTHONPATH": path, "RAYON_NUM_THREADS": "1"}},
    )
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    ray.shutdown()


def masked(text: str) -> str:
    return TIMING.sub(r'"\1": T', text)


def rows_without_timing(table: str) -> list:
    return [line.rsplit("|", 2)[0] for line in table.splitlines()]


def test_the_benchmark_on_ray_equals_the_serial_one() -> None:
    # push_single only: a one-push episode of the other tasks takes 2-3 times
    # as long (the equality over every task is a benchmark-size check, see
    # examples/python/ray_bench.py --check-serial).
    tasks = ["push_single"]
    serial_table, serial_json = d3fields.rearrange_bench(tasks=tasks, dynamics=["gnn"], seeds=4, **TINY)
    r = distributed.run_benchmark(tasks, 4, ["gnn"], progress=False, **TINY)
    assert not r.failures and not r.retries
    assert len(r.episodes) == 4 * len(tasks)
    assert [(e["task"], e["seed"]) for e in r.episodes] == [(t, s) for t in tasks for s in range(4)]
    assert masked(r.json) == masked(serial_json)
    assert rows_without_timing(r.table) == rows_without_timing(serial_table)
    assert r.table.startswith("| task | dynamics | ids | episodes | success |")
    # The masking hides the timings only: the records' other values differ
    # between seeds, and every record has both timings.
    records = json.loads(r.json)
    assert len({rec["initial_error_m"] for rec in records}) == len(records)
    assert masked(r.json).count('": T') == 2 * len(records)
    assert len(r.unit_s) == len(r.units) and all(t > 0 for t in r.unit_s)


def raise_on_seed_2_or_3(unit: Dict[str, Any], attempt: int) -> None:
    if unit["seed"] in (2, 3):
        raise RuntimeError(f"injected failure, attempt {attempt}")


def exit_on_shard_1_first_attempt(unit: Dict[str, Any], attempt: int) -> None:
    """Kills the worker (no exception, no clean-up) in the middle of shard 1's first attempt."""
    if unit["seed_base"] == 1 and attempt == 0:
        os._exit(3)


def test_a_unit_that_raises_is_retried_once_then_reported() -> None:
    # A benchmark whose units are skipped before they run (the hook raises
    # first on seed 2), so the test costs two episodes.
    r = distributed.run_benchmark(["push_single"], 3, ["gnn"], first_seed=1, progress=False,
                                  _unit_hook=raise_on_seed_2_or_3, **TINY)
    assert [e["seed"] for e in r.episodes] == [1]
    assert sorted((x.unit["seed"], x.attempt) for x in r.retries) == [(2, 0), (3, 0)]
    assert sorted((f.unit["seed"], f.attempts) for f in r.failures) == [(2, 2), (3, 2)]
    assert all("injected failure, attempt 1" in f.error for f in r.failures)
    assert r.failures[0].unit == {"task": "push_single", "seed": r.failures[0].unit["seed"], "dynamics": "gnn", "ids": "sim"}
    # The table counts every unit; the two that failed count as failures.
    assert "| push_single | gnn | sim | 3 |" in r.table


def test_a_worker_killed_mid_unit_is_retried_and_the_run_completes(tmp_path: Path) -> None:
    r = distributed.generate_push_data(
        ["box", "t_block"], 4, tmp_path, shard_size=1, seed_base=0, progress=False,
        _unit_hook=exit_on_shard_1_first_attempt,
    )
    assert not r.failures
    assert [(x.unit["seed_base"], x.attempt) for x in r.retries] == [(1, 0)]
    assert [p.name for p in r.paths] == [f"shard-{k:05}.safetensors" for k in range(4)]
    # Each file is the bytes of its shard generated in this process.
    for shard, path in zip(r.shards, r.paths):
        assert path.read_bytes() == d3fields.generate_push_shard(**shard)
    manifest = json.loads((tmp_path / "shards.json").read_text())
    assert manifest["failures"] == [] and len(manifest["shards"]) == 4


def test_shards_number_the_scenes_as_one_data_set() -> None:
    shards = d3fields.push_data_shards(5, ["box", "t_block", "shoe"], shard_size=2, seed_base=10)
    assert [(s["seed_base"], s["count"], s["categories"][0]) for s in shards] == [
        (10, 2, "box"),
        (12, 2, "shoe"),
        (14, 1, "t_block"),
    ]
    with pytest.raises(ValueError, match="shard_size"):
        d3fields.push_data_shards(5, shard_size=0)
    with pytest.raises(ValueError, match="categories"):
        d3fields.push_data_shards(5, ["teapot"])


def test_report_errors_name_the_argument() -> None:
    units, _ = d3fields.benchmark_units(["push_single"], ["gnn"], 0, 1)
    with pytest.raises(ValueError, match="episodes"):
        d3fields.benchmark_report(units, [{"task": "push_single"}])
    with pytest.raises(ValueError, match="task"):
        d3fields.benchmark_units(["push_everything"])
    with pytest.raises(ValueError, match="dynamics"):
        d3fields.benchmark_units(dynamics=["physics"])
