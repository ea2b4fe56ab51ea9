#!/usr/bin/env python3
"""Perceive RGB-D views (DINOv2 descriptors, Grounding DINO + SAM instances),
fuse them into a D³Fields field and write a PCA-coloured and an
instance-coloured mesh.

    python examples/python/perceive_and_fuse.py [--data DIR --frame T]
        [--dinov2 DIR] [--detector DIR --sam DIR --prompt mug --prompt shoe]
        [--out mesh.ply]
    python examples/python/perceive_and_fuse.py --pck [--dinov2 DIR] [--pck-pairs 16] [--pck-level exact]

Views come from a folder in the reference implementation's layout::

    DIR/camera_<i>/color/<T>.png          8-bit RGB
    DIR/camera_<i>/depth/<T>.png          16-bit depth, millimetres
    DIR/camera_<i>/camera_extrinsics.npy  float64 (4, 4) world→camera
    DIR/camera_<i>/camera_params.npy      float64 (fx, fy, cx, cy)

or, without ``--data``, from a seeded :class:`d3fields.Sim` scene: it is
written as frame ``0`` of that layout under ``--workdir`` and loaded back (so
the loader is what builds the cameras, depth and colour).

Perception (``d3fields.models``, the extra ``d3fields[models]``; every model
from a local folder, nothing downloaded):

* ``--dinov2 DIR``: a transformers ``Dinov2Model`` folder → DINOv2 patch
  descriptors, all views in one batched pass (``Dinov2Features``); or
  ``--dinov2-repo REPO --dinov2-weights W.pth``: a local clone of the DINOv2
  repository and a state dict (``DINOv2Extractor.from_hub``);
* ``--detector DIR --sam DIR --prompt P [--prompt P ...]``: a Grounding DINO
  and a SAM folder → instance masks per view for the text prompts
  (``GroundedSam``), merged into scene instances across views
  (``d3fields.associate``).

Without them the stand-ins stay: the simulator's synthetic descriptors and
labels (no ``--data``), or the core's colour stand-in and no instances (with
``--data``).

``--pck`` measures instead how well the descriptors match across instances,
in SPair-71k's protocol on the simulator's renders
(``d3fields.correspondence_pck``, docs/descriptor_realism.md): PCK@0.05,
0.1 and 0.15 per category, of the ``--dinov2`` model (DINOv2-B/14 scores
about 55 % at 0.1 on SPair) or, without one, of the simulator's own
descriptors at ``--pck-level`` (``exact``, ``dinov2-like``, ``harsh`` or a
number). One command calibrates a model against the simulator's levels.

The field's zero level set is extracted by marching cubes on a lattice of
``--step`` metres over ``--bounds`` (evaluated only in blocks around the
readings). With ``--data`` and no ``--bounds``, the bounds are the data's:
the box of the depth readings (up to ``--max-depth`` metres, if given) grown
by μ + one step, so a recording needs no hand-measured workspace; without
``--data`` they default to the simulator's table top. The vertices are
coloured by a PCA of their descriptors (fitted on the foreground vertices
when there are labels, on all vertices otherwise) and written as a binary
PLY (``--out``); a second PLY (``--out-instances``, default ``<out>_instances.ply``)
colours them by instance.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, List, Optional, Sequence

import numpy as np

import d3fields

DEFAULT_BOUNDS = [-0.35, -0.35, -0.02, 0.35, 0.35, 0.2]


def parse_args(argv: Optional[Sequence[str]]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, help="a folder in the reference layout (default: render one from the simulator)")
    p.add_argument("--frame", default=None, help="frame name T (default: the first frame)")
    p.add_argument("--dinov2", type=Path, help="a transformers Dinov2Model folder (d3fields.models.Dinov2Features)")
    p.add_argument("--detector", type=Path, help="a transformers Grounding DINO folder (with its processor)")
    p.add_argument("--sam", type=Path, help="a transformers SAM folder (with its processor)")
    p.add_argument("--prompt", action="append", default=[], help="a text prompt for the detector (repeat for several)")
    p.add_argument("--box-threshold", type=float, default=None, help="detector box threshold (default: d3fields.models.BOX_THRESHOLD)")
    p.add_argument("--text-threshold", type=float, default=None, help="detector text threshold (default: d3fields.models.TEXT_THRESHOLD)")
    p.add_argument("--pixels-per-patch", type=int, default=None, help="image pixels per descriptor cell (default 10)")
    p.add_argument("--dinov2-repo", type=Path, help="local clone of facebookresearch/dinov2 (with hubconf.py)")
    p.add_argument("--dinov2-weights", type=Path, help="local DINOv2 state dict, e.g. dinov2_vits14_pretrain.pth")
    p.add_argument("--dinov2-model", default="dinov2_vits14")
    p.add_argument("--device", default="cpu")
    p.add_argument("--workdir", type=Path, default=Path("out/perceive_and_fuse"), help="where the simulator's frame is written")
    p.add_argument("--out", type=Path, default=Path("out/perceive_and_fuse.ply"))
    p.add_argument("--out-instances", type=Path, default=None, help="instance-coloured PLY (default: <out>_instances.ply)")
    p.add_argument("--bounds", type=float, nargs=6, default=None, metavar=("X0", "Y0", "Z0", "X1", "Y1", "Z1"),
                   help="metres (default: the data's bounds with --data, else the simulator's table top)")
    p.add_argument("--max-depth", type=float, default=None,
                   help="ignore depth readings farther than this, metres (default: none ignored)")
    p.add_argument("--step", type=float, default=0.008, help="grid step, metres")
    p.add_argument("--mu", type=float, default=0.02, help="truncation distance, metres")
    p.add_argument("--seed", type=int, default=0, help="simulator scene seed")
    p.add_argument("--channels", type=int, default=16, help="synthetic descriptor channels")
    p.add_argument("--pck", action="store_true", help="print the cross-instance PCK of the descriptors instead of meshing")
    p.add_argument("--pck-pairs", type=int, default=16, help="pairs per category for --pck")
    p.add_argument("--pck-level", default="exact", help="the simulator's descriptor level for --pck without a model")
    return p.parse_args(argv)


def print_pck(args: argparse.Namespace) -> None:
    """The PCK table of the model asked for (or the simulator's level)."""
    features = descriptor_model(args)
    what = type(features).__name__ if features is not None else f"the simulator's, level {args.pck_level}"
    t0 = time.perf_counter()
    report = d3fields.correspondence_pck(features=features, descriptors=args.pck_level, pairs=args.pck_pairs)
    print(f"PCK, SPair-71k's protocol on the simulator's renders, {args.pck_pairs} pairs per category; descriptors: {what}")
    print(f"{'category':<10} {'pairs':>5} {'points':>7} {'PCK@0.05':>9} {'PCK@0.1':>8} {'PCK@0.15':>9}")
    for c in report["categories"]:
        p05, p10, p15 = c["pck"]
        print(f"{c['category']:<10} {c['pairs']:>5} {c['points']:>7} {p05:>8.1f}% {p10:>7.1f}% {p15:>8.1f}%")
    p05, p10, p15 = report["mean"]
    print(f"{'mean':<10} {'':>5} {'':>7} {p05:>8.1f}% {p10:>7.1f}% {p15:>8.1f}%   ({time.perf_counter() - t0:.1f} s)")


def descriptor_model(args: argparse.Namespace) -> Optional[Callable[[np.ndarray], np.ndarray]]:
    """The DINOv2 extractor asked for, or None."""
    if args.dinov2 is not None:
        from d3fields.models import Dinov2Features

        kw = {} if args.pixels_per_patch is None else {"pixels_per_patch": args.pixels_per_patch}
        return Dinov2Features.from_pretrained(args.dinov2, device=args.device, **kw)
    if args.dinov2_repo is None or args.dinov2_weights is None:
        return None
    from d3fields.features import DINOv2Extractor

    return DINOv2Extractor.from_hub(args.dinov2_repo, args.dinov2_weights, name=args.dinov2_model, device=args.device)


def perception(args: argparse.Namespace) -> Optional[Any]:
    """A d3fields.models.Perception for the models asked for, or None."""
    features = descriptor_model(args)
    if (args.detector is None) != (args.sam is None):
        raise SystemExit("--detector and --sam go together")
    segmenter = None
    if args.detector is not None:
        if not args.prompt:
            raise SystemExit("--detector needs at least one --prompt")
        from d3fields.models import GroundedSam

        segmenter = GroundedSam.from_pretrained(args.detector, args.sam, device=args.device)
    if features is None and segmenter is None:
        return None
    from d3fields import models

    thresholds = {
        "box_threshold": models.BOX_THRESHOLD if args.box_threshold is None else args.box_threshold,
        "text_threshold": models.TEXT_THRESHOLD if args.text_threshold is None else args.text_threshold,
    }
    return models.Perception(features=features, segmenter=segmenter, prompts=args.prompt, **thresholds)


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
    if args.pck:
        print_pck(args)
        return 0
    perceive = perception(args)
    t0 = time.perf_counter()
    if args.data is not None:
        data = d3fields.ReferenceLayout(args.data)
        frames = data.frames()
        if not frames:
            raise SystemExit(f"{args.data}: no frames in camera_0/color")
        frame = args.frame if args.frame is not None else frames[0]
        views = data.load_frame(frame)
        print(f"{args.data}: frame {frame}, {len(views)} cameras")
        stand_in = "colour stand-in descriptors, no instances"
    else:
        views = simulator_views(args)
        stand_in = "the simulator's synthetic descriptors and labels"
    t1 = time.perf_counter()
    if perceive is None:
        print(f"perception: {stand_in} (no model given)")
    else:
        views = perceive.views(views)
        descriptors = type(perceive.features).__name__ if perceive.features is not None else "stand-in"
        if perceive.segmenter is not None:
            found = [s.num_labels for _, s in sorted(perceive.segmentations.items())]
            instances = f"GroundedSam {perceive.prompts}: {found} per view -> {views[0].num_instances - 1} scene instances"
        else:
            instances = "stand-in"
        print(f"perception: descriptors {descriptors} ({views[0].channels} channels), instances {instances}")
    t2 = time.perf_counter()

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
    t3 = time.perf_counter()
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
    out_instances = args.out_instances or args.out.with_name(args.out.stem + "_instances.ply")
    mesh.save_ply(out_instances, colors="instances")
    t4 = time.perf_counter()
    print(
        f"mesh: {mesh.num_vertices} vertices, {mesh.num_faces} faces, {int(foreground.sum())} foreground; "
        f"written to {args.out} and {out_instances} (load {t1 - t0:.2f} s, perception {t2 - t1:.2f} s, "
        f"field + mesh + PCA {t3 - t2:.2f} s, PLY {t4 - t3:.2f} s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
