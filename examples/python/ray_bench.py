#!/usr/bin/env python3
"""The success benchmark on Ray: ``rearrange_bench``'s table and JSON with its
episodes spread over Ray workers.

    python examples/python/ray_bench.py [--seeds N] [--first-seed N] [--tasks a,b]
        [--dynamics gnn,sim] [--budget N] [--samples K] [--iterations I]
        [--address auto|ray://HEAD:10001] [--num-cpus N] [--out DIR]
        [--scaling] [--check-serial]

Without ``--address`` it starts a local Ray on this machine (``--num-cpus``
caps it); ``--address auto`` joins the cluster this machine belongs to
(``ray start --head`` on one node, ``ray start --address HEAD:6379`` on the
others, each with the same d3fields installed), ``--address
ray://HEAD:10001`` a remote cluster through Ray Client. Every left-out
setting is the Rust default (every task, 20 seeds, gnn and sim, 15 pushes).
It writes ``OUT/rearrange_bench.md`` and ``.json`` (default ``out/ray``), in
``rearrange_bench``'s format, and prints the table and the timings.

``--scaling`` runs the units twice, first one at a time (1 worker), then on
every CPU Ray has, and prints the throughput of each, the speed-up, Ray's
overhead per unit (the 1-worker run's driver wall time minus the units' own
run times, per unit, against the mean episode time) and a planning figure:
what 1000 seeds of every task and dynamics would take on 16 nodes like this
one, from the measured per-episode times. ``--check-serial`` also runs the
benchmark in this process (the code ``rearrange_bench`` runs) and checks the
JSON is the same except the timings.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from collections import defaultdict
from typing import Dict, List, Tuple

import d3fields
from d3fields import distributed

TIMING = re.compile(r'"(mean_planning_s|wall_s)": [-+0-9.eE]+')


def names(text: str | None) -> List[str] | None:
    return None if text is None else [t for t in text.split(",") if t]


def per_pair_means(units: List[dict], unit_s: List[float]) -> Dict[Tuple[str, str], float]:
    sums: Dict[Tuple[str, str], List[float]] = defaultdict(list)
    for u, t in zip(units, unit_s):
        if t > 0:
            sums[(u["task"], u["dynamics"])].append(t)
    return {k: sum(v) / len(v) for k, v in sums.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int)
    ap.add_argument("--first-seed", type=int)
    ap.add_argument("--tasks", help="comma-separated (default: every task, d3fields.rearrange_tasks())")
    ap.add_argument("--dynamics", help="comma-separated gnn,sim")
    ap.add_argument("--budget", type=int, help="pushes per episode")
    ap.add_argument("--samples", type=int, help="MPPI samples (default: the dynamics' own)")
    ap.add_argument("--iterations", type=int, help="MPPI iterations (default: the dynamics' own)")
    ap.add_argument("--address", help='"auto" or "ray://HEAD:10001"; default: a local Ray')
    ap.add_argument("--num-cpus", type=int, help="CPUs of the local Ray (default: all)")
    ap.add_argument("--out", default="out/ray")
    ap.add_argument("--scaling", action="store_true", help="also run 1 worker first and print the figures")
    ap.add_argument("--check-serial", action="store_true", help="compare with the one-process benchmark")
    a = ap.parse_args()
    try:
        import ray
    except ImportError:
        print("ray_bench: needs Ray: pip install './crates/d3fields-py[ray]'", file=sys.stderr)
        return 1

    kw = dict(
        tasks=names(a.tasks), seeds=a.seeds, dynamics=names(a.dynamics), first_seed=a.first_seed,
        push_budget=a.budget, samples=a.samples, iterations=a.iterations,
    )
    ray_kw = dict(address=a.address, num_cpus=a.num_cpus)
    distributed.warm_up(1, **ray_kw)
    cpus = int(ray.cluster_resources().get("CPU", 1))
    distributed.warm_up(cpus, **ray_kw)
    nodes = max(1, len([n for n in ray.nodes() if n.get("Alive")]))
    print(f"Ray: {nodes} node(s), {cpus} CPUs; CPU {cpu_model()}; load {os.getloadavg()[0]:.2f}")

    single = None
    if a.scaling:
        print("1 worker:")
        single = distributed.run_benchmark(**kw, **ray_kw, max_in_flight=1)
    print(f"{cpus} workers:")
    r = distributed.run_benchmark(**kw, **ray_kw, out_dir=a.out)
    for line in r.skipped:
        print(line)
    for f in r.failures:
        print(f"FAILED after {f.attempts} attempts: {f.unit}: {f.error}")
    for x in r.retries:
        print(f"retried (attempt {x.attempt + 1} failed): {x.unit}: {x.error}")
    print()
    print(r.table)
    print(f"wrote {a.out}/rearrange_bench.md, rearrange_bench.json")

    n = len(r.units)
    ran = [t for t in r.unit_s if t > 0]
    mean_episode_s = sum(ran) / max(len(ran), 1)
    print(f"{n} episodes in {r.wall_s:.1f} s on {cpus} workers: {n / r.wall_s * 3600:.0f} episodes/h; "
          f"mean episode {mean_episode_s:.2f} s")
    if single is not None:
        n1 = len(single.units)
        over = distributed.overhead_per_unit_s(single.wall_s, single.unit_s, 1)
        mean1 = sum(single.unit_s) / max(n1, 1)
        speedup = single.wall_s / r.wall_s
        print(f"1 worker: {n1} episodes in {single.wall_s:.1f} s: {n1 / single.wall_s * 3600:.0f} episodes/h")
        print(f"speed-up {cpus} workers / 1 worker: {speedup:.2f}x (target >= 1.7x on 2 cores)")
        print(f"Ray overhead per unit (1 worker: driver wall - units' run time): {over * 1e3:.1f} ms "
              f"= {100 * over / mean1:.2f} % of the mean episode {mean1:.2f} s (target <= 5 %)")
        means = per_pair_means(single.units, single.unit_s)
        # Every task and dynamics the benchmark runs, measured or not.
        all_units, _ = d3fields.benchmark_units(seeds=1)
        pairs = [(u["task"], u["dynamics"]) for u in all_units]
        missing = [p for p in pairs if p not in means]
        if missing:
            print(f"planning figure: not measured for {missing}; run --scaling without --tasks/--dynamics for it")
        else:
            core_s = 1000 * sum(means[p] for p in pairs)
            efficiency = speedup / cpus
            cores = 16 * cpus // nodes
            print(f"planning: 1000 seeds x {len(pairs)} task/dynamics pairs = {1000 * len(pairs)} episodes, "
                  f"{core_s / 3600:.1f} core-hours at these episode times (1 worker, 1 thread each); "
                  f"on 16 nodes of {cpus // nodes} cores: {core_s / cores / 3600:.2f} h with every core busy, "
                  f"{core_s / (cores * efficiency) / 3600:.2f} h at the measured "
                  f"{100 * efficiency:.0f} % parallel efficiency")
    if a.check_serial:
        t = time.perf_counter()
        _, serial_json = d3fields.rearrange_bench(**kw)
        same = TIMING.sub("T", serial_json) == TIMING.sub("T", r.json)
        print(f"serial run ({time.perf_counter() - t:.1f} s): JSON {'equal' if same else 'DIFFERENT'} except timings")
        if not same:
            return 1
    return 1 if r.failures else 0


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


if __name__ == "__main__":
    sys.exit(main())
