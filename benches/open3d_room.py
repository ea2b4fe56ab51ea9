#!/usr/bin/env python3
"""Open3D peer benchmark: TSDF-integrate a reference-layout folder with
Open3D's ``VoxelBlockGrid`` on the CPU, extract the mesh, time it, and compare
it (and optionally our mesh) with the true surface.

Usage::

    python3 benches/open3d_room.py DATA_DIR --step 0.004 --mu 0.012 \
        [--ours out/mesh_pca.ply] [--samples DATA_DIR/surface_samples.npy] [--json OUT.json]

DATA_DIR is in the reference layout (``camera_<i>/color/<t>.png``,
``camera_<i>/depth/<t>.png`` 16-bit millimetres, ``camera_extrinsics.npy``
4x4 float64 world->camera, ``camera_params.npy`` (fx, fy, cx, cy)), e.g. as
written by ``cargo run --release --example room_scene -- DATA_DIR``; frame
``--frame`` (default ``0``) of every camera is integrated.

The integration follows Open3D's own
``examples/python/t_reconstruction_system/integrate.py``: per view,
``compute_unique_block_coordinates`` then ``integrate`` (depth only), with
attributes ``('tsdf', 'weight')``, ``voxel_size = step``, ``block_resolution
= 8``, ``trunc_voxel_multiplier = mu / step``, ``depth_scale = 1000`` and
``depth_max`` just beyond the deepest reading; then ``extract_triangle_mesh``.
Open3D's default ``weight_threshold`` is 3 (three observations), which would
drop every surface seen by fewer than three of the views; the default here is
0.5, i.e. one observation suffices, as in our field.

Each run is a fresh child process (``--child``); the parent reads the child's
peak resident set size from ``os.wait4``'s rusage, so every run's peak RSS is
its own (the child's RSS includes the Python interpreter and Open3D, reported
separately as "baseline": the child's peak RSS after loading the images,
before integrating). The reported time is integration + extraction (images
already in memory), best of ``--runs`` (default 3).

Accuracy, given ``--samples`` (N x 3 float64 points on the true observed
surface): for each mesh, the median distance of its vertices to the nearest
sample ("accuracy"; with 200 000 samples over ~60 m² this is dominated by
the ~17 mm sample spacing), the same to the plane fitted to the 8 nearest
samples ("plane accuracy", the distance to the true surface on the planar
faces), and the fraction of samples with a mesh vertex within
1 cm ("completeness"). Given ``--ours`` too: the Chamfer distance between the
two meshes' vertex sets, reported as both mean nearest-neighbour distances
and their average ``(mean_{a in A} d(a, B) + mean_{b in B} d(b, A)) / 2``.
Nearest neighbours use ``scipy.spatial.cKDTree`` when scipy is installed,
otherwise ``open3d.core.nns.NearestNeighborSearch``.

This is a benchmark, not a test: it needs ``open3d`` (``pip install
open3d-cpu==0.20.0``, plus ``libusb-1.0-0`` on Debian/Ubuntu) and numpy.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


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
    """One integration + extraction; prints a JSON line; saves the vertices to --vertices-out."""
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
    np.save(args.vertices_out, vertices)
    if args.mesh_out:
        o3d.t.io.write_triangle_mesh(args.mesh_out, mesh)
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


def _knn(points: np.ndarray, queries: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices (n x k) of and distances (n x k) to each query's k nearest points."""
    try:
        from scipy.spatial import cKDTree

        d, i = cKDTree(points).query(queries, k=k, workers=-1)
        return i.reshape(len(queries), k), d.reshape(len(queries), k)
    except ImportError:
        import open3d.core as o3c

        nns = o3c.nns.NearestNeighborSearch(o3c.Tensor(np.ascontiguousarray(points, dtype=np.float64)))
        nns.knn_index()
        i, d2 = nns.knn_search(o3c.Tensor(np.ascontiguousarray(queries, dtype=np.float64)), k)
        return i.numpy().astype(np.int64).reshape(len(queries), k), np.sqrt(d2.numpy()).reshape(len(queries), k)


def _nn_distances(points: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Distance from each query to its nearest point."""
    if len(points) == 0:
        return np.full(len(queries), np.inf)
    return _knn(points, queries, 1)[1][:, 0]


def _plane_distances(samples: np.ndarray, queries: np.ndarray, k: int = 8, chunk: int = 250_000) -> np.ndarray:
    """Distance from each query to the plane fitted (least squares, PCA) to its k
    nearest samples: |n . (q - c)| with c their centroid and n the eigenvector of
    their covariance with the smallest eigenvalue. On the room's planar faces
    this is the distance to the true surface, independent of the sample spacing
    (about 17 mm for 200 000 samples over the 5-view room's ~60 m²); it
    underestimates near edges and on the sphere."""
    out = np.empty(len(queries))
    for a in range(0, len(queries), chunk):
        q = queries[a : a + chunk]
        idx, _ = _knn(samples, q, k)
        nb = samples[idx]  # n x k x 3
        c = nb.mean(axis=1)
        x = nb - c[:, None, :]
        cov = np.einsum("nki,nkj->nij", x, x)
        _, vecs = np.linalg.eigh(cov)
        n = vecs[:, :, 0]
        out[a : a + chunk] = np.abs(np.einsum("ni,ni->n", q - c, n))
    return out


def _read_vertices(path: str) -> np.ndarray:
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(path)
    v = np.asarray(mesh.vertices)
    if len(v) == 0:
        v = np.asarray(o3d.io.read_point_cloud(path).points)
    if len(v) == 0:
        raise SystemExit(f"error: {path} has no vertices (or is not a PLY file)")
    return v.astype(np.float64)


def _surface_metrics(vertices: np.ndarray, samples: np.ndarray) -> dict:
    acc = _nn_distances(samples, vertices)
    plane = _plane_distances(samples, vertices)
    comp = _nn_distances(vertices, samples)
    return {
        "accuracy_median_m": float(np.median(acc)),
        "accuracy_p90_m": float(np.percentile(acc, 90)),
        "plane_accuracy_median_m": float(np.median(plane)),
        "plane_accuracy_p90_m": float(np.percentile(plane, 90)),
        "completeness_1cm": float(np.mean(comp <= 0.01)),
    }


def parent(args: argparse.Namespace) -> None:
    runs = []
    with tempfile.TemporaryDirectory(prefix="open3d_room_") as tmp:
        vertices_path = os.path.join(tmp, "vertices.npy")
        for r in range(args.runs):
            cmd = [sys.executable, os.path.abspath(__file__), "--child", "--vertices-out", vertices_path]
            cmd += [args.data_dir, "--step", str(args.step), "--mu", str(args.mu), "--frame", args.frame]
            cmd += ["--depth-max", str(args.depth_max), "--block-count", str(args.block_count)]
            cmd += ["--weight-threshold", str(args.weight_threshold)]
            if args.mesh_out and r == args.runs - 1:
                cmd += ["--mesh-out", args.mesh_out]
            p = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
            assert p.stdout is not None
            stdout = p.stdout.read()
            _, status, rusage = os.wait4(p.pid, 0)
            p.returncode = os.waitstatus_to_exitcode(status)
            if p.returncode != 0:
                raise SystemExit(f"error: run {r} failed with exit code {p.returncode}")
            line = [x for x in stdout.splitlines() if x.startswith("RESULT ")]
            if not line:
                raise SystemExit(f"error: run {r} printed no result")
            res = json.loads(line[-1][len("RESULT ") :])
            res["peak_rss_mib"] = rusage.ru_maxrss / 1024.0  # Linux: KiB
            runs.append(res)
        o3d_vertices = np.load(vertices_path)

    best = min(runs, key=lambda x: x["total_s"])
    report = {
        "data_dir": args.data_dir,
        "step_m": args.step,
        "mu_m": args.mu,
        "weight_threshold": args.weight_threshold,
        "open3d": {
            "best_total_s": best["total_s"],
            "best_integrate_s": best["integrate_s"],
            "best_extract_s": best["extract_s"],
            "peak_rss_mib": max(x["peak_rss_mib"] for x in runs),
            "baseline_rss_mib": best["baseline_rss_mib"],
            "vertices": best["vertices"],
            "triangles": best["triangles"],
            "blocks": best["blocks"],
            "depth_max_m": best["depth_max_m"],
            "runs": runs,
        },
    }
    ours = _read_vertices(args.ours) if args.ours else None
    if ours is not None:
        a = _nn_distances(ours, o3d_vertices)
        b = _nn_distances(o3d_vertices, ours)
        report["ours"] = {"path": args.ours, "vertices": int(len(ours))}
        report["chamfer"] = {
            "open3d_to_ours_mean_m": float(a.mean()),
            "ours_to_open3d_mean_m": float(b.mean()),
            "symmetric_m": float((a.mean() + b.mean()) / 2.0),
        }
    if args.samples:
        samples = np.load(args.samples)
        if samples.ndim != 2 or samples.shape[1] != 3:
            raise SystemExit(f"error: {args.samples} has shape {samples.shape}, expected N x 3")
        report["open3d"]["surface"] = _surface_metrics(o3d_vertices, samples)
        if ours is not None:
            report["ours"]["surface"] = _surface_metrics(ours, samples)

    o = report["open3d"]
    print(f"Open3D {_o3d_version()} VoxelBlockGrid (CPU, {best['threads']} threads), {args.data_dir}")
    print(f"step {args.step * 1e3:g} mm, mu {args.mu * 1e3:g} mm, depth_max {o['depth_max_m']:.3f} m, "
          f"weight_threshold {args.weight_threshold:g}, best of {args.runs}")
    print(f"  integrate + extract  {o['best_total_s'] * 1e3:9.1f} ms "
          f"({o['best_integrate_s'] * 1e3:.1f} + {o['best_extract_s'] * 1e3:.1f})")
    print(f"  peak RSS             {o['peak_rss_mib']:9.1f} MiB (baseline after loading {o['baseline_rss_mib']:.1f} MiB)")
    print(f"  blocks               {o['blocks']:9d}")
    print(f"  vertices / triangles {o['vertices']:9d} / {o['triangles']}")
    if "chamfer" in report:
        c = report["chamfer"]
        print(f"  Chamfer vs ours      {c['symmetric_m'] * 1e3:9.3f} mm "
              f"(open3d->ours {c['open3d_to_ours_mean_m'] * 1e3:.3f}, ours->open3d {c['ours_to_open3d_mean_m'] * 1e3:.3f})")
    if args.samples:
        print("  vertex -> nearest sample (median / p90) | vertex -> plane of 8 nearest samples | samples within 1 cm")
        rows = [("open3d", len(o3d_vertices), o["surface"])]
        if ours is not None:
            rows.append(("ours", len(ours), report["ours"]["surface"]))
        for name, n, s in rows:
            print(f"  {name:<7} {n:9d} v  {s['accuracy_median_m'] * 1e3:7.3f} / {s['accuracy_p90_m'] * 1e3:7.3f} mm"
                  f"  | {s['plane_accuracy_median_m'] * 1e3:7.3f} / {s['plane_accuracy_p90_m'] * 1e3:7.3f} mm"
                  f"  | {s['completeness_1cm'] * 100:6.2f} %")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
        print(f"-> {args.json}")


def _o3d_version() -> str:
    import open3d as o3d

    return o3d.__version__


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data_dir")
    ap.add_argument("--step", type=float, default=0.004, help="voxel size, metres")
    ap.add_argument("--mu", type=float, default=0.012, help="truncation distance, metres")
    ap.add_argument("--frame", default="0")
    ap.add_argument("--ours", help="our mesh (PLY) to compare with")
    ap.add_argument("--samples", help="N x 3 float64 .npy of true surface samples")
    ap.add_argument("--json", help="write the report here")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--depth-max", type=float, default=0.0, help="metres; 0 = deepest reading + 5 cm")
    ap.add_argument("--block-count", type=int, default=40000, help="initial hash map capacity (it grows)")
    ap.add_argument("--weight-threshold", type=float, default=0.5)
    ap.add_argument("--mesh-out", help="also write Open3D's mesh (last run) to this PLY")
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
