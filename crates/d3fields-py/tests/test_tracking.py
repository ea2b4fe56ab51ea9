"""Tracking a moving box of the W1 tabletop against the scene's ground truth."""

import numpy as np
import pytest

import d3fields
from d3fields.synthetic import Tabletop, w1_cameras


def field_of(scene: Tabletop, cams: list) -> d3fields.Field:
    return d3fields.Field([scene.render(c, 24, 32, False) for c in cams])


@pytest.mark.parametrize("mode", ["rigid", "non_rigid"])
def test_tracking_follows_a_moving_box(mode) -> None:
    scene = Tabletop.w1(32, 5)
    cams = w1_cameras(320, 240, 300.0)
    k = 1  # box index; instance label 2
    lo, hi = (np.array(v) for v in scene.boxes[k])
    bounds = np.array([lo - [0.03, 0.03, 0.02], hi + [0.03, 0.03, 0.03]])
    kp = d3fields.sample_keypoints(field_of(scene, cams), k + 1, bounds)
    object_points = scene.world_to_object(k, kp.points)
    tracker = d3fields.Tracker(mode=mode)
    assert tracker.add(kp) == 0 and tracker.num_tracks == 1 and tracker.instance(0) == 2
    frames = 4
    for t in range(1, frames + 1):
        s = t / frames
        moved = scene.with_motion(k, np.radians(10.0) * s, [0.03 * s, -0.015 * s, 0.0])
        steps = tracker.step(field_of(moved, cams))
        assert len(steps) == 1 and steps[0]["loss_after"] <= steps[0]["loss_before"]
        assert steps[0]["translation"].shape == (3,)
    truth = moved.object_to_world(k, object_points)
    err = np.linalg.norm(tracker.points(0) - truth, axis=1)
    # The core's own bounds (tests/core/tracking.rs): non-rigid is looser.
    median_max, p95_max = (0.005, 0.01) if mode == "rigid" else (0.01, 0.02)
    assert np.median(err) < median_max and np.percentile(err, 95) < p95_max, (np.median(err), np.percentile(err, 95))


def test_tracker_errors() -> None:
    with pytest.raises(ValueError, match=r"`mode`: expected \"rigid\" or \"non_rigid\""):
        d3fields.Tracker(mode="elastic")
    tracker = d3fields.Tracker()
    with pytest.raises(TypeError, match=r"`keypoints`: expected a d3fields.Keypoints"):
        tracker.add([1, 2, 3])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"`track`: index 0 is out of range for 0 tracks"):
        tracker.points(0)
    with pytest.raises(ValueError, match=r"keypoints"):
        tracker.add(d3fields.Keypoints(1, np.zeros((0, 3)), np.zeros((0, 2))))
