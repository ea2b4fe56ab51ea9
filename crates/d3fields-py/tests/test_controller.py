"""d3fields.Controller and d3fields.SimRobot: the loop fed with views through
Python, as a lab's robot would feed it. examples/python/robot_loop.py with
the simulator's descriptors passed through its callbacks reproduces
``rearrange`` push for push; bad views, reports and settings are errors
naming the argument."""

from __future__ import annotations

import importlib.util
import io
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any, Dict, List

import numpy as np
import pytest

import d3fields

SCRIPT = Path(__file__).resolve().parents[3] / "examples" / "python" / "robot_loop.py"
SHORT = dict(push_budget=2, samples=32, iterations=1)


def robot_loop() -> ModuleType:
    spec = importlib.util.spec_from_file_location("robot_loop", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["robot_loop"] = module
    spec.loader.exec_module(module)
    return module


def controller_for(task: str, seed: int, ids: str = "consistent", **kw: Any) -> d3fields.Controller:
    loop = robot_loop()
    perception = loop.sim_perception("sim" if ids == "consistent" else "segmenter")
    categories = [o["category"] for o in d3fields.rearrange_task(task, seed)["objects"]]
    return d3fields.Controller(loop.goal_images(task, seed, perception), categories, ids=ids, **kw)


def test_robot_loop_with_the_simulators_features_reproduces_rearrange() -> None:
    reference = d3fields.rearrange(task="push_single", seed=0, **SHORT)
    loop = robot_loop()
    perception = loop.sim_perception("sim")
    robot = d3fields.SimRobot("push_single", 0)
    controller = controller_for("push_single", 0, **SHORT)
    assert robot.error_m() == pytest.approx(reference["initial_error_m"], abs=0.0)
    out = io.StringIO()
    done = loop.run(robot, controller, perception, out=out)
    assert done["reason"] == reference["stop"]
    pushes = [h["push"] for h in controller.history]
    assert pushes == [p["push"] for p in reference["pushes"]]
    assert robot.error_m() == reference["final_error_m"]
    assert controller.cost == pytest.approx(reference["final_cost"], rel=0.0, abs=0.0)
    assert controller.cost_floor == reference["final_cost_floor"]
    assert controller.rejected_plans == reference["rejected_plans"]
    assert [h["moved_m"] for h in controller.history] == [p["moved_m"] for p in reference["pushes"]]
    assert out.getvalue().count("push ") == len(pushes) and "done: " in out.getvalue()
    # The keypoints are (N, 3) metres inside the workspace.
    k = controller.keypoints
    assert k.ndim == 2 and k.shape[1] == 3 and np.all(np.abs(k[:, :2]) < 0.5)


def test_robot_loop_with_pick_and_place_reproduces_rearrange() -> None:
    """shoe_row through the Python callbacks and SimRobot's gripper places
    what rearrange places, with the same final error; every decision is a
    pick_place inside the workspace box."""
    short = {"push_budget": 2}
    reference = d3fields.rearrange(task="shoe_row", seed=1, **short)
    loop = robot_loop()
    perception = loop.sim_perception("sim")
    robot = d3fields.SimRobot("shoe_row", 1)
    assert d3fields.rearrange_task("shoe_row", 1)["skill"] == "pick_place"
    controller = controller_for("shoe_row", 1, skill="pick_place", **short)
    out = io.StringIO()
    done = loop.run(robot, controller, perception, out=out)
    assert done["reason"] == reference["stop"]
    assert [h["push"] for h in controller.history] == [p["push"] for p in reference["pushes"]]
    assert robot.error_m() == reference["final_error_m"]
    assert controller.unreachable_attempts == reference["unreachable_attempts"]
    assert robot.error_m() < 0.5 * reference["initial_error_m"]
    # One line per decision: every step, and any try the arm could not reach.
    assert out.getvalue().count("pick_place ") >= len(controller.history) > 0


def test_a_pick_place_decision_is_checked_before_the_gripper_moves() -> None:
    robot = d3fields.SimRobot("shoe_row", 0)
    views = robot.observe()
    controller = controller_for("shoe_row", 0, skill="pick_place", push_budget=1)
    d = controller.act(views)
    assert d["kind"] == "pick_place" and len(d["grasp_m"]) == 3 and len(d["place_m"]) == 3
    assert 0.0 < d["opening_m"] <= 0.14
    for key, bad in [("grasp_m", (float("nan"), 0.0, 0.1)), ("place_yaw_rad", float("inf")), ("place_m", (0.0, 0.1))]:
        with pytest.raises((ValueError, TypeError), match=f"decision.*{key}|{key}"):
            robot.execute({**d, key: bad})
    # A missed grasp is reported as such, and the next decision tries again.
    report = {"decision": d["id"], "outcome": "missed", "at_m": None}
    nxt = controller.act(robot.observe(), report)
    assert controller.history[0]["executed"] is False
    assert nxt["kind"] == "done" and nxt["reason"] == "budget_spent"
    with pytest.raises(ValueError, match="skill"):
        controller_for("shoe_row", 0, skill="throw")
    with pytest.raises(ValueError, match="outcome"):
        controller.act(views, {"decision": 5, "outcome": "fell over"})


def test_the_sim_robot_gives_views_the_controller_reads_back() -> None:
    robot = d3fields.SimRobot("push_single", 1, ids="segmenter")
    views = robot.observe()
    assert len(views) == 4
    v = views[0]
    h, w = v["depth"].shape
    assert v["labels"].shape == (h, w) and v["robot_mask"].dtype == np.bool_ and v["rgb"].shape == (h, w, 3)
    assert v["classes"][0] == 0 and len(v["classes"]) == int(v["labels"].max()) + 1
    controller = controller_for("push_single", 1, ids="per_view", **SHORT)
    decision = controller.act(views)
    assert decision["kind"] == "push" and decision["id"] == 0
    report = robot.execute(decision)
    assert report["decision"] == 0 and report["outcome"] in ("executed", "unreachable")
    assert all(len(frame) == 4 for frame in report["during"])
    nxt = controller.act(robot.observe(), report)
    assert nxt["kind"] in ("push", "done")
    assert len(controller.history) == (1 if report["outcome"] == "executed" else len(controller.history))


def test_bad_views_reports_and_settings_name_the_argument() -> None:
    robot = d3fields.SimRobot("push_single", 0)
    views: List[Dict[str, Any]] = robot.observe()
    controller = controller_for("push_single", 0, **SHORT)
    with pytest.raises(ValueError, match="views.*no cameras"):
        controller.act([])
    with pytest.raises(ValueError, match="has no 'depth'|has no \"depth\""):
        controller.act([{k: v for k, v in views[0].items() if k != "depth"}])
    with pytest.raises(ValueError, match="depth"):
        controller.act([{**views[0], "depth": views[0]["depth"][:-1]}])
    c = views[0]["features"].shape[2]
    more = np.zeros(views[0]["features"].shape[:2] + (c + 3,), np.float32)
    with pytest.raises(ValueError, match=rf"{c + 3} descriptor channels.*have {c}"):
        controller.act([{**views[0], "features": more}] + views[1:])
    with pytest.raises(ValueError, match="last.*no decision was made"):
        controller.act(views, {"decision": 0, "outcome": "executed"})
    with pytest.raises(ValueError, match="last"):
        controller.act(views, {"decision": 0, "outcome": "dropped"})
    with pytest.raises(TypeError, match="robot_mask"):
        controller.act([{**views[0], "robot_mask": "no"}] + views[1:])
    with pytest.raises(ValueError, match="workspace"):
        controller_for("push_single", 0, workspace=((0.0, 0.0, 0.0), (0.0, 1.0, 1.0)))
    with pytest.raises(ValueError, match="workspace"):
        controller_for("push_single", 0, workspace=((float("nan"), 0.0, 0.0), (1.0, 1.0, 1.0)))
    with pytest.raises(ValueError, match="ids"):
        controller_for("push_single", 0, ids="sometimes")
    with pytest.raises(ValueError, match="classes"):
        d3fields.Controller([], ["not a category"])
    with pytest.raises(ValueError, match="decision"):
        robot.execute({"kind": "done", "reason": "goal_reached"})
    with pytest.raises(ValueError, match="decision"):
        robot.execute({"kind": "push", "id": 0, "start_m": (float("nan"), 0.0), "end_m": (0.0, 0.0), "height_m": 0.01})


PLAN_SCRIPT = SCRIPT.parent / "plan_from_frame.py"


def write_frame(root: Path, views: List[d3fields.View], masks: List[np.ndarray]) -> None:
    d3fields.write_reference_frame(root, "0", views)
    for i, m in enumerate(masks):
        (root / f"camera_{i}" / "masks").mkdir(parents=True, exist_ok=True)
        np.save(root / f"camera_{i}" / "masks" / "0.npy", m)


def plan(*args: str) -> subprocess.CompletedProcess[str]:
    """plan_from_frame.py with a short search (32 samples, one iteration)."""

    return subprocess.run(
        [sys.executable, str(PLAN_SCRIPT), *args, "--classes", "1", "--samples", "32", "--iterations", "1"],
        capture_output=True, text=True, timeout=600,
    )


def first_decision(stdout: str) -> str:
    """The printed first decision without its planning time."""
    lines = [line for line in stdout.splitlines() if line.startswith("first decision: ")]
    assert len(lines) == 1, stdout
    return lines[0].split(" (planned in")[0]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A frame recorded from the simulator in the reference layout, with its
    masks (the arm's pixels left out), and the goal image as a one-camera
    folder."""
    root = tmp_path_factory.mktemp("recorded")
    robot = d3fields.SimRobot("push_single", 0)
    views, masks = [], []
    for v in robot.observe():
        labels = np.where(v["robot_mask"], 0, v["labels"]).astype(np.uint16)
        views.append(d3fields.View(v["camera"], v["depth"], v["features"], labels, color=v["rgb"]))
        masks.append(labels)
    write_frame(root / "frame", views, masks)
    g = d3fields.render_goals("push_single", 0)[0]
    camera = d3fields.reference_camera()
    goal = d3fields.View(camera, g["depth"], g["features"], g["labels"], color=g["rgb"])
    write_frame(root / "goal", [goal], [g["labels"].astype(np.uint16)])
    return root


@pytest.fixture(scope="module")
def folder_plan(recorded: Path) -> subprocess.CompletedProcess[str]:
    r = plan("--data", str(recorded / "frame"), "--goal", str(recorded / "goal"), "--masks",
             "--out", str(recorded / "plan.mcap"))
    assert r.returncode == 0, r.stderr
    return r


def test_plan_from_a_recorded_frame_prints_the_first_decision_and_records_it(
    recorded: Path, folder_plan: subprocess.CompletedProcess[str]
) -> None:
    r, out = folder_plan, recorded / "plan.mcap"
    assert first_decision(r.stdout).startswith("first decision: push ("), r.stdout
    assert out.exists() and out.stat().st_size > 0
    # The record holds the four cameras and the goal image as a fifth.
    replay = d3fields.Replay(out)
    assert replay.times_ns == [0]
    recorded_views = replay.load(0)
    assert len(recorded_views) == 5
    # The goal image is the fifth, with the correspondences drawn in pink.
    marked = recorded_views[4].color
    assert marked is not None and np.any(np.all(np.abs(marked - np.array([1.0, 0.24, 0.78])) < 0.01, axis=-1))
    kept = [line for line in r.stdout.splitlines() if "keypoints" in line]
    assert kept and int(kept[0].split()[0]) > 0, r.stdout


def test_plan_from_a_ros2_bag_is_the_plan_from_the_same_frame_in_a_folder(
    recorded: Path, folder_plan: subprocess.CompletedProcess[str], tmp_path: Path
) -> None:
    # The folder's frame as a RealSense rig records it (rgb8, 16UC1 depth,
    # camera_info, the cameras on /tf_static in base_link), written by
    # mcap-ros2-support; its masks stay in the folder (--masks DIR, frame
    # index 0 reads masks/0.npy).
    from ros2_messages import write_views

    bag = tmp_path / "rig.mcap"
    write_views(bag, d3fields.load_reference_frame(recorded / "frame", "0"), 1_700_000_000_000_000_000)
    r = plan("--bag", str(bag), "--goal", str(recorded / "goal"), "--masks", str(recorded / "frame"),
             "--out", str(tmp_path / "plan.mcap"))
    assert r.returncode == 0, r.stderr
    # The same pixels, the same poses (through a quaternion and back): the
    # same push to the millimetre and the same costs.
    assert first_decision(r.stdout) == first_decision(folder_plan.stdout)
    assert len(d3fields.Replay(tmp_path / "plan.mcap").load(0)) == 5
    # --masks without its folder cannot serve a bag: a usage error.
    bad = plan("--bag", str(bag), "--goal", str(recorded / "goal"), "--masks")
    assert bad.returncode == 2 and "--masks DIR" in bad.stderr


def cell_means(rgb: np.ndarray) -> np.ndarray:
    """The colour stand-in by hand for an image of whole 10-pixel cells."""
    h, w, _ = rgb.shape
    cells = rgb.astype(np.float64).reshape(h // 10, 10, w // 10, 10, 3) / 255.0
    return (cells.mean(axis=(1, 3)) - 0.5).astype(np.float32)


def test_color_features_are_the_loaders_stand_in(recorded: Path) -> None:
    goal = d3fields.load_reference_frame(recorded / "goal", "0")[0]
    assert goal.color is not None
    rgb = np.round(goal.color * 255.0).astype(np.uint8)
    got = d3fields.color_features(rgb)
    assert got.shape == goal.features.shape and got.dtype == np.float32
    assert np.array_equal(got, goal.features)
    np.testing.assert_allclose(got, cell_means(rgb), atol=1e-6)
    # Cells that do not divide the image: ⌈H/10⌉ × ⌈W/10⌉, each the mean of its pixels.
    odd = np.random.default_rng(0).integers(0, 256, (25, 33, 3), dtype=np.uint8)
    assert d3fields.color_features(odd).shape == (3, 4, 3)
    with pytest.raises(TypeError, match="rgb"):
        d3fields.color_features(rgb.astype(np.float32))
    with pytest.raises(ValueError, match="rgb"):
        d3fields.color_features(rgb[:, :, :2])
    with pytest.raises(ValueError, match="rgb"):
        d3fields.color_features(rgb[:0])


def truth_segmenter(labels: np.ndarray) -> Any:
    """A GroundedSam whose detector and box segmenter are the goal image's
    true instances (prompt 0 for each): what Grounding DINO + SAM would give
    at best."""
    from d3fields import models as M

    ids = [int(k) for k in np.unique(labels) if k != 0]
    masks = [labels == k for k in ids]
    boxes = []
    for m in masks:
        rows, cols = np.nonzero(m)
        boxes.append([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1])

    def detector(img: np.ndarray, prompts: List[str], box_t: float, text_t: float) -> Any:
        scores = [0.9 - 0.01 * i for i in range(len(ids))]
        return M.Detections(np.array(boxes, np.float32).reshape(-1, 4), np.array(scores, np.float32),
                            np.zeros(len(ids), np.int64))

    def box_masks(img: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.array(masks[: len(b)], bool).reshape(-1, *labels.shape)

    return M.GroundedSam(detector, box_masks)


def test_a_goal_from_an_rgb_image_through_a_perception_plans_as_the_recorded_goal(recorded: Path) -> None:
    from d3fields import models as M

    spec = importlib.util.spec_from_file_location("plan_from_frame", PLAN_SCRIPT)
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    frame = recorded / "frame"
    views = d3fields.load_reference_frame(frame, "0", labels=script.masks_reader(frame, "0"),
                                          num_instances=script.num_instances(frame, "0"))
    camera_views = script.view_dicts(views)
    loaded = d3fields.load_reference_frame(recorded / "goal", "0", labels=script.masks_reader(recorded / "goal", "0"),
                                           num_instances=script.num_instances(recorded / "goal", "0"))[0]
    assert loaded.color is not None
    by_hand = d3fields.GoalImage(loaded.features, loaded.width, loaded.height, loaded.masks)

    # The same goal from its RGB image and camera: the colour stand-in, the
    # instances from a segmenter (here the true masks).
    rgb = np.round(loaded.color * 255.0).astype(np.uint8)
    perception = M.Perception(segmenter=truth_segmenter(loaded.masks), prompts=["shoe"])
    seen_from = loaded.camera
    (goal, objects, camera), classes = perception.goal(rgb, seen_from)
    assert objects == [(1, 0)] and classes == [1] and camera is seen_from

    def first(goal_images: List[Any]) -> Dict[str, Any]:
        c = d3fields.Controller(goal_images, [1], ids="consistent", samples=32, iterations=1)
        return c.act(camera_views)

    want, got = first([(by_hand, [(1, 0)], loaded.camera)]), first([(goal, objects, camera)])
    assert want["kind"] == got["kind"] == "push"
    for key in ("start_m", "end_m", "cost", "predicted_cost"):
        assert got[key] == want[key], key

    # Without a segmenter the labels and their classes are given; bad ones
    # are errors naming the argument.
    plain = M.Perception()
    (_, objects, _), classes = plain.goal(rgb, loaded.camera, labels=loaded.masks, classes=[1], first_object=2)
    assert objects == [(1, 2)] and classes == [1]
    with pytest.raises(ValueError, match="labels"):
        plain.goal(rgb, loaded.camera)
    with pytest.raises(ValueError, match="classes"):
        plain.goal(rgb, loaded.camera, labels=loaded.masks, classes=[1, 2])
    with pytest.raises(ValueError, match="image"):
        plain.goal(rgb[:-1], loaded.camera, labels=loaded.masks[:-1], classes=[1])
    with pytest.raises(TypeError, match="image"):
        plain.goal(loaded.color, loaded.camera, labels=loaded.masks, classes=[1])
    with pytest.raises(TypeError, match="camera"):
        plain.goal(rgb, "camera", labels=loaded.masks, classes=[1])
