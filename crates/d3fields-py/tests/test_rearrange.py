"""rearrange: the end-to-end loop through the binding — seeded tasks, goal
images rendered for a user's own feature extractor, a short push_single
that lowers the ground-truth error, user-supplied goal descriptors giving
the same run as the rendered ones, determinism, and the error paths."""

from __future__ import annotations

import numpy as np
import pytest

import d3fields

SHORT = dict(push_budget=2, samples=16, iterations=1)


def test_tasks_are_seeded_and_described() -> None:
    a = d3fields.rearrange_task("push_single", 3)
    assert a == d3fields.rearrange_task("push_single", 3)
    assert len(a["objects"]) == 1 and a["goal_images"] == [[0]]
    o = a["objects"][0]
    assert o["category"] in ("t_block", "shoe", "box")
    dist = np.hypot(o["goal"][0] - o["start"][0], o["goal"][1] - o["start"][1])
    assert 0.1 <= dist <= 0.25
    comp = d3fields.rearrange_task("compositional", 0)
    assert len(comp["goal_images"]) == 2


def test_goal_images_show_the_goal_objects_where_the_task_says() -> None:
    task = d3fields.rearrange_task("push_single", 0)
    (goal,) = d3fields.render_goals("push_single", 0)
    assert goal["rgb"].shape == (480, 640, 3) and goal["rgb"].dtype == np.float32
    assert goal["features"].shape == (48, 64, 64)
    assert goal["objects"] == [0]
    # The labelled pixels' centre is where the goal position projects.
    cam = d3fields.reference_camera()
    v, u = np.nonzero(goal["labels"] == 1)
    gx, gy, _ = task["objects"][0]["goal"]
    uv, _ = cam.project(np.array([[gx, gy, 0.02]]))
    pu, pv = uv[0]
    assert abs(u.mean() - pu) < 25 and abs(v.mean() - pv) < 25


def debris_disc_labels(task: dict) -> np.ndarray:
    """The task's goal disc drawn by hand: label 1 where a pixel's ray meets
    the table within the radius of the goal position."""
    cam = d3fields.reference_camera()
    gx, gy, _ = task["objects"][0]["goal"]
    # Top-down camera: project the disc's centre and a point on its rim.
    uv, _ = cam.project(np.array([[gx, gy, 0.0], [gx + task["goal_radius_m"], gy, 0.0]]))
    (cu, cv), (ru, _) = uv
    v, u = np.mgrid[0:480, 0:640]
    return (np.hypot(u - cu, v - cv) <= abs(ru - cu)).astype(np.uint16)


def test_the_debris_goal_image_shows_the_goal_region() -> None:
    task = d3fields.rearrange_task("debris", 0)
    assert 100 <= task["debris_count"] <= 300 and task["goal_radius_m"] > 0.05
    (goal,) = d3fields.render_goals("debris", 0)
    drawn = debris_disc_labels(task)
    rendered = goal["labels"] == 1
    # The rendered region is the hand-drawn disc up to its rim's pixels.
    differ = np.count_nonzero(rendered != (drawn == 1))
    assert differ < 0.05 * np.count_nonzero(rendered), (differ, np.count_nonzero(rendered))


def test_a_debris_goal_region_drawn_by_the_user_drives_a_push() -> None:
    task = d3fields.rearrange_task("debris", 0)
    (goal,) = d3fields.render_goals("debris", 0)
    image = d3fields.GoalImage(goal["features"], 640, 480, debris_disc_labels(task))
    r = d3fields.rearrange("debris", 0, goal_images=[(image, [(1, 0)])], push_budget=1, samples=8, iterations=1)
    assert r["task"] == "debris" and len(r["pushes"]) <= 1
    assert 0.0 <= r["initial_fraction_inside"] <= 1.0 and 0.0 <= r["final_fraction_inside"] <= 1.0
    assert r["success"] == (r["final_fraction_inside"] >= 0.8)
    for p in r["pushes"]:
        assert p["predicted_cost"] < p["cost_before"]


@pytest.fixture(scope="module")
def short_run() -> dict:
    return d3fields.rearrange("push_single", 0, **SHORT)


def test_a_short_push_single_lowers_the_ground_truth_error(short_run: dict) -> None:
    r = short_run
    assert r["task"] == "push_single" and r["dynamics"] == "gnn"
    assert 1 <= len(r["pushes"]) <= 2
    assert r["final_error_m"] < 0.6 * r["initial_error_m"]
    assert r["final_cost"] < r["initial_cost"]
    assert isinstance(r["unreachable_attempts"], int) and r["unreachable_attempts"] >= 0
    assert isinstance(r["redetections"], int) and r["redetections"] >= 0
    # Pushes counted honestly: an idle push is an executed one that moved
    # the tracked keypoints under 2 mm; the floor lies below the cost.
    idle = sum(1 for p in r["pushes"] if p["executed"] and p["moved_m"] < 0.002)
    assert r["idle_pushes"] == idle and isinstance(r["rejected_plans"], int) and r["rejected_plans"] >= 0
    assert 0.0 <= r["final_cost_floor"] <= r["final_cost"]
    assert all(p["moved_m"] > 0.0 and 0.0 <= p["cost_floor"] for p in r["pushes"] if p["executed"])
    first = r["pushes"][0]
    assert len(first["push"]) == 4 and first["error_before_m"] == pytest.approx(r["initial_error_m"])
    assert r["before"].shape == (480, 640, 3) and r["after"].shape == (480, 640, 3)
    assert not np.array_equal(r["before"], r["after"])


def test_user_goal_descriptors_drive_the_same_run(short_run: dict) -> None:
    (goal,) = d3fields.render_goals("push_single", 0)
    image = d3fields.GoalImage(goal["features"], 640, 480, goal["labels"])
    r = d3fields.rearrange("push_single", 0, goal_images=[(image, [(1, 0)])], **SHORT)
    assert r["final_error_m"] == short_run["final_error_m"]
    assert [p["push"] for p in r["pushes"]] == [p["push"] for p in short_run["pushes"]]


def test_a_short_shoe_row_with_segmenter_ids_places_a_shoe() -> None:
    r = d3fields.rearrange("shoe_row", 0, push_budget=1, ids="segmenter")
    assert r["task"] == "shoe_row" and r["dynamics"] == "rigid"
    assert len(r["pushes"]) == 1 and r["pushes"][0]["executed"]
    # One of three shoes placed: the ground-truth error drops by about a third.
    assert r["final_error_m"] < 0.8 * r["initial_error_m"]
    assert r["final_cost"] < r["initial_cost"]


def test_errors_name_the_argument() -> None:
    with pytest.raises(ValueError, match="task"):
        d3fields.rearrange("push_everything")
    with pytest.raises(ValueError, match="dynamics"):
        d3fields.rearrange("push_single", dynamics="physics")
    with pytest.raises(TypeError, match="goal_images"):
        d3fields.rearrange("push_single", goal_images=[("not an image", [(1, 0)])])
    with pytest.raises(ValueError, match="push_budget"):
        d3fields.rearrange("push_single", push_budget=0)
    with pytest.raises(ValueError, match="dynamics"):
        d3fields.rearrange("debris", dynamics="sim")
    with pytest.raises(ValueError, match="ids"):
        d3fields.rearrange("shoe_row", ids="oracle")
