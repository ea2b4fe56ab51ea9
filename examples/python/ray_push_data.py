#!/usr/bin/env python3
"""Push data for the dynamics model, simulated on Ray as shards.

    python examples/python/ray_push_data.py [--sequences N] [--categories box,t_block,shoe,mug]
        [--shard-size N] [--seed-base N] [--push-cm X] [--out DIR]
        [--address auto|ray://HEAD:10001] [--num-cpus N] [--scaling]

Scene ``i`` has simulator seed ``seed_base + i`` and category
``categories[i % len]``, as ``train_dynamics`` numbers its scenes (the
left-out settings are the Rust defaults: the objects' four categories, seed
base 1000, 10 cm pushes, 16 scenes per shard). Each shard is one Ray unit;
the workers return its safetensors bytes and this process writes
``OUT/shard-00000.safetensors``, … and ``OUT/shards.json`` (default
``out/push_data``). Train on them with

    cargo run --release --example train_dynamics -- --data OUT

Without ``--address`` it starts a local Ray; ``--address auto`` joins the
cluster this machine belongs to, ``--address ray://HEAD:10001`` a remote one
through Ray Client (workers need the same d3fields installed).
``--scaling`` first generates the shards one at a time (1 worker, into
``OUT/1worker``), then on every CPU, checks both runs wrote the same bytes,
and prints the throughput of each, the speed-up and Ray's overhead per unit.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import List, Optional

from d3fields import distributed


def names(text: Optional[str]) -> Optional[List[str]]:
    return None if text is None else [t for t in text.split(",") if t]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sequences", type=int, default=64, help="scenes to simulate (one push each)")
    ap.add_argument("--categories", help="comma-separated (default: box,t_block,shoe,mug)")
    ap.add_argument("--shard-size", type=int)
    ap.add_argument("--seed-base", type=int)
    ap.add_argument("--push-cm", type=float)
    ap.add_argument("--out", default="out/push_data")
    ap.add_argument("--address", help='"auto" or "ray://HEAD:10001"; default: a local Ray')
    ap.add_argument("--num-cpus", type=int)
    ap.add_argument("--scaling", action="store_true", help="also run 1 worker first and print the figures")
    a = ap.parse_args()
    try:
        import ray
    except ImportError:
        print("ray_push_data: needs Ray: pip install './crates/d3fields-py[ray]'", file=sys.stderr)
        return 1
    kw = dict(
        shard_size=a.shard_size, seed_base=a.seed_base,
        push_length_m=None if a.push_cm is None else a.push_cm / 100.0,
        address=a.address, num_cpus=a.num_cpus,
    )
    distributed.warm_up(1, address=a.address, num_cpus=a.num_cpus)
    cpus = int(ray.cluster_resources().get("CPU", 1))
    distributed.warm_up(cpus, address=a.address, num_cpus=a.num_cpus)
    print(f"Ray: {cpus} CPUs; load {os.getloadavg()[0]:.2f}")
    single = None
    if a.scaling:
        print("1 worker:")
        single = distributed.generate_push_data(names(a.categories), a.sequences, Path(a.out) / "1worker",
                                                max_in_flight=1, **kw)
    print(f"{cpus} workers:")
    r = distributed.generate_push_data(names(a.categories), a.sequences, a.out, **kw)
    for f in r.failures:
        print(f"FAILED after {f.attempts} attempts: {f.unit}: {f.error}")
    for x in r.retries:
        print(f"retried (attempt {x.attempt + 1} failed): {x.unit}: {x.error}")
    size = sum(p.stat().st_size for p in r.paths)
    print(f"wrote {len(r.paths)} shards ({size} bytes) to {a.out}; "
          f"train with: cargo run --release --example train_dynamics -- --data {a.out}")
    scenes = sum(s["count"] for s in r.shards)
    print(f"{scenes} scenes in {r.wall_s:.1f} s on {cpus} workers: {scenes / r.wall_s:.2f} scenes/s")
    if single is not None:
        same = all(p.read_bytes() == (Path(a.out) / "1worker" / p.name).read_bytes() for p in r.paths)
        over = distributed.overhead_per_unit_s(single.wall_s, single.unit_s, 1)
        mean1 = sum(single.unit_s) / max(len(single.unit_s), 1)
        print(f"1 worker: {scenes} scenes in {single.wall_s:.1f} s: {scenes / single.wall_s:.2f} scenes/s; "
              f"shards {'identical' if same else 'DIFFERENT'} between the runs")
        print(f"speed-up {cpus} workers / 1 worker: {single.wall_s / r.wall_s:.2f}x (target >= 1.7x on 2 cores)")
        print(f"Ray overhead per unit (1 worker: driver wall - units' run time): {over * 1e3:.1f} ms "
              f"= {100 * over / mean1:.2f} % of the mean shard {mean1:.2f} s")
        if not same:
            return 1
    return 1 if r.failures else 0


if __name__ == "__main__":
    sys.exit(main())
