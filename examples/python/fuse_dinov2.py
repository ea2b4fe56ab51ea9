#!/usr/bin/env python3
"""Fuse RGB-D views into a D³Fields field and write a PCA-coloured mesh.

    python examples/python/fuse_dinov2.py [--data DIR --frame T]
        [--dinov2-repo REPO --dinov2-weights WEIGHTS.pth] [--out mesh.ply]

Views come from a folder in the reference implementation's layout::

    DIR/camera_<i>/color/<T>.png          8-bit RGB
    DIR/camera_<i>/depth/<T>.png          16-bit depth, millimetres
    DIR/camera_<i>/camera_extrinsics.npy  float64 (4, 4) world→camera
    DIR/camera_<i>/camera_params.npy      float64 (fx, fy, cx, cy)

Descriptors:

* with ``--dinov2-repo`` and ``--dinov2-weights`` (a local clone of the DINOv2
  repository and a local state-dict file) and torch installed: DINOv2 patch
  features (:class:`d3fields.features.DINOv2Extractor`; nothing is
  downloaded);
* otherwise, without ``--data``: the simulator's synthetic descriptors. The
  script first renders a seeded :class:`d3fields.Sim` scene, writes it as
  frame ``0`` of the reference layout under ``--workdir``, loads that frame
  back (so the loader is what builds the cameras, depth and colour) and pairs
  each view with the simulator's descriptors and labels of its camera;
* otherwise (``--data`` without DINOv2): the core's colour stand-in
  (10 × 10-pixel mean colours; not semantic).

The field's zero level set is extracted by marching cubes on a lattice of
``--step`` metres over ``--bounds`` (evaluated only in blocks around the
readings). With ``--data`` and no ``--bounds``, the bounds are the data's:
the box of the depth readings (up to ``--max-depth`` metres, if given) grown
by μ + one step, so a recording needs no hand-measured workspace; without
``--data`` they default to the simulator's table top. The vertices are
coloured by a PCA of their descriptors (fitted on the foreground vertices
when there are labels, on all vertices otherwise) and written as a binary
PLY.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Callable, List, Optional, Sequence

import numpy as np

import d3fields

DEFAULT_BOUNDS = [-0.35, -0.35, -0.02, 0.35, 0.35, 0.2]


def parse_args(argv: Optional[Sequence[str]]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, help="a folder in the reference layout (default: render one from the simulator)")
    p.add_argument("--frame", default=None, help="frame name T (default: the first frame)")
    p.add_argument("--dinov2-repo", type=Path, help="local clone of facebookresearch/dinov2 (with hubconf.py)")
    p.add_argument("--dinov2-weights", type=Path, help="local DINOv2 state dict, e.g. dinov2_vits14_pretrain.pth")
    p.add_argument("--dinov2-model", default="dinov2_vits14")
    p.add_argument("--device", default="cpu")
    p.add_argument("--workdir", type=Path, default=Path("out/fuse_dinov2"), help="where the simulator's frame is written")
    p.add_argument("--out", type=Path, default=Path("out/fuse_dinov2.ply"))
    p.add_argument("--bounds", type=float, nargs=6, default=None, metavar=("X0", "Y0", "Z0", "X1", "Y1", "Z1"),
                   help="metres (default: the data's bounds with --data, else the simulator's table top)")
    p.add_argument("--max-depth", type=float, default=None,
                   help="ignore depth readings farther than this, metres (default: none ignored)")
    p.add_argument("--step", type=float, default=0.008, help="grid step, metres")
    p.add_argument("--mu", type=float, default=0.02, help="truncation distance, metres")
    p.add_argument("--seed", type=int, default=0, help="simulator scene seed")
    p.add_argument("--channels", type=int, default=16, help="synthetic descriptor channels")
    return p.parse_args(argv)


def dinov2(args: argparse.Namespace) -> Optional[Callable[[np.ndarray], np.ndarray]]:
    """The DINOv2 extractor if asked for and torch is importable, else None."""
    if args.dinov2_repo is None or args.dinov2_weights is None:
        return None
    try:
        import torch  # noqa: F401  # type: ignore[import-not-found, unused-ignore]
    except ImportError:
        print("torch is not installed: not using DINOv2", file=sys.stderr)
        return None
    from d3fields.features import DINOv2Extractor

    return DINOv2Extractor.from_hub(args.dinov2_repo, args.dinov2_weights, name=args.dinov2_model, device=args.device)


def simulator_views(args: argparse.Namespace) -> List[d3fields.View]:
    """A Sim frame written in the reference layout, loaded back, with the
    simulator's descriptors and labels."""
    sim = d3fields.Sim(seed=args.seed)
    rendered = sim.views(channels=args.channels)
    d3fields.write_reference_frame(args.workdir, "0", rendered)
    loaded = d3fields.load_reference_frame(args.workdir, "0")
    print(f"simulator frame written to {args.workdir} ({len(loaded)} cameras) and loaded back")
    return [
        d3fields.View(v.camera, v.depth, r.features, r.masks, color=v.color, num_instances=r.num_instances)
        for v, r in zip(loaded, rendered)
    ]


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = parse_args(argv)
    extractor = dinov2(args)
    t0 = time.perf_counter()
    if args.data is not None:
        data = d3fields.ReferenceLayout(args.data)
        frames = data.frames()
        if not frames:
            raise SystemExit(f"{args.data}: no frames in camera_0/color")
        frame = args.frame if args.frame is not None else frames[0]
        views = data.load_frame(frame, features=extractor)
        source = "DINOv2" if extractor else "colour stand-in"
        print(f"{args.data}: frame {frame}, {len(views)} cameras, descriptors: {source}")
    elif extractor is not None:
        sim_views = simulator_views(args)
        views = d3fields.load_reference_frame(args.workdir, "0", features=extractor)
        views = [d3fields.View(v.camera, v.depth, v.features, s.masks, color=v.color, num_instances=s.num_instances) for v, s in zip(views, sim_views)]
        print("descriptors: DINOv2 on the simulator's colour images")
    else:
        views = simulator_views(args)
        print("descriptors: the simulator's synthetic descriptors (torch/DINOv2 not used)")
    t1 = time.perf_counter()

    field = d3fields.Field(views, mu=args.mu, max_depth_m=args.max_depth)
    if args.bounds is not None:
        bounds: Optional[np.ndarray] = np.array(args.bounds, dtype=np.float32).reshape(2, 3)
    elif args.data is not None:
        bounds = None  # the data's bounds
    else:
        bounds = np.array(DEFAULT_BOUNDS, dtype=np.float32).reshape(2, 3)
    # PCA colours without the wide pass: the basis from a seeded subset of
    # vertices, every vertex coloured through the projected field.
    mesh = field.mesh(bounds, args.step, features="pca")
    t2 = time.perf_counter()
    lo, hi = mesh.bounds
    print(
        f"bounds ({'given' if bounds is not None else 'the data'}): "
        f"[{lo[0]:.3f}, {lo[1]:.3f}, {lo[2]:.3f}] - [{hi[0]:.3f}, {hi[1]:.3f}, {hi[2]:.3f}] m, "
        f"{mesh.blocks} blocks, {mesh.nodes_evaluated} nodes evaluated"
    )
    if mesh.num_vertices == 0:
        raise SystemExit(f"the mesh is empty: {mesh.empty_reason}")
    foreground = mesh.instances > 0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    mesh.save_ply(args.out, colors=mesh.pca_colors)
    t3 = time.perf_counter()
    print(
        f"mesh: {mesh.num_vertices} vertices, {mesh.num_faces} faces, {int(foreground.sum())} foreground; "
        f"written to {args.out} (load {t1 - t0:.2f} s, field + mesh + PCA {t2 - t1:.2f} s, PLY {t3 - t2:.2f} s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
