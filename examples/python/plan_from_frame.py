#!/usr/bin/env python3
"""A recorded frame in, the plan out: what the robot would do, before
anything moves.

    python examples/python/plan_from_frame.py (--data DIR --frame T | --bag RIG.mcap [--frame-index K]
        [--world-frame base_link]) --goal GOAL_DIR [--goal-frame T] --classes C [C ...]
        [--masks [DIR]] [--dinov2 DIR] [--detector DIR --sam DIR --prompt P ...]
        [--workspace X0 Y0 Z0 X1 Y1 Z1] [--out plan.mcap]

* The views: a folder in the reference layout (``--data``, frame ``--frame``)
  or a ROS 2 bag (``--bag``), cameras calibrated to the robot base frame.
* The goal: one goal image with its camera, as a one-camera folder in the
  same layout (``GOAL_DIR/camera_0/...``); its instance ``k + 1`` is goal
  object ``k``, of class ``--classes[k]``.
* Instances: ``--masks`` reads ``camera_<i>/masks/<T>.npy`` (an (H, W)
  integer label image per camera, ids consistent across views and with the
  goal's; 0 = background) from ``--data``'s folder, or with ``--bag`` from
  ``--masks DIR`` (``T`` = ``--frame-index``; camera ``i`` is the bag's
  ``i``-th camera by name); or Grounding DINO + SAM with ``--detector --sam
  --prompt`` (per-view ids, classes = prompt index + 1; the controller
  associates them across views).
* Descriptors: DINOv2 from a local folder (``--dinov2``), or without it the
  core's colour stand-in (weak, but the same for views and goal).

Prints the first decision and records to ``--out`` (MCAP, open in Foxglove):
the views (the goal image, with each keypoint's correspondence drawn on it,
is the last camera), the keypoints, their goal points and the planned push.
Nothing is downloaded.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import NDArray

import d3fields

#: Colour of the drawn correspondences (pink, as the loop's goal points).
MARK_RGB = (1.0, 0.24, 0.78)


def masks_reader(root: Path, t: str) -> Callable[[int, NDArray[np.uint8]], NDArray[np.uint16]]:
    """A labels callable reading ``root/camera_<i>/masks/<t>.npy``."""

    def labels(camera: int, rgb: NDArray[np.uint8]) -> NDArray[np.uint16]:
        path = root / f"camera_{camera}" / "masks" / f"{t}.npy"
        if not path.exists():
            raise FileNotFoundError(f"--masks: no {path}")
        return np.asarray(np.load(path), np.uint16)

    return labels


def num_instances(root: Path, t: str) -> int:
    """One more than the largest label of any camera's mask."""
    largest = 0
    for path in sorted(root.glob(f"camera_*/masks/{t}.npy")):
        largest = max(largest, int(np.load(path).max()))
    return largest + 2  # the background and one spare for the arm


def view_dicts(views: Sequence[d3fields.View], classes: Optional[Sequence[Sequence[int]]] = None) -> List[Dict[str, Any]]:
    """Loaded views as the controller's view dicts."""
    out = []
    for i, v in enumerate(views):
        labels = v.masks
        if labels.ndim != 2:
            raise SystemExit("the views need label images (--masks or --detector/--sam), not probabilities")
        out.append(
            {
                "camera": v.camera,
                "depth": v.depth,
                "rgb": v.color,
                "features": v.features,
                "labels": labels,
                "classes": list(classes[i]) if classes is not None else [],
            }
        )
    return out


def draw_correspondences(rgb: NDArray[np.float32], camera: d3fields.Camera, points: NDArray[np.float32]) -> NDArray[np.float32]:
    """`rgb` with a 5 × 5 px mark at each of `points`' projections."""
    out = np.array(rgb, np.float32, copy=True)
    if len(points) == 0:
        return out
    uv, depth = camera.project(np.asarray(points, np.float64))
    h, w = out.shape[:2]
    for (u, v), z in zip(uv, depth):
        if not (np.isfinite(u) and np.isfinite(v) and z > 0):
            continue
        ui, vi = int(round(u)), int(round(v))
        out[max(vi - 2, 0) : min(vi + 3, h), max(ui - 2, 0) : min(ui + 3, w)] = MARK_RGB
    return out


def main(argv: Optional[List[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", type=Path, help="a folder in the reference layout")
    src.add_argument("--bag", type=Path, help="a ROS 2 bag (rosbag2 MCAP)")
    p.add_argument("--frame", default="0", help="the frame of --data")
    p.add_argument("--frame-index", type=int, default=0, help="the frame of --bag")
    p.add_argument("--world-frame", default="base_link", help="the robot base frame of --bag")
    p.add_argument("--goal", type=Path, required=True, help="a one-camera folder in the reference layout")
    p.add_argument("--goal-frame", default="0")
    p.add_argument("--classes", type=int, nargs="+", required=True, help="the class of each goal object")
    p.add_argument(
        "--masks", nargs="?", const=True, default=None, metavar="DIR",
        help="read camera_<i>/masks/<T>.npy label images: from --data's folder, or with --bag from DIR",
    )
    p.add_argument("--dinov2", help="a local transformers Dinov2Model folder")
    p.add_argument("--detector", help="a local Grounding DINO folder")
    p.add_argument("--sam", help="a local SAM folder")
    p.add_argument("--prompt", action="append", default=[])
    p.add_argument("--workspace", type=float, nargs=6, metavar=("X0", "Y0", "Z0", "X1", "Y1", "Z1"))
    p.add_argument("--samples", type=int, default=None)
    p.add_argument("--iterations", type=int, default=None)
    p.add_argument("--out", type=Path, default=Path("out/plan.mcap"))
    args = p.parse_args(argv)
    if (args.masks is not None) == bool(args.detector):
        p.error("give --masks or --detector/--sam/--prompt for the instances")
    if args.detector and not (args.sam and args.prompt):
        p.error("--detector, --sam and --prompt go together")
    if args.bag is not None and args.masks is True:
        p.error("--masks with --bag needs the folder of the label images: --masks DIR")
    if args.data is not None and args.masks is not None and args.masks is not True:
        p.error("--masks DIR is for --bag; --data reads the masks from its own folder")
    mask_root: Optional[Path] = None
    if args.masks is not None:
        mask_root = args.data if args.masks is True else Path(args.masks)

    features = None
    if args.dinov2:
        from d3fields.models import Dinov2Features

        features = Dinov2Features.from_pretrained(args.dinov2)
    segmenter = None
    if args.detector:
        from d3fields.models import GroundedSam

        segmenter = GroundedSam.from_pretrained(args.detector, args.sam)

    # The views, with per-view classes when a segmenter gives the ids.
    per_view_classes: List[List[int]] = []

    def segment(camera: int, rgb: NDArray[np.uint8]) -> NDArray[np.uint16]:
        assert segmenter is not None
        s = segmenter.segment(rgb, args.prompt)
        per_view_classes.append([int(c) for c in s.classes])
        return s.labels.astype(np.uint16)

    frame = args.frame if args.data is not None else str(args.frame_index)
    labels = masks_reader(mask_root, frame) if mask_root is not None else segment
    count = num_instances(mask_root, frame) if mask_root is not None else 1 + 32
    if args.data is not None:
        views = d3fields.load_reference_frame(args.data, args.frame, features=features, labels=labels, num_instances=count)
    else:
        bag = d3fields.Ros2Bag(args.bag, world_frame=args.world_frame)
        frames = bag.frames(features=features, labels=labels, num_instances=count)
        for _ in range(args.frame_index):
            per_view_classes.clear()
            next(frames)
        per_view_classes.clear()
        views = next(frames)[1]
    ids = "consistent" if mask_root is not None else "per_view"
    camera_views = view_dicts(views, per_view_classes if ids == "per_view" else None)

    goal_labels = masks_reader(args.goal, args.goal_frame) if mask_root is not None else segment
    goal_count = num_instances(args.goal, args.goal_frame) if mask_root is not None else 33
    goal_view = d3fields.load_reference_frame(args.goal, args.goal_frame, features=features, labels=goal_labels, num_instances=goal_count)[0]
    goal = d3fields.GoalImage(goal_view.features, goal_view.width, goal_view.height, goal_view.masks)
    objects = [(k + 1, k) for k in range(len(args.classes))]
    workspace = None
    if args.workspace is not None:
        x0, y0, z0, x1, y1, z1 = args.workspace
        workspace = ((x0, y0, z0), (x1, y1, z1))
    controller = d3fields.Controller(
        [(goal, objects, goal_view.camera)],
        args.classes,
        ids=ids,
        workspace=workspace,
        samples=args.samples,
        iterations=args.iterations,
    )
    decision = controller.act(camera_views)
    if decision["kind"] == "done":
        print(f"first decision: done ({decision['reason']})")
    else:
        (sx, sy), (ex, ey) = decision["start_m"], decision["end_m"]
        print(
            f"first decision: push ({sx:.3f}, {sy:.3f}) → ({ex:.3f}, {ey:.3f}) m at {decision['height_m'] * 100:.1f} cm, "
            f"goal cost {decision['cost']:.0f} → {decision['predicted_cost']:.0f} px² predicted "
            f"(planned in {decision['planning_s']:.2f} s)"
        )

    # The record: views + the goal image with the correspondences drawn on
    # it (as one more camera), keypoints, goal points, the planned push.
    keypoints = controller.keypoints
    targets = controller.goal_points
    marked = draw_correspondences(goal_view.color, goal_view.camera, targets)
    goal_marked = d3fields.View(goal_view.camera, goal_view.depth, goal_view.features, goal_view.masks, color=marked)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with d3fields.Recorder(args.out) as rec:
        rec.log_views(0, list(views) + [goal_marked])
        rec.log_keypoints(0, keypoints, color=(40, 220, 90))
        if len(targets):
            rec.log_point_cloud(0, targets, np.tile(np.array([[255, 60, 200]], np.uint8), (len(targets), 1)))
        if decision["kind"] == "push":
            h = decision["height_m"]
            push = np.array([[[*decision["start_m"], h], [*decision["end_m"], h]]], np.float64)
            rec.log_pushes(0, push)
    print(f"{len(keypoints)} keypoints, {len(targets)} with a goal point; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
