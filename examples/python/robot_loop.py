#!/usr/bin/env python3
"""The rearrangement loop on a robot: a ``Robot`` gives views and executes
decisions, a perception turns colour into descriptors and instances, and
``d3fields.Controller`` decides what to do next.

    python examples/python/robot_loop.py [--task push_single|shoe_row|... --seed 0]
        [--features sim | --dinov2 DIR --detector DIR --sam DIR --prompt shoe ...]

The simulator (``d3fields.SimRobot``) is the one ``Robot`` shipped; a lab
implements the same two methods for its arm (see ``Robot`` below and the
README's "Your robot"). Perception comes from callbacks:

* ``--features sim``: the simulator's own descriptors and instance ids,
  passed through the callback path unchanged: this reproduces
  ``rearrange(task, seed)`` push for push, or pick-and-place for
  pick-and-place (the same final error);
* ``--dinov2 DIR``: a local transformers ``Dinov2Model`` folder gives the
  descriptors of every view and of the goal images; with ``--detector DIR
  --sam DIR --prompt P ...`` Grounding DINO + SAM give per-view instances
  (the controller associates them across views). Nothing is downloaded.

The pick-and-place tasks (shoe_row, mug_pads, desk) run the controller with
``skill="pick_place"``: its decisions are grasps and places for the
gripper. Prints one line per decision and the final ground-truth error.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, Callable, Dict, List, Optional, Protocol, Sequence, Tuple

import numpy as np
from numpy.typing import NDArray

import d3fields

View = Dict[str, Any]


class Robot(Protocol):
    """What a lab implements for its arm: cameras calibrated to the base
    frame (depth registered to colour) and the Cartesian push or
    pick-and-place its own motion planner executes."""

    def observe(self) -> List[View]:
        """One view dict per camera: "camera", "depth", "rgb" (and whatever
        the perception needs)."""
        ...

    def execute(self, decision: Dict[str, Any]) -> Dict[str, Any]:
        """Runs a push (or a pick-and-place); returns {"decision": id,
        "outcome": "executed", "unreachable" (or "missed", "dropped"),
        "at_m": where it failed, "during": frames seen along the push (may
        be empty)}."""
        ...


class Perception:
    """Descriptors and instance ids for a view, from callbacks."""

    def __init__(
        self,
        features: Callable[[View], NDArray[np.float32]],
        segment: Callable[[View], Tuple[NDArray[Any], Sequence[int]]],
        ids: str,
    ) -> None:
        self.features, self.segment, self.ids = features, segment, ids

    def view(self, view: View) -> View:
        labels, classes = self.segment(view)
        return {**view, "features": self.features(view), "labels": labels, "classes": list(classes)}

    def frame(self, views: Sequence[View]) -> List[View]:
        return [self.view(v) for v in views]


def sim_perception(ids: str) -> Perception:
    """The simulator's descriptors and ids, through the callbacks."""
    return Perception(
        features=lambda v: np.asarray(v["features"], np.float32),
        segment=lambda v: (v["labels"], v["classes"]),
        ids="consistent" if ids == "sim" else "per_view",
    )


def model_perception(dinov2: str, detector: Optional[str], sam: Optional[str], prompts: List[str]) -> Perception:
    """DINOv2 descriptors and, with a detector and SAM, per-view instances."""
    from d3fields import models

    dino = models.Dinov2Features.from_pretrained(dinov2)

    def rgb_u8(v: View) -> NDArray[np.uint8]:
        return np.asarray(np.clip(np.asarray(v["rgb"]) * 255.0 + 0.5, 0, 255), np.uint8)

    if detector is None or sam is None:
        return Perception(
            features=lambda v: dino(rgb_u8(v)),
            segment=lambda v: (v["labels"], v["classes"]),
            ids="per_view",
        )
    segmenter = models.GroundedSam.from_pretrained(detector, sam)

    def segment(v: View) -> Tuple[NDArray[Any], Sequence[int]]:
        s = segmenter.segment(rgb_u8(v), prompts)
        return s.labels.astype(np.uint16), [int(c) for c in s.classes]

    return Perception(features=lambda v: dino(rgb_u8(v)), segment=segment, ids="per_view")


def goal_images(task: str, seed: int, perception: Perception) -> List[Tuple[d3fields.GoalImage, List[Tuple[int, int]], d3fields.Camera]]:
    """The task's goal images (other instances at the goal poses, seen by the
    reference camera), their descriptors from the perception."""
    camera = d3fields.reference_camera()
    out = []
    for g in d3fields.render_goals(task, seed):
        height, width = g["labels"].shape
        view = {**g, "camera": camera}
        image = d3fields.GoalImage(perception.features(view), width, height, g["labels"])
        out.append((image, [(k + 1, int(i)) for k, i in enumerate(g["objects"])], camera))
    return out


def run(robot: Robot, controller: d3fields.Controller, perception: Perception, out: Any = sys.stdout) -> Dict[str, Any]:
    """Observe, act, execute, report, until the controller is done."""
    views = perception.frame(robot.observe())
    last: Optional[Dict[str, Any]] = None
    while True:
        decision = controller.act(views, last)
        if decision["kind"] == "done":
            print(f"done: {decision['reason']}", file=out)
            return decision
        if decision["kind"] == "pick_place":
            (sx, sy, _), (ex, ey, _) = decision["grasp_m"], decision["place_m"]
            what = f"pick_place {decision['id']}: grasp ({sx:.3f}, {sy:.3f}) → place ({ex:.3f}, {ey:.3f}) m"
        else:
            (sx, sy), (ex, ey) = decision["start_m"], decision["end_m"]
            what = f"push {decision['id']}: ({sx:.3f}, {sy:.3f}) → ({ex:.3f}, {ey:.3f}) m"
        print(
            f"{what}, cost {decision['cost']:.0f} → {decision['predicted_cost']:.0f} px² predicted, "
            f"planned in {decision['planning_s']:.2f} s",
            file=out,
        )
        report = robot.execute(decision)
        report["during"] = [perception.frame(f) for f in report.get("during") or []]
        views = perception.frame(robot.observe())
        last = report


def main(argv: Optional[List[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--task",
        default="push_single",
        choices=["push_single", "push_multi", "compositional", "shoe_row", "mug_pads", "desk"],
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--ids", default="sim", choices=["sim", "segmenter"], help="the simulator's instance ids")
    p.add_argument("--features", choices=["sim"], help="the simulator's descriptors through the callbacks")
    p.add_argument("--dinov2", help="a local transformers Dinov2Model folder")
    p.add_argument("--detector", help="a local Grounding DINO folder (with --sam and --prompt)")
    p.add_argument("--sam", help="a local SAM folder")
    p.add_argument("--prompt", action="append", default=[], help="a text prompt per object class")
    p.add_argument("--push-budget", type=int, default=None)
    p.add_argument("--samples", type=int, default=None)
    p.add_argument("--iterations", type=int, default=None)
    args = p.parse_args(argv)
    if args.dinov2 is None and args.features is None:
        args.features = "sim"
    if args.features == "sim" and args.dinov2 is not None:
        p.error("give --features sim or --dinov2, not both")
    if (args.detector is None) != (args.sam is None) or (args.detector is not None and not args.prompt):
        p.error("--detector, --sam and --prompt go together")
    perception = (
        sim_perception(args.ids)
        if args.features == "sim"
        else model_perception(args.dinov2, args.detector, args.sam, args.prompt)
    )
    task = d3fields.rearrange_task(args.task, args.seed)
    robot = d3fields.SimRobot(args.task, args.seed, ids=args.ids)
    categories = [o["category"] for o in task["objects"]]
    # A segmenter's classes are its prompts' indices + 1; the simulator's are
    # the categories'.
    classes: List[Any] = (
        [args.prompt.index(c) + 1 if c in args.prompt else 0 for c in categories] if args.detector else categories
    )
    controller = d3fields.Controller(
        goal_images(args.task, args.seed, perception),
        classes,
        ids=perception.ids,
        push_budget=args.push_budget,
        samples=args.samples,
        iterations=args.iterations,
        skill=task["skill"],
    )
    before = robot.error_m()
    decision = run(robot, controller, perception)
    after = robot.error_m()
    steps = len(controller.history)
    what = "pick-and-places" if task["skill"] == "pick_place" else "pushes"
    print(f"{args.task} seed {args.seed}: error {before * 1e3:.1f} → {after * 1e3:.1f} mm, {steps} {what}, stop {decision['reason']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
