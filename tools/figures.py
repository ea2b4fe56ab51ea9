#!/usr/bin/env python3
"""Figures by one command: run the benchmark set on this machine and write
``docs/results/<machine>.md``.

    python3 tools/figures.py                     # everything (see the parts below)
    python3 tools/figures.py --seeds 2           # the rearrangement benchmark on 2 seeds per task
    python3 tools/figures.py --parts criterion   # only the criterion benches
    make figures                                 # the same as the first line

The parts (``--parts``, comma-separated; default all of them):

* ``criterion``: every ``[[bench]]`` of the root ``Cargo.toml`` (or
  ``--benches a,b``), run with ``CRITERION_HOME`` pointed at a fresh folder,
  so that every row comes from this run's saved estimates (median and its
  95 % interval) and never from an earlier one; what a bench prints beside
  criterion's own lines (SIMD level, workload sizes) is kept under its table;
* ``rearrange``: ``rearrange_bench`` (``--seeds``, ``--tasks``, ``--dynamics``,
  ``--ids``); its table is the library's own (``bench_table``), from this
  run's episodes. The full run, 20 seeds of every task, takes hours on two
  cores (see ``docs/results.md``): choose a subset of seeds by flag, and the
  file says which seeds it ran;
* ``open3d``: ``benches/open3d_room.py`` on the room and on the far frame
  that ``room_scene`` writes, when ``open3d`` imports (``pip install
  open3d-cpu``; Debian's ``libusb-1.0-0``); skipped, saying so, otherwise;
* ``models``: ``benches/models_cpu.py`` (the perception models at their real
  sizes with random weights), when ``torch``, ``transformers`` and the
  ``d3fields`` wheel import; skipped, saying so, otherwise.

The file names the machine (``lscpu``'s model name, family and model, the
SIMD level the benches ran at), the date, the commit (with ``+dirty`` when
the tree has uncommitted changes) and the toolchain, then every table, each
with the command that made it. ``--simd avx2|scalar`` caps the kernels'
instruction set (``D3FIELDS_SIMD``) and goes into the file's name.
``--readme`` also rewrites the headline table of ``README.md`` (between
its ``figures:headline`` markers) from this run. Nothing is edited by hand:
rerun the command to refresh a file.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

REPO = Path(__file__).resolve().parent.parent
PARTS = ("criterion", "rearrange", "open3d", "models")
HEADLINE_START = "<!-- figures:headline:start (tools/figures.py --readme writes this table) -->"
HEADLINE_END = "<!-- figures:headline:end -->"
INDEX_START = "<!-- figures:index:start (tools/figures.py writes this list) -->"
INDEX_END = "<!-- figures:index:end -->"


# ---------------------------------------------------------------- the machine


def lscpu() -> Dict[str, str]:
    """``lscpu``'s fields as a dict (empty where lscpu is missing)."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return {}
    fields = {}
    for line in out.splitlines():
        key, sep, value = line.partition(":")
        if sep:
            fields[key.strip()] = value.strip()
    return fields


def simd_of_flags(flags: Sequence[str]) -> str:
    """The best level the project's kernels use on a CPU with these flags
    (``d3fields_core::SimdLevel::detect``'s rule: AVX-512F, else AVX2 + FMA +
    F16C, else scalar)."""
    have = set(flags)
    if {"avx512f", "avx2", "fma", "f16c"} <= have:
        return "avx512"
    if {"avx2", "fma", "f16c"} <= have:
        return "avx2"
    return "scalar"


def machine_info(simd_cap: Optional[str]) -> Dict[str, str]:
    """What names this machine in a results file."""
    f = lscpu()
    flags = f.get("Flags", "").split()
    detected = simd_of_flags(flags)
    order = ["scalar", "avx2", "avx512"]
    level = detected if simd_cap is None else order[min(order.index(detected), order.index(simd_cap))]
    return {
        "model_name": f.get("Model name", "unknown CPU"),
        "family": f.get("CPU family", "?"),
        "model": f.get("Model", "?"),
        "cpus": f.get("CPU(s)", str(os.cpu_count())),
        "simd_detected": detected,
        "simd": level,
        "avx512_extensions": " ".join(sorted(x for x in flags if x.startswith("avx512"))) or "none",
    }


def machine_slug(m: Dict[str, str]) -> str:
    """The results file's name: model name, family and model, SIMD level run at."""
    name = re.sub(r"\(r\)|\(tm\)|processor|cpu|@.*$", "", m["model_name"].lower())
    name = re.sub(r"[^a-z0-9]+", "-", name).strip("-") or "unknown"
    slug = f"{name}-f{m['family']}m{m['model']}-{m['simd_detected']}"
    if m["simd"] != m["simd_detected"]:
        slug += f"-at-{m['simd']}"
    return re.sub(r"[^a-z0-9.-]+", "-", slug.lower())


def commit() -> str:
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True).stdout.strip()

    head = git("rev-parse", "--short=12", "HEAD") or "unknown"
    return head + ("+dirty" if git("status", "--porcelain", "--untracked-files=no") else "")


def tool_version(cmd: List[str]) -> str:
    try:
        return subprocess.run(cmd, capture_output=True, text=True).stdout.strip()
    except OSError:
        return "not found"


# ---------------------------------------------------------------- criterion


def bench_names() -> List[str]:
    """The ``[[bench]]`` names of the root Cargo.toml, in file order."""
    text = (REPO / "Cargo.toml").read_text()
    return re.findall(r'\[\[bench\]\]\s*\nname\s*=\s*"([^"]+)"', text)


def fmt_time(ns: float) -> str:
    """A duration in ns with three significant digits and a fitting unit."""
    for unit, scale in (("s", 1e9), ("ms", 1e6), ("µs", 1e3)):
        if ns >= scale:
            return f"{ns / scale:.3g} {unit}"
    return f"{ns:.3g} ns"


def fmt_throughput(throughput: Optional[Dict[str, Any]], median_ns: float) -> str:
    """Criterion's throughput (``{"Elements": n}`` or ``{"Bytes": n}``) per second."""
    if not throughput or median_ns <= 0:
        return ""
    kind, n = next(iter(throughput.items()))
    rate = float(n) / (median_ns * 1e-9)
    if kind in ("Bytes", "BytesDecimal"):
        return f"{rate / 1e9:.3g} GB/s"
    return f"{rate:.3g} elements/s"


def read_criterion(home: Path) -> List[Dict[str, Any]]:
    """Every benchmark saved under a ``CRITERION_HOME``: group, function,
    median with its 95 % interval (ns), throughput, in path order."""
    rows = []
    for est in sorted(home.rglob("new/estimates.json")):
        meta_path = est.parent / "benchmark.json"
        if not meta_path.is_file():
            continue
        meta = json.loads(meta_path.read_text())
        median = json.loads(est.read_text())["median"]
        rows.append({
            "group": meta.get("group_id", ""),
            "function": meta.get("function_id") or meta.get("value_str") or "",
            "median_ns": float(median["point_estimate"]),
            "low_ns": float(median["confidence_interval"]["lower_bound"]),
            "high_ns": float(median["confidence_interval"]["upper_bound"]),
            "throughput": meta.get("throughput"),
        })
    return rows


def criterion_tables(rows: List[Dict[str, Any]]) -> str:
    """One markdown table per criterion group."""
    out: List[str] = []
    for group in dict.fromkeys(r["group"] for r in rows):
        out += [f"**{group}**", "", "| benchmark | median | 95 % interval | throughput |", "|---|---:|---|---|"]
        for r in (r for r in rows if r["group"] == group):
            out.append(f"| {r['function']} | {fmt_time(r['median_ns'])} | "
                       f"{fmt_time(r['low_ns'])} – {fmt_time(r['high_ns'])} | "
                       f"{fmt_throughput(r['throughput'], r['median_ns'])} |")
        out.append("")
    return "\n".join(out)


CARGO_NOISE = re.compile(r"^\s*(Compiling|Finished|Running|Blocking|Downloading|Downloaded|Updating|Locking)\b")


def bench_printed(stderr: str) -> List[str]:
    """What a bench binary printed itself (to stderr), without cargo's lines."""
    return [line for line in stderr.splitlines() if line.strip() and not CARGO_NOISE.match(line)]


def run(cmd: List[str], log: Callable[[str], None], env: Optional[Dict[str, str]] = None,
        timeout: Optional[float] = None) -> subprocess.CompletedProcess:
    log("$ " + " ".join(cmd))
    r = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)
    if r.returncode != 0:
        sys.stderr.write(r.stdout[-4000:] + r.stderr[-4000:])
        raise SystemExit(f"error: `{' '.join(cmd)}` exited with {r.returncode}")
    return r


def part_criterion(args: argparse.Namespace, env: Dict[str, str], work: Path,
                   log: Callable[[str], None]) -> Tuple[str, List[Dict[str, Any]]]:
    benches = args.benches.split(",") if args.benches else bench_names()
    unknown = sorted(set(benches) - set(bench_names()))
    if unknown:
        raise SystemExit(f"error: no such bench {', '.join(unknown)}; the benches are {', '.join(bench_names())}")
    run(["cargo", "bench", "--no-run", *sum((["--bench", b] for b in benches), [])], log, env)
    sections, all_rows = [], []
    for bench in benches:
        home = work / "criterion" / bench
        if home.exists():
            shutil.rmtree(home)
        home.mkdir(parents=True)
        t = time.perf_counter()
        crit_args = ["--measurement-time", str(args.measurement_time)] if args.measurement_time else []
        crit_args += ["--warm-up-time", str(args.warm_up_time)] if args.warm_up_time else []
        r = run(["cargo", "bench", "--bench", bench, "--", *crit_args], log, {**env, "CRITERION_HOME": str(home)})
        seconds = time.perf_counter() - t
        rows = read_criterion(home)
        for row in rows:
            row["bench"] = bench
        all_rows += rows
        printed = bench_printed(r.stderr)
        cmd = f"cargo bench --bench {bench}" + (f" -- {' '.join(crit_args)}" if crit_args else "")
        sections.append(f"### `{bench}`\n\n`{cmd}` ({seconds:.0f} s)\n\n" + criterion_tables(rows)
                        + ("\nPrinted by the bench:\n\n```\n" + "\n".join(printed) + "\n```\n" if printed else ""))
    return "## Criterion benches\n\n" + "\n".join(sections), all_rows


# ---------------------------------------------------------------- rearrange_bench


def part_rearrange(args: argparse.Namespace, env: Dict[str, str], work: Path,
                   log: Callable[[str], None]) -> Tuple[str, List[Dict[str, Any]]]:
    out = work / "rearrange"
    flags = ["--seeds", str(args.seeds), "--first-seed", str(args.first_seed)]
    for name in ("tasks", "dynamics", "ids"):
        value = getattr(args, name)
        if value:
            flags += [f"--{name}", value]
    t = time.perf_counter()
    run(["cargo", "run", "--release", "--example", "rearrange_bench", "--", *flags, "--out", str(out)], log, env)
    seconds = time.perf_counter() - t
    table = (out / "rearrange_bench.md").read_text().strip()
    episodes = json.loads((out / "rearrange_bench.json").read_text())
    last = args.first_seed + args.seeds - 1
    text = (f"## Rearrangement (`rearrange_bench`)\n\n"
            f"`cargo run --release --example rearrange_bench -- {' '.join(flags)}` ({seconds:.0f} s, "
            f"{len(episodes)} episodes, seeds {args.first_seed}–{last} of each task"
            + ("; a subset: the full benchmark is 20 seeds" if args.seeds < 20 else "") + ")\n\n" + table + "\n")
    return text, episodes


# ---------------------------------------------------------------- Open3D room


def importable(*modules: str) -> Optional[str]:
    """None when every module imports in a fresh interpreter, else the error."""
    code = "; ".join(f"import {m}" for m in modules)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    return None if r.returncode == 0 else (r.stderr.strip().splitlines() or ["import failed"])[-1]


def open3d_rows(case: str, rep: Dict[str, Any]) -> str:
    q, o = rep["ours"], rep["open3d"]
    qs, os_ = q["surface"], o["surface"]
    return (f"| {case} | {q['best_surface_s'] * 1e3:.0f} ms / {q['best_total_s']:.2f} s | "
            f"{o['best_total_s'] * 1e3:.0f} ms | {rep['speedup_open3d_over_our_surface']:.2f}× | "
            f"{o['best_total_s'] / q['best_total_s']:.2f}× | {q['peak_rss_mib']:.0f} / {o['peak_rss_mib']:.0f} MiB | "
            f"{qs['vertex_distance_median_m'] * 1e3:.2f} / {os_['vertex_distance_median_m'] * 1e3:.2f} mm | "
            f"{qs['vertex_distance_p90_m'] * 1e3:.2f} / {os_['vertex_distance_p90_m'] * 1e3:.2f} mm | "
            f"{qs['completeness_1cm'] * 100:.1f} / {os_['completeness_1cm'] * 100:.1f} % |")


def part_open3d(args: argparse.Namespace, env: Dict[str, str], work: Path,
                log: Callable[[str], None]) -> Tuple[str, Dict[str, Any]]:
    missing = importable("open3d", "numpy")
    if missing:
        return (f"## Room scale against Open3D\n\nNot run: `import open3d` failed here ({missing}); "
                "`pip install open3d-cpu` and Debian's `libusb-1.0-0` bring it.\n"), {}
    run(["cargo", "build", "--release", "--example", "room_scene", "--example", "reconstruct"], log, env)
    room_scene = str(REPO / "target/release/examples/room_scene")
    cases = [("room, 4 mm", "room", [], ["--step", "0.004", "--mu", "0.012"]),
             ("room, 8 mm", "room", [], ["--step", "0.008", "--mu", "0.024"]),
             ("one far frame to 10.6 m, 4 mm", "far", ["--far"], ["--step", "0.004", "--mu", "0.012", "--long"]),
             ("room, 4 mm, noise-aware", "room", [],
              ["--step", "0.004", "--mu", "0.012", "--noise-k", "3", "--smooth-depth"]),
             ("one far frame, 4 mm, noise-aware", "far", ["--far"],
              ["--step", "0.004", "--mu", "0.012", "--long", "--noise-k", "3", "--smooth-depth"])]
    reports, rows, commands = {}, [], []
    for case, data, scene_flags, flags in cases:
        data_dir = work / data
        if not data_dir.exists():
            run([room_scene, str(data_dir), *scene_flags], log, env)
        out_json = work / f"open3d_{len(reports)}.json"
        cmd = [sys.executable, "benches/open3d_room.py", str(data_dir), *flags, "--runs", str(args.open3d_runs),
               "--json", str(out_json)]
        run(cmd, log, env)
        reports[case] = json.loads(out_json.read_text())
        rows.append(open3d_rows(case, reports[case]))
        commands.append(f"`{' '.join(['room_scene', 'DIR', *scene_flags])}`; `python3 benches/open3d_room.py DIR "
                        f"{' '.join(flags)} --runs {args.open3d_runs}`")
    first = next(iter(reports.values()))
    text = ("## Room scale against Open3D\n\n"
            + "".join(f"- {c}\n" for c in commands)
            + f"\nOpen3D {first['open3d']['version']} tensor `VoxelBlockGrid` on the CPU, same frames, voxel size "
            "and truncation, best of the runs; ours: `reconstruct`'s surface time / its whole run with every "
            "file written; peak memory of the whole run; vertex errors against the scene's exact surfaces; "
            "completeness = true surface samples within 1 cm of a vertex. The noise-aware rows: ours with the "
            "truncation μ_i = max(μ, 3·σ(z)) and the depth smoothed where σ(z) > 4 mm (`reconstruct --noise-k 3 "
            "--smooth-depth`), Open3D on the raw depth with its fixed truncation.\n\n"
            "| case | ours: surface / whole run | Open3D integrate + extract | Open3D / our surface | "
            "Open3D / our whole run | peak memory ours / Open3D | median vertex error ours / Open3D | "
            "p90 ours / Open3D | completeness ours / Open3D |\n|---|---|---|---|---|---|---|---|---|\n"
            + "\n".join(rows) + "\n")
    return text, reports


# ---------------------------------------------------------------- perception models


def part_models(args: argparse.Namespace, env: Dict[str, str], work: Path,
                log: Callable[[str], None]) -> Tuple[str, Dict[str, Any]]:
    missing = importable("torch", "transformers", "d3fields.models")
    if missing:
        return (f"## Perception models on the CPU\n\nNot run: the models' packages do not import here "
                f"({missing}); `pip install './crates/d3fields-py[models]'` brings them.\n"), {}
    out_json = work / "models_cpu.json"
    cmd = [sys.executable, "benches/models_cpu.py", "--out", str(out_json)]
    if args.models_cases:
        cmd += ["--cases", args.models_cases]
    if args.models_repeats:
        cmd += ["--repeats", str(args.models_repeats)]
    r = run(cmd, log, env)
    report = json.loads(out_json.read_text())
    machine_line = next((line for line in r.stdout.splitlines() if "torch" in line), "")
    table = "\n".join(line for line in r.stdout.splitlines() if line.startswith("|"))
    shown = [c for i, c in enumerate(cmd[1:]) if c != "--out" and cmd[i] != "--out"]
    text = (f"## Perception models on the CPU\n\n`python3 {' '.join(shown)}` (random weights at the real "
            "sizes through `d3fields.models`; seconds per frame are the median of the runs)\n\n"
            + machine_line + "\n\n" + table + "\n")
    return text, report


# ---------------------------------------------------------------- headline


def find_row(rows: List[Dict[str, Any]], group_prefix: str, function: str) -> Optional[Dict[str, Any]]:
    for r in rows:
        if r["group"].startswith(group_prefix) and r["function"] == function:
            return r
    return None


def headline(m: Dict[str, str], stamp: str, crit: List[Dict[str, Any]], episodes: List[Dict[str, Any]],
             o3d: Dict[str, Any], results_link: str) -> str:
    """The README's one table: a few figures of this run, naming its machine."""
    lines = ["| what | figure | command |", "|---|---|---|"]

    def crit_line(label: str, group: str, function: str, bench: str, per_second: bool = False) -> None:
        r = find_row(crit, group, function)
        if r is None:
            return
        figure = fmt_time(r["median_ns"])
        if per_second:
            figure += f" = {1e9 / r['median_ns']:.1f} frames/s"
        lines.append(f"| {label} | {figure} | `cargo bench --bench {bench}` |")

    crit_line("W1 (4 views 480×640, C = 1024): views → PCA-coloured mesh", "W1 representation", "total (sparse)",
              "representation")
    crit_line("W1 geometry pass, 1.925 M points", "W1 geometry pass", m["simd"].replace("avx512", "Avx512")
              .replace("avx2", "Avx2").replace("scalar", "Scalar"), "field")
    crit_line("one tracking frame, 4 instances × 100 keypoints", "tracking frame", "Tracker::step", "tracking", True)
    crit_line("one MPPI iteration through the learned dynamics, K = 128", "mppi", "gnn_k128_push5", "mppi")
    if episodes:
        by_task: Dict[str, List[Dict[str, Any]]] = {}
        for e in episodes:
            if e.get("dynamics") in ("gnn", "rigid") and e.get("ids") == "sim":
                by_task.setdefault(e["task"], []).append(e)
        seeds = sorted({e["seed"] for eps in by_task.values() for e in eps})
        if seeds:
            counts = ", ".join(f"`{task}` {sum(1 for e in eps if e.get('success'))}/{len(eps)}"
                               for task, eps in by_task.items())
            lines.append(f"| rearrangement successes (pushes: learned dynamics; pick-and-place: rigid; "
                         f"the simulator's ids; seeds {seeds[0]}–{seeds[-1]}) | {counts} | `rearrange_bench` |")
    if "room, 4 mm" in o3d:
        rep = o3d["room, 4 mm"]
        lines.append(f"| room at 4 mm: our surface / Open3D's integrate + extract | "
                     f"{rep['ours']['best_surface_s']:.2f} / {rep['open3d']['best_total_s']:.2f} s "
                     f"({rep['speedup_open3d_over_our_surface']:.1f}×) | `benches/open3d_room.py` |")
    caption = (f"{m['model_name']} (family {m['family']}, model {m['model']}), {m['cpus']} CPUs, SIMD level "
               f"{m['simd']}; {stamp}; every figure of that run in [{results_link}]({results_link}).")
    return "\n".join([HEADLINE_START, *lines, "", caption, HEADLINE_END])


def replace_between(text: str, start_marker: str, end_marker: str, block: str) -> str:
    """``text`` with everything from ``start_marker`` to ``end_marker``
    (both included) replaced by ``block``."""
    start, end = text.find(start_marker), text.find(end_marker)
    if start < 0 or end < start:
        raise SystemExit(f"error: no {start_marker!r} ... {end_marker!r} markers")
    return text[:start] + block + text[end + len(end_marker):]


def results_index(folder: Path) -> str:
    """The list of results files in ``folder``: each file's title and its
    date and commit line, newest first."""
    entries = []
    for path in sorted(folder.glob("*.md")):
        lines = path.read_text().splitlines()
        if not lines or not lines[0].startswith("# Figures: "):
            continue
        date = next((ln[len("- date: "):] for ln in lines if ln.startswith("- date: ")), "")
        entries.append((date, f"- [{path.name}]({folder.name}/{path.name}): {lines[0][len('# Figures: '):]}; {date}"))
    entries.sort(reverse=True)
    return "\n".join([INDEX_START, "", *(e for _, e in entries), "", INDEX_END])


# ---------------------------------------------------------------- main


def parse(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--parts", default=",".join(PARTS), help=f"comma-separated, of {', '.join(PARTS)}")
    p.add_argument("--benches", default="", help="comma-separated criterion benches (default: every one)")
    p.add_argument("--measurement-time", type=float, default=0.0, help="criterion seconds per bench (0: its own)")
    p.add_argument("--warm-up-time", type=float, default=0.0, help="criterion warm-up seconds (0: its own)")
    p.add_argument("--seeds", type=int, default=20, help="rearrange_bench seeds per task (the full run is 20)")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--tasks", default="", help="rearrange_bench --tasks (default: every task)")
    p.add_argument("--dynamics", default="gnn", help="rearrange_bench --dynamics")
    p.add_argument("--ids", default="sim", help="rearrange_bench --ids")
    p.add_argument("--open3d-runs", type=int, default=3)
    p.add_argument("--models-cases", default="", help="benches/models_cpu.py --cases (default: every case)")
    p.add_argument("--models-repeats", type=int, default=0, help="benches/models_cpu.py --repeats (0: its own)")
    p.add_argument("--simd", choices=["avx2", "scalar"], help="cap the kernels' SIMD level (D3FIELDS_SIMD)")
    p.add_argument("--out", type=Path, default=REPO / "docs/results", help="folder of the results files")
    p.add_argument("--readme", action="store_true", help="rewrite README.md's headline table from this run")
    args = p.parse_args(argv)
    parts = [x for x in args.parts.split(",") if x]
    bad = sorted(set(parts) - set(PARTS))
    if bad:
        p.error(f"unknown part {', '.join(bad)}; the parts are {', '.join(PARTS)}")
    if args.seeds < 1:
        p.error("--seeds must be at least 1")
    args.parts = parts
    return args


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = parse(argv)
    m = machine_info(args.simd)
    env = dict(os.environ)
    if args.simd:
        env["D3FIELDS_SIMD"] = args.simd
    started = _dt.datetime.now(_dt.timezone.utc)
    t0 = time.perf_counter()
    log_lines: List[str] = []

    def log(line: str) -> None:
        print(line, file=sys.stderr, flush=True)
        log_lines.append(line)

    sections: List[str] = []
    crit: List[Dict[str, Any]] = []
    episodes: List[Dict[str, Any]] = []
    o3d: Dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="d3fields-figures-") as tmp:
        work = Path(tmp)
        for part in args.parts:
            t = time.perf_counter()
            if part == "criterion":
                text, crit = part_criterion(args, env, work, log)
            elif part == "rearrange":
                text, episodes = part_rearrange(args, env, work, log)
            elif part == "open3d":
                text, o3d = part_open3d(args, env, work, log)
            else:
                text, _ = part_models(args, env, work, log)
            sections.append(text)
            log(f"{part}: {time.perf_counter() - t:.0f} s")
    total_s = time.perf_counter() - t0
    slug = machine_slug(m)
    stamp = f"{started:%Y-%m-%d}"  # no commit hash in the README; the results file names it
    header = [
        f"# Figures: {m['model_name']}, family {m['family']} model {m['model']}, {m['simd']}",
        "",
        "Written by `python3 tools/figures.py " + " ".join(argv if argv is not None else sys.argv[1:])
        + "`; rerun it to refresh this file, do not edit it by hand.",
        "",
        f"- machine: `lscpu` model name `{m['model_name']}`, CPU family {m['family']}, model {m['model']}, "
        f"{m['cpus']} CPUs; SIMD level detected {m['simd_detected']}, run at **{m['simd']}**; "
        f"AVX-512 extensions: {m['avx512_extensions']}",
        f"- date: {started:%Y-%m-%d %H:%M} UTC; commit {commit()}; {tool_version(['rustc', '--version'])}; "
        f"Python {sys.version.split()[0]}",
        f"- parts: {', '.join(args.parts)}; the whole run took {total_s / 60:.1f} min; load average at the end "
        + " ".join(f"{x:.2f}" for x in os.getloadavg()),
        "",
        "",
    ]
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"{slug}.md"
    path.write_text("\n".join(header) + "\n".join(sections))
    log(f"-> {path}")
    if args.readme:
        readme = REPO / "README.md"
        link = os.path.relpath(path, REPO)
        table = headline(m, stamp, crit, episodes, o3d, link)
        readme.write_text(replace_between(readme.read_text(), HEADLINE_START, HEADLINE_END, table))
        log(f"-> {readme} (headline table)")
    index = args.out.parent / "results.md"
    if index.is_file() and INDEX_START in index.read_text():
        index.write_text(replace_between(index.read_text(), INDEX_START, INDEX_END, results_index(args.out)))
        log(f"-> {index} (the list of results files)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
