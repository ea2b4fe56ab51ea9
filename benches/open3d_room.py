#!/usr/bin/env python3
"""Open3D peer benchmark: our sparse ``reconstruct`` and Open3D's tensor
``VoxelBlockGrid`` (CPU) on the same frames, same voxel size and truncation,
in one run; both times, peak memory, vertex counts, the Chamfer distance
between the two meshes and both meshes' exact distances to the true surfaces.

Usage::

    cargo build --release --example room_scene --example reconstruct
    target/release/examples/room_scene /tmp/bench_room            # 5-view room
    target/release/examples/room_scene /tmp/bench_far --far       # one far frame
    python3 benches/open3d_room.py /tmp/bench_room --step 0.004 --mu 0.012 \\
        [--long] [--reconstruct target/release/examples/reconstruct] \\
        [--room-scene target/release/examples/room_scene] [--runs 3] [--json OUT.json]

DATA_DIR is in the reference layout (``camera_<i>/color/<t>.png``,
``camera_<i>/depth/<t>.png`` 16-bit millimetres, ``camera_extrinsics.npy``
4x4 float64 world->camera, ``camera_params.npy`` (fx, fy, cx, cy)) with
``surface_samples.npy``, the true observed surface sampled uniformly by area,
as ``room_scene`` writes it; frame ``--frame`` (default ``0``) of every camera
is used. ``--long``: the data is the long room (``room_scene --far``), whose
true surfaces the distances are taken to.

Each repetition (``--runs``, default 3) runs, each in a fresh child process:

(a) ours: ``reconstruct DATA_DIR --step S --mu M --frame T --out TMP``; the
    wall time, the peak resident set size (``os.wait4``'s rusage), and the
    times it prints: ``surface`` is the field construction + sparse bounds +
    block allocation + geometry + marching cubes, ``total`` the whole run
    including loading the PNGs and writing the PLY/PNG/MCAP files;
(b) Open3D, following its ``examples/python/t_reconstruction_system/
    integrate.py``: per view ``compute_unique_block_coordinates`` then
    ``integrate`` (depth only), attributes ``('tsdf', 'weight')``,
    ``voxel_size = S``, ``block_resolution = 8``, ``trunc_voxel_multiplier =
    M / S``, ``depth_scale = 1000``, ``depth_max`` just beyond the deepest
    reading; then ``extract_triangle_mesh``. Its time is integrate + extract
    with the images already in memory; its peak RSS includes the Python
    interpreter and Open3D (reported as "baseline": the child's peak RSS after
    loading the images, before integrating).

Times are best of the runs, peak RSS the largest of the runs. "speedup" is
Open3D's integrate + extract over our ``surface`` time. Both use every core
(rayon / OpenMP).

Open3D's default ``weight_threshold`` is 3 (three observations), which would
drop every surface seen by fewer than three views (most of the 5-view room,
all of a single frame); the default here is 0.5, i.e. one observation
suffices, as in our field.

Accuracy, per mesh: the exact unsigned distance of every vertex to the true
surfaces (``room_scene --distances``, i.e. ``Room::distance_to_surface``),
median and 90th percentile; completeness = the fraction of the true observed
surface samples with a mesh vertex within 1 cm. Completeness uses the nearest
*vertex*, not the nearest point on a triangle, so it underestimates for big
triangles; at 4-8 mm steps the vertices are a few mm apart, far denser than
1 cm, so the difference is negligible. Chamfer distance between the meshes: the
symmetric mean of nearest-vertex distances, ``(mean_{a in A} d(a, B) +
mean_{b in B} d(b, A)) / 2``, each vertex set subsampled to at most
``--chamfer-max`` (2 000 000) points with a fixed seed (0) when larger (the
report says when). Nearest neighbours use ``open3d.core.nns``.

The JSON (``--json``) holds every figure, every run, the CPU model and SIMD
flags (``lscpu``), the load average (``uptime``) at the start and end of the
benchmark and of each repetition, and the git revision.

This is a benchmark, not a test: it needs ``open3d`` (``pip install
open3d-cpu==0.20.0``, plus ``libusb-1.0-0`` on Debian/Ubuntu) and numpy.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent


def _camera_dirs(root: Path) -> list[Path]:
    dirs = []
    while (root / f"camera_{len(dirs)}").is_dir():
        dirs.append(root / f"camera_{len(dirs)}")
    if not dirs:
        raise SystemExit(f"error: {root} has no camera_0 folder; is it in the reference layout?")
    return dirs


def _load(root: Path, frame: str):
    """Depth images (open3d.t Image, uint16 mm), intrinsics and extrinsics per camera."""
    import open3d as o3d
    import open3d.core as o3c

    views = []
    for d in _camera_dirs(root):
        fx, fy, cx, cy = np.load(d / "camera_params.npy").astype(np.float64).reshape(4)
        ext = np.load(d / "camera_extrinsics.npy").astype(np.float64).reshape(4, 4)
        depth_path = d / "depth" / f"{frame}.png"
        if not depth_path.exists():
            raise SystemExit(f"error: {depth_path} not found")
        depth = o3d.t.io.read_image(str(depth_path))
        if depth.dtype != o3c.uint16:
            raise SystemExit(f"error: {depth_path} is {depth.dtype}, expected 16-bit millimetres")
        k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        views.append((depth, o3c.Tensor(k), o3c.Tensor(ext), int(np.asarray(depth).max())))
    return views


def child(args: argparse.Namespace) -> None:
    """One Open3D integration + extraction; prints a JSON line; saves the vertices to --vertices-out."""
    import resource

    import open3d as o3d
    import open3d.core as o3c

    views = _load(Path(args.data_dir), args.frame)
    depth_max = args.depth_max if args.depth_max > 0 else max(v[3] for v in views) / 1000.0 + 0.05
    mult = args.mu / args.step
    baseline_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    device = o3c.Device("CPU:0")

    t0 = time.perf_counter()
    vbg = o3d.t.geometry.VoxelBlockGrid(
        attr_names=("tsdf", "weight"),
        attr_dtypes=(o3c.float32, o3c.float32),
        attr_channels=((1), (1)),
        voxel_size=args.step,
        block_resolution=8,
        block_count=args.block_count,
        device=device,
    )
    for depth, k, ext, _ in views:
        blocks = vbg.compute_unique_block_coordinates(depth, k, ext, 1000.0, depth_max, mult)
        vbg.integrate(blocks, depth, k, ext, 1000.0, depth_max, mult)
    t1 = time.perf_counter()
    mesh = vbg.extract_triangle_mesh(weight_threshold=args.weight_threshold)
    t2 = time.perf_counter()

    vertices = mesh.vertex.positions.numpy().astype(np.float64)
    triangles = mesh.triangle.indices.numpy() if "indices" in mesh.triangle else np.zeros((0, 3))
    if args.vertices_out:
        np.save(args.vertices_out, vertices)
    out = {
        "integrate_s": t1 - t0,
        "extract_s": t2 - t1,
        "total_s": t2 - t0,
        "blocks": int(vbg.hashmap().size()),
        "vertices": int(vertices.shape[0]),
        "triangles": int(triangles.shape[0]),
        "depth_max_m": depth_max,
        "baseline_rss_mib": baseline_kib / 1024.0,
        "threads": os.cpu_count(),
    }
    print("RESULT " + json.dumps(out), flush=True)


def _run_child(cmd: list[str], what: str) -> tuple[str, float, float]:
    """Runs cmd; returns (stdout, wall seconds, peak RSS MiB of the child) or exits with its stderr."""
    with tempfile.TemporaryFile(mode="w+") as err:
        t = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True)
        assert p.stdout is not None
        stdout = p.stdout.read()
        # Reap it ourselves (not Popen.wait / communicate) so that wait4 returns its rusage.
        _, status, rusage = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t
        code = os.waitstatus_to_exitcode(status)
        p.returncode = code
        err.seek(0)
        stderr = err.read()
    if code != 0:
        tail = (stderr or stdout).strip().splitlines()[-1:] or ["no output"]
        raise SystemExit(f"error: {what} failed with exit code {code}: {tail[0]}")
    return stdout, wall, rusage.ru_maxrss / 1024.0  # Linux: KiB


def _parse_ours(stdout: str) -> dict:
    """The `surface` and `total` lines of reconstruct's output."""
    surf = re.search(r"^surface\s+([\d.]+) ms\s+(\d+) nodes \((\d+) blocks\).*: (\d+) vertices, (\d+) triangles",
                     stdout, re.M)
    total = re.search(r"^total\s+([\d.]+) ms(?:; peak memory (\d+) MiB)?", stdout, re.M)
    if not surf or not total:
        raise SystemExit("error: reconstruct printed no `surface` or `total` line; is it the sparse reconstruct CLI?")
    return {
        "surface_s": float(surf.group(1)) / 1e3,
        "nodes": int(surf.group(2)),
        "blocks": int(surf.group(3)),
        "vertices": int(surf.group(4)),
        "triangles": int(surf.group(5)),
        "total_s": float(total.group(1)) / 1e3,
        "self_reported_peak_mib": float(total.group(2)) if total.group(2) else None,
    }


def _nn_distances(points: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Distance from each query to its nearest point (open3d.core.nns, KD-tree)."""
    import open3d.core as o3c

    if len(points) == 0:
        return np.full(len(queries), np.inf)
    nns = o3c.nns.NearestNeighborSearch(o3c.Tensor(np.ascontiguousarray(points, dtype=np.float64)))
    nns.knn_index()
    out = np.empty(len(queries))
    chunk = 1_000_000
    for a in range(0, len(queries), chunk):
        q = o3c.Tensor(np.ascontiguousarray(queries[a : a + chunk], dtype=np.float64))
        _, d2 = nns.knn_search(q, 1)
        out[a : a + chunk] = np.sqrt(d2.numpy()[:, 0])
    return out


def _true_distances(room_scene: str, vertices: np.ndarray, long: bool, tmp: str) -> np.ndarray:
    """Exact distances of the vertices to the room's true surfaces, by `room_scene --distances`."""
    src, dst = os.path.join(tmp, "points.npy"), os.path.join(tmp, "distances.npy")
    np.save(src, np.ascontiguousarray(vertices, dtype=np.float64))
    cmd = [room_scene, "--distances", src, dst] + (["--long"] if long else [])
    _run_child(cmd, "room_scene --distances")
    d = np.load(dst)
    if d.shape != (len(vertices),):
        raise SystemExit(f"error: room_scene --distances wrote shape {d.shape}, expected ({len(vertices)},)")
    return d


def _subsample(v: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    if len(v) <= n:
        return v
    return v[np.random.default_rng(seed).choice(len(v), n, replace=False)]


#: Bands of camera 0's z-depth (metres) for the per-depth figures.
DEPTH_BANDS = ((0.0, 2.0), (2.0, 4.0), (4.0, 6.0), (6.0, 8.0), (8.0, 10.0), (10.0, 12.0))


def _surface_metrics(d_true: np.ndarray, vertices: np.ndarray, samples: np.ndarray,
                     world_to_cam0: np.ndarray) -> dict:
    comp = _nn_distances(vertices, samples)
    z_v = vertices @ world_to_cam0[:3, :3].T[:, 2] + world_to_cam0[2, 3]
    z_s = samples @ world_to_cam0[:3, :3].T[:, 2] + world_to_cam0[2, 3]
    bands = []
    for lo, hi in DEPTH_BANDS:
        v, s = (z_v >= lo) & (z_v < hi), (z_s >= lo) & (z_s < hi)
        if s.sum() == 0:
            continue
        bands.append({"depth_m": [lo, hi], "vertex_fraction": float(v.mean()),
                      "vertex_distance_p90_m": float(np.percentile(d_true[v], 90)) if v.any() else None,
                      "sample_fraction": float(s.mean()), "completeness_1cm": float(np.mean(comp[s] <= 0.01))})
    return {
        "vertex_distance_median_m": float(np.median(d_true)),
        "vertex_distance_p90_m": float(np.percentile(d_true, 90)),
        "vertex_distance_max_m": float(d_true.max()),
        "completeness_1cm": float(np.mean(comp <= 0.01)),
        "by_camera0_depth": bands,
    }


def _machine() -> dict:
    out = {"cpus": os.cpu_count()}
    try:
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        fields = dict(line.split(":", 1) for line in lscpu.splitlines() if ":" in line)
        flags = fields.get("Flags", "").split()
        out["model_name"] = fields.get("Model name", "").strip()
        out["simd"] = {f: f in flags for f in ("avx512f", "avx2", "fma")}
    except (OSError, subprocess.CalledProcessError):
        out["model_name"] = "unknown (no lscpu)"
    return out


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "load average: %.2f, %.2f, %.2f" % os.getloadavg()


def _git() -> dict:
    def git(*a: str) -> str:
        return subprocess.run(["git", "-C", str(REPO), *a], capture_output=True, text=True).stdout.strip()

    return {"revision": git("rev-parse", "HEAD"), "dirty_files": git("status", "--porcelain").splitlines()}


def parent(args: argparse.Namespace) -> None:
    for exe in (args.reconstruct, args.room_scene):
        if not os.access(exe, os.X_OK):
            raise SystemExit(f"error: {exe} is not an executable; build it with "
                             "`cargo build --release --example room_scene --example reconstruct`")
    samples_path = args.samples or os.path.join(args.data_dir, "surface_samples.npy")
    _camera_dirs(Path(args.data_dir))
    if not os.path.isfile(samples_path):
        raise SystemExit(f"error: {samples_path} not found; write the scene with `room_scene DATA_DIR` "
                         "(or pass --samples)")
    samples = np.load(samples_path)
    if samples.ndim != 2 or samples.shape[1] != 3:
        raise SystemExit(f"error: {samples_path} has shape {samples.shape}, expected N x 3")

    report: dict = {
        "data_dir": os.path.abspath(args.data_dir),
        "frame": args.frame,
        "room": "long" if args.long else "default",
        "step_m": args.step,
        "mu_m": args.mu,
        "machine": _machine(),
        "git": _git(),
        "binaries": {exe: time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(os.path.getmtime(exe)))
                     for exe in (args.reconstruct, args.room_scene)},
        "uptime_start": _uptime(),
    }
    ours_runs, o3d_runs = [], []
    with tempfile.TemporaryDirectory(prefix="open3d_room_") as tmp:
        ours_out = os.path.join(tmp, "ours")
        vertices_path = os.path.join(tmp, "open3d_vertices.npy")
        for r in range(args.runs):
            up0 = _uptime()
            cmd = [args.reconstruct, args.data_dir, "--step", str(args.step), "--mu", str(args.mu),
                   "--frame", args.frame, "--out", ours_out] + _noise_args(args)
            stdout, wall, rss = _run_child(cmd, f"reconstruct (run {r})")
            res = _parse_ours(stdout)
            res.update(wall_s=wall, peak_rss_mib=rss)
            ours_runs.append(res)

            cmd = [sys.executable, os.path.abspath(__file__), "--child", args.data_dir, "--step", str(args.step),
                   "--mu", str(args.mu), "--frame", args.frame, "--depth-max", str(args.depth_max),
                   "--block-count", str(args.block_count), "--weight-threshold", str(args.weight_threshold)]
            if r == args.runs - 1:
                cmd += ["--vertices-out", vertices_path]
            stdout, wall, rss = _run_child(cmd, f"Open3D (run {r})")
            line = [x for x in stdout.splitlines() if x.startswith("RESULT ")]
            if not line:
                raise SystemExit(f"error: Open3D run {r} printed no result")
            res = json.loads(line[-1][len("RESULT ") :])
            res.update(wall_s=wall, peak_rss_mib=rss, uptime_before=up0, uptime_after=_uptime())
            o3d_runs.append(res)
            print(f"run {r}: ours surface {ours_runs[-1]['surface_s'] * 1e3:.1f} ms, total "
                  f"{ours_runs[-1]['total_s'] * 1e3:.1f} ms; Open3D {res['total_s'] * 1e3:.1f} ms", flush=True)

        import open3d as o3d

        mesh = o3d.io.read_triangle_mesh(os.path.join(ours_out, "mesh_pca.ply"))
        ours_v = np.asarray(mesh.vertices).astype(np.float64)
        ours_tri = len(np.asarray(mesh.triangles))
        if len(ours_v) == 0:
            raise SystemExit(f"error: {ours_out}/mesh_pca.ply has no vertices")
        o3d_v = np.load(vertices_path)
        t = time.perf_counter()
        d_ours = _true_distances(args.room_scene, ours_v, args.long, tmp)
        d_o3d = _true_distances(args.room_scene, o3d_v, args.long, tmp)
        cam0 = np.load(Path(args.data_dir) / "camera_0" / "camera_extrinsics.npy").astype(np.float64).reshape(4, 4)
        ours_surface = _surface_metrics(d_ours, ours_v, samples, cam0)
        o3d_surface = _surface_metrics(d_o3d, o3d_v, samples, cam0)
        a, b = _subsample(ours_v, args.chamfer_max), _subsample(o3d_v, args.chamfer_max)
        a_to_b, b_to_a = _nn_distances(b, a), _nn_distances(a, b)
        t_metrics = time.perf_counter() - t

    def best(runs: list[dict], key: str) -> float:
        return min(x[key] for x in runs)

    last_o3d = o3d_runs[-1]
    report["ours"] = {
        "command": f"{args.reconstruct} {args.data_dir} --step {args.step} --mu {args.mu} --frame {args.frame} "
                   + "".join(f"{a} " for a in _noise_args(args)) + "--out TMPDIR",
        "noise_k": args.noise_k,
        "smooth_depth": args.smooth_depth,
        "best_surface_s": best(ours_runs, "surface_s"),
        "best_total_s": best(ours_runs, "total_s"),
        "best_wall_s": best(ours_runs, "wall_s"),
        "peak_rss_mib": max(x["peak_rss_mib"] for x in ours_runs),
        "vertices": int(len(ours_v)),
        "triangles": int(ours_tri),
        "blocks": ours_runs[-1]["blocks"],
        "nodes": ours_runs[-1]["nodes"],
        "surface": ours_surface,
        "runs": ours_runs,
    }
    report["open3d"] = {
        "version": o3d.__version__,
        "device": "CPU:0",
        "voxel_size_m": args.step,
        "block_resolution": 8,
        "trunc_voxel_multiplier": args.mu / args.step,
        "depth_max_m": last_o3d["depth_max_m"],
        "weight_threshold": args.weight_threshold,
        "weight_threshold_reason": "Open3D's default 3 needs three observations and would drop every surface seen "
                                   "by fewer than three views; 0.5 keeps one observation, as in our field",
        "best_total_s": best(o3d_runs, "total_s"),
        "best_integrate_s": best(o3d_runs, "integrate_s"),
        "best_extract_s": best(o3d_runs, "extract_s"),
        "best_wall_s": best(o3d_runs, "wall_s"),
        "peak_rss_mib": max(x["peak_rss_mib"] for x in o3d_runs),
        "baseline_rss_mib": min(x["baseline_rss_mib"] for x in o3d_runs),
        "vertices": last_o3d["vertices"],
        "triangles": last_o3d["triangles"],
        "blocks": last_o3d["blocks"],
        "surface": o3d_surface,
        "runs": o3d_runs,
    }
    report["speedup_open3d_over_our_surface"] = report["open3d"]["best_total_s"] / report["ours"]["best_surface_s"]
    report["chamfer"] = {
        "ours_to_open3d_mean_m": float(a_to_b.mean()),
        "open3d_to_ours_mean_m": float(b_to_a.mean()),
        "symmetric_m": float((a_to_b.mean() + b_to_a.mean()) / 2.0),
        "points_used": [int(len(a)), int(len(b))],
        "subsampled": bool(len(a) < len(ours_v) or len(b) < len(o3d_v)),
        "subsample_seed": 0,
    }
    report["metric_seconds"] = t_metrics
    report["samples"] = {"path": os.path.abspath(samples_path), "count": int(len(samples))}
    report["accuracy_targets"] = {
        "ours_median_le_half_step": ours_surface["vertex_distance_median_m"] <= args.step / 2,
        "ours_completeness_ge_99pct": ours_surface["completeness_1cm"] >= 0.99,
    }
    report["uptime_end"] = _uptime()

    o, q, c = report["open3d"], report["ours"], report["chamfer"]
    m = report["machine"]
    simd = ", ".join(k for k, v in m.get("simd", {}).items() if v) or "none of avx2/avx512f/fma"
    print(f"{args.data_dir} frame {args.frame}: step {args.step * 1e3:g} mm, mu {args.mu * 1e3:g} mm, "
          f"best of {args.runs}; {m['model_name']}, {m['cpus']} CPUs ({simd})")
    print("ours: " + (f"noise truncation max(mu, {args.noise_k:g}·sigma(z))" if args.noise_k > 0 else "fixed mu")
          + (", depth smoothed where sigma(z) > 4 mm" if args.smooth_depth else ""))
    print(f"Open3D {o['version']} VoxelBlockGrid CPU: block_resolution 8, trunc_voxel_multiplier "
          f"{o['trunc_voxel_multiplier']:g}, depth_max {o['depth_max_m']:.3f} m, weight_threshold "
          f"{args.weight_threshold:g} ({o['weight_threshold_reason']})")
    rows = [
        ("time (ms)", f"{q['best_surface_s'] * 1e3:.1f} surface / {q['best_total_s'] * 1e3:.1f} total",
         f"{o['best_total_s'] * 1e3:.1f} ({o['best_integrate_s'] * 1e3:.1f} + {o['best_extract_s'] * 1e3:.1f})"),
        ("child wall (ms)", f"{q['best_wall_s'] * 1e3:.1f}", f"{o['best_wall_s'] * 1e3:.1f} (incl. Python, import)"),
        ("peak RSS (MiB)", f"{q['peak_rss_mib']:.0f}",
         f"{o['peak_rss_mib']:.0f} (baseline {o['baseline_rss_mib']:.0f})"),
        ("blocks", f"{q['blocks']}", f"{o['blocks']}"),
        ("vertices", f"{q['vertices']}", f"{o['vertices']}"),
        ("triangles", f"{q['triangles']}", f"{o['triangles']}"),
        ("vertex dist median (mm)", f"{q['surface']['vertex_distance_median_m'] * 1e3:.3f}",
         f"{o['surface']['vertex_distance_median_m'] * 1e3:.3f}"),
        ("vertex dist p90 (mm)", f"{q['surface']['vertex_distance_p90_m'] * 1e3:.3f}",
         f"{o['surface']['vertex_distance_p90_m'] * 1e3:.3f}"),
        ("completeness 1 cm (%)", f"{q['surface']['completeness_1cm'] * 100:.2f}",
         f"{o['surface']['completeness_1cm'] * 100:.2f}"),
    ]
    print(f"  {'':<24} {'ours':<36} Open3D")
    for name, x, y in rows:
        print(f"  {name:<24} {x:<36} {y}")
    print(f"  speedup (Open3D / our surface) {report['speedup_open3d_over_our_surface']:.1f}x")
    print(f"  Chamfer ours<->Open3D {c['symmetric_m'] * 1e3:.3f} mm "
          f"(ours->Open3D {c['ours_to_open3d_mean_m'] * 1e3:.3f}, "
          f"Open3D->ours {c['open3d_to_ours_mean_m'] * 1e3:.3f}; "
          + (f"subsampled to {c['points_used']} points, seed 0)" if c["subsampled"] else "all vertices)"))
    print("  (completeness by nearest vertex: a lower bound, tight at these vertex spacings)")
    print("  by camera 0's depth: band, p90 vertex error ours / Open3D, completeness ours / Open3D")
    fmt = lambda b: "-" if b is None else f"{b * 1e3:.1f}"  # noqa: E731
    for bq, bo in zip(q["surface"]["by_camera0_depth"], o["surface"]["by_camera0_depth"]):
        lo, hi = bq["depth_m"]
        print(f"    {lo:4.0f}-{hi:<4.0f} m  p90 {fmt(bq['vertex_distance_p90_m']):>6} / "
              f"{fmt(bo['vertex_distance_p90_m']):>6} mm  completeness {bq['completeness_1cm'] * 100:5.1f} / "
              f"{bo['completeness_1cm'] * 100:5.1f} %  ({bq['sample_fraction'] * 100:.0f} % of the surface)")
    print(f"  load: start [{report['uptime_start']}] end [{report['uptime_end']}]")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
        print(f"-> {args.json}")


def _noise_args(args: argparse.Namespace) -> list[str]:
    """reconstruct's noise flags: --noise-k (none for 0) and --smooth-depth."""
    return (["--noise-k", str(args.noise_k)] if args.noise_k > 0 else []) + (
        ["--smooth-depth"] if args.smooth_depth else [])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data_dir")
    ap.add_argument("--step", type=float, default=0.004, help="voxel size, metres")
    ap.add_argument("--mu", type=float, default=0.012, help="truncation distance, metres")
    ap.add_argument("--frame", default="0")
    ap.add_argument("--long", action="store_true", help="the data is the long room (room_scene --far)")
    ap.add_argument("--noise-k", type=float, default=0.0,
                    help="ours with the noise truncation max(mu, K*sigma(z)) (reconstruct --noise-k K, the "
                         "library's sigma(z), the room scene's own); 0 = a fixed mu. Open3D keeps its fixed truncation")
    ap.add_argument("--smooth-depth", action="store_true",
                    help="ours on depth smoothed where its noise exceeds 4 mm (reconstruct --smooth-depth); "
                         "Open3D integrates the raw depth")
    ap.add_argument("--reconstruct", default=str(REPO / "target/release/examples/reconstruct"))
    ap.add_argument("--room-scene", default=str(REPO / "target/release/examples/room_scene"))
    ap.add_argument("--samples", help="N x 3 .npy of true surface samples (default DATA_DIR/surface_samples.npy)")
    ap.add_argument("--json", help="write the report here")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--depth-max", type=float, default=0.0, help="metres; 0 = deepest reading + 5 cm")
    ap.add_argument("--block-count", type=int, default=40000, help="Open3D's initial hash map capacity (it grows)")
    ap.add_argument("--weight-threshold", type=float, default=0.5)
    ap.add_argument("--chamfer-max", type=int, default=2_000_000, help="subsample each vertex set to this many")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--vertices-out", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if not (args.step > 0 and args.mu > 0 and args.runs >= 1):
        raise SystemExit("error: --step and --mu must be positive and --runs at least 1")
    if args.child:
        child(args)
    else:
        parent(args)


if __name__ == "__main__":
    main()
