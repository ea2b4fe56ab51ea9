"""Camera: construction, accessors, projection against numpy."""

import numpy as np
import pytest

import d3fields


def rigid(angle: float, t: tuple) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    m = np.eye(4)
    m[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    m[:3, 3] = t
    return m


def test_accessors_round_trip() -> None:
    pose = rigid(0.3, (0.1, -0.2, 0.5))
    cam = d3fields.Camera(600.0, 610.0, 319.5, 239.5, 640, 480, pose)
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height) == (600.0, 610.0, 319.5, 239.5, 640, 480)
    np.testing.assert_array_equal(cam.world_to_camera, pose)
    np.testing.assert_allclose(cam.camera_to_world @ pose, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(cam.center, -pose[:3, :3].T @ pose[:3, 3], atol=1e-12)
    np.testing.assert_array_equal(cam.intrinsic_matrix, [[600, 0, 319.5], [0, 610, 239.5], [0, 0, 1]])
    assert "Camera(" in repr(cam)


def test_pose_accepts_lists_float32_and_non_contiguous() -> None:
    pose = rigid(0.1, (0.0, 0.0, 1.0))
    big = np.zeros((4, 8))
    big[:, ::2] = pose
    for p in (pose.tolist(), pose.astype(np.float32), big[:, ::2], np.asfortranarray(pose)):
        cam = d3fields.Camera(100.0, 100.0, 50.0, 40.0, 100, 80, p)
        np.testing.assert_allclose(cam.world_to_camera, pose, atol=1e-7)


def test_project_matches_numpy() -> None:
    pose = rigid(0.4, (0.05, 0.1, 0.8))
    cam = d3fields.Camera(500.0, 520.0, 320.0, 240.0, 640, 480, pose)
    pts = np.random.default_rng(0).uniform(-0.3, 0.3, (50, 3))
    uv, z = cam.project(pts)
    xc = pts @ pose[:3, :3].T + pose[:3, 3]
    np.testing.assert_allclose(z, xc[:, 2], rtol=1e-12)
    np.testing.assert_allclose(uv[:, 0], 500.0 * xc[:, 0] / xc[:, 2] + 320.0, rtol=1e-12)
    np.testing.assert_allclose(uv[:, 1], 520.0 * xc[:, 1] / xc[:, 2] + 240.0, rtol=1e-12)
    assert uv.dtype == np.float64 and uv.shape == (50, 2) and z.shape == (50,)


def test_look_at_centres_target() -> None:
    cam = d3fields.Camera.look_at(600.0, 600.0, 319.5, 239.5, 640, 480, eye=[0.8, 0.0, 0.6], target=[0, 0, 0])
    uv, z = cam.project([[0.0, 0.0, 0.0]])
    np.testing.assert_allclose(uv[0], [319.5, 239.5], atol=1e-9)
    assert z[0] == pytest.approx(1.0)
    np.testing.assert_allclose(cam.center, [0.8, 0.0, 0.6], atol=1e-12)
