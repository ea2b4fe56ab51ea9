"""Recorder / Replay: a Sim scene's views recorded to MCAP and replayed give
the same depth (bit for bit), the same 8-bit colour, the same cameras; the
descriptor stand-in and Python feature callables; the other topics; errors."""

from __future__ import annotations

from pathlib import Path
from typing import List

import numpy as np
import pytest

import d3fields

MCAP_MAGIC = b"\x89MCAP0\r\n"


def small_cameras() -> List[d3fields.Camera]:
    """Two 64 × 48 cameras at different corners looking at the table centre."""
    return [
        d3fields.Camera.look_at(60.0, 62.0, 31.5, 23.5, 64, 48, eye, [0.0, 0.0, 0.0])
        for eye in ([0.6, 0.45, 0.55], [-0.5, 0.5, 0.6])
    ]


@pytest.fixture(scope="module")
def sim_views() -> List[d3fields.View]:
    """The Sim scene seen by the two cameras, with labels and colour."""
    sim = d3fields.Sim(seed=4, objects=["shoe", "mug"])
    views = []
    for cam in small_cameras():
        r = sim.render(cam, channels=4, grid_rows=6, grid_cols=8)
        views.append(d3fields.View(cam, r["depth"], r["features"], r["labels"], color=r["rgb"], num_instances=sim.num_labels))
    return views


def quantised_rgb(rgb: np.ndarray) -> np.ndarray:
    """What an 8-bit image gives back: round(clip(c) * 255) / 255 in float32."""
    scaled = (np.clip(rgb, 0, 1).astype(np.float32) * np.float32(255)).astype(np.float64)
    return (np.floor(scaled + 0.5).astype(np.uint8).astype(np.float32) / np.float32(255)).astype(np.float32)


def cell_means(rgb: np.ndarray, cell: int = 10) -> np.ndarray:
    """The core's colour stand-in computed independently: per 10 × 10 cell
    mean colour − 0.5 on a ⌈H/10⌉ × ⌈W/10⌉ grid."""
    h, w, _ = rgb.shape
    rows, cols = -(-h // cell), -(-w // cell)
    out = np.zeros((rows, cols, 3))
    for i in range(rows):
        for j in range(cols):
            vs = [v for v in range(h) if v * rows // h == i]
            us = [u for u in range(w) if u * cols // w == j]
            out[i, j] = rgb[np.ix_(vs, us)].astype(np.float64).mean(axis=(0, 1)) - 0.5
    return out


def test_views_round_trip(tmp_path: Path, sim_views: List[d3fields.View]) -> None:
    path = tmp_path / "scene.mcap"
    with d3fields.Recorder(path) as rec:
        rec.log_views(1_000, sim_views)
        rec.log_views(2_000_000_000, sim_views[:1])
    assert rec.finished
    data = path.read_bytes()
    assert data.startswith(MCAP_MAGIC) and data.endswith(MCAP_MAGIC)

    replay = d3fields.Replay(path)
    assert replay.times_ns == [1_000, 2_000_000_000]
    back = replay.load(1_000)
    assert len(back) == 2
    for orig, got in zip(sim_views, back):
        depth = orig.depth
        expected_depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0).astype(np.float32)
        np.testing.assert_array_equal(got.depth, expected_depth)
        assert (got.depth > 0).sum() > 100
        color = orig.color
        assert color is not None and got.color is not None
        np.testing.assert_array_equal(got.color, quantised_rgb(color))
        c0, c1 = orig.camera, got.camera
        assert (c1.fx, c1.fy, c1.cx, c1.cy, c1.width, c1.height) == (c0.fx, c0.fy, c0.cx, c0.cy, c0.width, c0.height)
        np.testing.assert_allclose(c1.world_to_camera, c0.world_to_camera, atol=1e-12)
        # The colour stand-in: 3 channels, all background.
        assert got.features.shape == (5, 7, 3) and got.num_instances == 1
        np.testing.assert_allclose(got.features, cell_means(got.color), atol=2e-6)
        np.testing.assert_array_equal(got.masks, np.zeros((48, 64), dtype=np.uint16))
    assert len(replay.load(2_000_000_000)) == 1


def test_replayed_views_make_a_field(tmp_path: Path, sim_views: List[d3fields.View]) -> None:
    path = tmp_path / "scene.mcap"
    with d3fields.Recorder(path) as rec:
        rec.log_views(5, sim_views)
    field = d3fields.Field(d3fields.Replay(path).load(5))
    g = field.geometry(np.array([[0.0, 0.0, 0.3], [0.0, 0.0, -0.2]], dtype=np.float32))
    original = d3fields.Field([d3fields.View(v.camera, v.depth, np.zeros((6, 8, 3), np.float32), np.zeros((48, 64), np.uint16)) for v in sim_views])
    g0 = original.geometry(np.array([[0.0, 0.0, 0.3], [0.0, 0.0, -0.2]], dtype=np.float32))
    np.testing.assert_allclose(g[0], g0[0], atol=1e-5)
    np.testing.assert_array_equal(g[1], g0[1])


def test_features_callable(tmp_path: Path, sim_views: List[d3fields.View]) -> None:
    path = tmp_path / "scene.mcap"
    with d3fields.Recorder(path) as rec:
        rec.log_views(7, sim_views)
    seen: List[np.ndarray] = []

    def features(rgb: np.ndarray) -> np.ndarray:
        seen.append(rgb.copy())
        return np.full((4, 6, 5), float(len(seen)), dtype=np.float64)

    views = d3fields.Replay(path).load(7, features=features)
    assert len(seen) == 2
    for k, (orig, got, image) in enumerate(zip(sim_views, views, seen)):
        assert image.dtype == np.uint8 and image.shape == (48, 64, 3)
        assert orig.color is not None
        np.testing.assert_array_equal(image.astype(np.float32) / np.float32(255), quantised_rgb(orig.color))
        np.testing.assert_array_equal(got.features, np.full((4, 6, 5), k + 1.0, dtype=np.float32))

    def bad_shape(rgb: np.ndarray) -> np.ndarray:
        return np.zeros((4, 6), dtype=np.float32)

    with pytest.raises(ValueError, match=r"`features\(rgb\)` has shape \(4, 6\), expected \(h, w, C\)"):
        d3fields.Replay(path).load(7, features=bad_shape)

    def too_big(rgb: np.ndarray) -> np.ndarray:
        return np.zeros((49, 6, 2), dtype=np.float32)

    with pytest.raises(ValueError, match=r"`features\(rgb\)` has shape \(49, 6, 2\)"):
        d3fields.Replay(path).load(7, features=too_big)

    class Boom(Exception):
        pass

    def raises(rgb: np.ndarray) -> np.ndarray:
        raise Boom("model failed")

    with pytest.raises(Boom, match="model failed"):
        d3fields.Replay(path).load(7, features=raises)
    with pytest.raises(TypeError, match="`features`: expected a callable"):
        d3fields.Replay(path).load(7, features=3)  # type: ignore[arg-type]


def test_other_topics(tmp_path: Path) -> None:
    path = tmp_path / "all.mcap"
    pts = np.array([[0.0, 0.0, 0.1], [0.1, 0.0, 0.1], [0.0, 0.1, 0.1]], dtype=np.float32)
    colors = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255]], dtype=np.uint8)
    rec = d3fields.Recorder(path)
    rec.log_point_cloud(1, pts, colors)
    rec.log_mesh(1, "scene", pts, np.array([[0, 1, 2]]), colors)
    rec.log_keypoints(2, pts, radius_m=0.01, color=(0, 128, 255))
    rec.log_pushes(3, np.array([[[0.0, -0.1, 0.01], [0.0, 0.1, 0.01]]]))
    rec.log_joint_states(4, ["j1", "j2"], [0.1, -0.2])
    rec.log_link_frames(4, [("world", "base_link", np.eye(4))])
    rec.finish()
    rec.finish()  # harmless
    data = path.read_bytes()
    assert data.startswith(MCAP_MAGIC) and data.endswith(MCAP_MAGIC)
    for topic in (b"/field/points", b"/field/mesh", b"/keypoints", b"/plan/pushes", b"/robot/joint_states", b"/tf"):
        assert topic in data, topic
    assert d3fields.Replay(path).times_ns == []
    with pytest.raises(ValueError, match="finished"):
        rec.log_keypoints(5, pts)


def test_errors(tmp_path: Path, sim_views: List[d3fields.View]) -> None:
    rec = d3fields.Recorder(tmp_path / "e.mcap")
    pts = np.zeros((3, 3), dtype=np.float32)
    with pytest.raises(ValueError, match=r"`colors` has shape \(2, 3\), expected \(3, 3\)"):
        rec.log_point_cloud(1, pts, np.zeros((2, 3), dtype=np.uint8))
    with pytest.raises(TypeError, match="`colors` has dtype float64"):
        rec.log_point_cloud(1, pts, np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"`points` has shape \(3, 2\), expected \(N, 3\)"):
        rec.log_keypoints(1, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="`faces`: an index is past 3 vertices"):
        rec.log_mesh(1, "m", pts, np.array([[0, 1, 7]]), np.zeros((3, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match=r"`faces` has shape \(3,\), expected \(F, 3\)"):
        rec.log_mesh(1, "m", pts, np.array([0, 1, 2]), np.zeros((3, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match="t_ns"):
        rec.log_views(2**63, sim_views)
    with pytest.raises(TypeError, match=r"`views\[0\]`: expected a d3fields.View"):
        rec.log_views(1, [3])
    with pytest.raises(ValueError, match=r"`positions` has shape \(1,\), expected \(2,\)"):
        rec.log_joint_states(1, ["a", "b"], [0.0])
    with pytest.raises(ValueError, match=r"`links`: link 0 \(world → x\) parent_from_child: last row"):
        rec.log_link_frames(1, [("world", "x", np.zeros((4, 4)))])
    with pytest.raises(ValueError, match=r"`pushes` has shape \(2, 3\), expected \(P, 2, 3\)"):
        rec.log_pushes(1, np.zeros((2, 3)))
    bad = pts.copy()
    bad[1, 2] = np.nan
    colors = np.zeros((3, 3), dtype=np.uint8)
    with pytest.raises(ValueError, match="`points`: element 5 is NaN, not finite"):
        rec.log_point_cloud(1, bad, colors)
    with pytest.raises(ValueError, match="`points`: element 5 is NaN, not finite"):
        rec.log_keypoints(1, bad)
    with pytest.raises(ValueError, match="`vertices`: element 5 is NaN, not finite"):
        rec.log_mesh(1, "m", bad, np.array([[0, 1, 2]]), colors)
    with pytest.raises(ValueError, match="`positions`: element 1 is inf, not finite"):
        rec.log_joint_states(1, ["a", "b"], [0.0, np.inf])
    with pytest.raises(ValueError, match="`radius_m`: -0.01 is not a positive finite radius"):
        rec.log_keypoints(1, pts, radius_m=-0.01)
    with pytest.raises(ValueError, match="`pushes`: element 4 is NaN, not finite"):
        rec.log_pushes(1, np.array([[[0.0, 0.0, 0.0], [0.1, np.nan, 0.0]]]))
    rec.finish()
    with pytest.raises(OSError):
        d3fields.Recorder(tmp_path / "missing" / "x.mcap")
    with pytest.raises(OSError):
        d3fields.Replay(tmp_path / "nope.mcap")
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError):
        d3fields.Replay(tmp_path / "junk.mcap")
    with pytest.raises(ValueError, match="no images at t = 9"):
        d3fields.Replay(tmp_path / "e.mcap").load(9)


def test_threads_sharing_a_recorder_take_turns(tmp_path: Path, sim_views: List[d3fields.View]) -> None:
    """Two threads log to one Recorder at once: every frame lands, none is
    torn (before, the second thread failed with "Already borrowed")."""
    import threading

    path = tmp_path / "shared.mcap"
    rec = d3fields.Recorder(path)
    errors: list = []
    barrier = threading.Barrier(2)

    def log(offset: int) -> None:
        try:
            barrier.wait()
            for k in range(5):
                rec.log_views(1_000 * (2 * k + offset) + 1, sim_views)
        except Exception as e:  # reported below
            errors.append(e)

    threads = [threading.Thread(target=log, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    rec.finish()
    assert not errors, errors
    replay = d3fields.Replay(path)
    assert replay.times_ns == sorted(1_000 * k + 1 for k in range(10))
    for t_ns in replay.times_ns:
        back = replay.load(t_ns)
        np.testing.assert_array_equal(back[1].depth, replay.load(replay.times_ns[0])[1].depth)
