"""Ros2Bag: a rosbag2 MCAP written by the PyPI package `mcap-ros2-support`
(an implementation independent of ours) read back through d3fields gives
the views it was made from: pixels bit for bit, poses through the tf tree,
the same fused geometry; bad messages are errors naming topic and index."""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List

import numpy as np
import pytest

import d3fields
from d3fields.synthetic import Tabletop, corner_cameras
from ros2_messages import CAMERA_INFO, IMAGE, TF, camera_info, stamp, transform

mcap_ros2_writer = pytest.importorskip("mcap_ros2.writer")

W, H = 64, 48
T0 = 1_700_000_000_000_000_000
DT = 100_000_000
FRAMES = 4
class Rig:
    """Three cameras: 16UC1 + rgb8, 32FC1 + bgr8 (row padding), 16UC1 + rgba8;
    tf world → base_link (static) → rig (dynamic) → cam_i optical (static)."""

    def __init__(self) -> None:
        scene = Tabletop(4, 3)
        self.cameras = corner_cameras(W, H, 60.0, 0.8, 0.6)[:3]
        self.depth: List[np.ndarray] = []
        self.rgb: List[np.ndarray] = []
        for i, cam in enumerate(self.cameras):
            view = scene.render(cam, 6, 8, True)
            color = view.color
            assert color is not None
            color8 = np.round(color * 255.0).astype(np.uint8)
            self.rgb.append(color8.astype(np.float32) / np.float32(255.0))
            if i == 1:
                self.depth.append(view.depth)
            else:
                mm = np.round(view.depth * 1000.0).astype(np.uint16)
                self.depth.append(mm.astype(np.float32) * np.float32(1e-3))
        self.color8 = [np.round(r * 255.0).astype(np.uint8) for r in self.rgb]
        self.base = np.eye(4)
        self.base[:3, 3] = [0.1, -0.2, 0.0]
        c, s = np.cos(0.3), np.sin(0.3)
        self.base[:2, :2] = [[c, -s], [s, c]]
        self.rig = np.eye(4)
        self.rig[:3, 3] = [0.0, 0.05, 0.25]

    def write(self, path: Path, bad: str = "", compressed: bool = True) -> None:
        with open(path, "wb") as f:
            if compressed:
                w = mcap_ros2_writer.Writer(f)
            else:
                w = mcap_ros2_writer.Writer(f, compression=mcap_ros2_writer.CompressionType.NONE)
            image = w.register_msgdef("sensor_msgs/msg/Image", IMAGE)
            info = w.register_msgdef("sensor_msgs/msg/CameraInfo", CAMERA_INFO)
            tf = w.register_msgdef("tf2_msgs/msg/TFMessage", TF)
            world_rig = self.base @ self.rig
            statics = [transform("world", "base_link", T0, self.base)]
            for i, cam in enumerate(self.cameras):
                rig_cam = np.linalg.inv(world_rig) @ np.asarray(cam.camera_to_world)
                statics.append(transform("rig", f"cam_{i}_optical", T0, rig_cam))
            w.write_message("/tf_static", tf, {"transforms": statics}, log_time=T0 - DT, publish_time=T0 - DT)
            for k in range(-1, FRAMES + 1):
                t = T0 + k * DT
                w.write_message("/tf", tf, {"transforms": [transform("base_link", "rig", t, self.rig)]},
                                log_time=t, publish_time=t)
            for i, cam in enumerate(self.cameras):
                msg = camera_info(cam, T0, f"cam_{i}_optical")
                w.write_message(f"/cam_{i}/color/camera_info", info, msg, log_time=T0, publish_time=T0)
                for frame in range(FRAMES):
                    jitter = ((i * 3 + frame * 5) % 7 - 3) * 1_000_000
                    t = T0 + frame * DT + jitter
                    header = {"stamp": stamp(t), "frame_id": f"cam_{i}_optical"}
                    c8 = self.color8[i]
                    if i == 0:
                        enc, data, step = "rgb8", c8.tobytes(), W * 3
                    elif i == 1:
                        padded = np.zeros((H, W * 3 + 4), np.uint8)
                        padded[:, : W * 3] = c8[:, :, ::-1].reshape(H, W * 3)
                        enc, data, step = "bgr8", padded.tobytes(), W * 3 + 4
                    else:
                        rgba = np.concatenate([c8, np.full((H, W, 1), 255, np.uint8)], axis=2)
                        enc, data, step = "rgba8", rgba.tobytes(), W * 4
                    if bad == "encoding" and (i, frame) == (1, 2):
                        enc = "yuv422"
                    msg = {"header": header, "height": H, "width": W, "encoding": enc, "is_bigendian": 0,
                           "step": step, "data": data}
                    w.write_message(f"/cam_{i}/color/image_raw", image, msg, log_time=t, publish_time=t)
                    if i == 1:
                        enc, data, step = "32FC1", self.depth[1].astype("<f4").tobytes(), W * 4
                    else:
                        mm = np.round(self.depth[i] * 1000.0).astype("<u2")
                        enc, data, step = "16UC1", mm.tobytes(), W * 2
                    if bad == "short" and (i, frame) == (2, 1):
                        data = data[: len(data) // 2]
                    msg = {"header": header, "height": H, "width": W, "encoding": enc, "is_bigendian": 0,
                           "step": step, "data": data}
                    w.write_message(f"/cam_{i}/aligned_depth_to_color/image_raw", image, msg, log_time=t,
                                    publish_time=t)
            w.finish()


@pytest.fixture(scope="module")
def rig() -> Rig:
    return Rig()


@pytest.fixture(scope="module")
def bag_path(rig: Rig, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("ros2") / "rig.mcap"
    rig.write(path)
    return path


def test_cameras_and_frames(bag_path: Path) -> None:
    bag = d3fields.Ros2Bag(bag_path)
    cams = bag.cameras
    assert [c["name"] for c in cams] == ["/cam_0", "/cam_1", "/cam_2"]
    assert cams[0]["depth"] == "/cam_0/aligned_depth_to_color/image_raw"
    assert all(c["color_messages"] == FRAMES and not c["distorted"] for c in cams)
    assert bag.num_frames == FRAMES
    span = bag.time_span_ns
    assert span is not None and T0 - 3_000_000 <= span[0] < span[1] <= T0 + 3 * DT + 3_000_000
    assert bag.bad_messages == []
    assert d3fields.Ros2Bag(bag_path, tolerance_s=0.0005).num_frames < FRAMES


def test_views_match_the_views_they_were_made_from(rig: Rig, bag_path: Path) -> None:
    bag = d3fields.Ros2Bag(bag_path)
    frames = list(bag.frames())
    assert [t for t, _ in frames] == bag.stamps_ns
    grid = d3fields.Grid(np.array([[-0.3, -0.3, -0.05], [0.3, 0.3, 0.15]], np.float32), 0.02)
    points = grid.points()
    for _, views in frames:
        assert len(views) == 3
        for i, view in enumerate(views):
            np.testing.assert_array_equal(view.depth, rig.depth[i])
            color = view.color
            assert color is not None
            np.testing.assert_array_equal(color, rig.rgb[i])
            np.testing.assert_allclose(view.camera.world_to_camera, rig.cameras[i].world_to_camera, atol=1e-9)
        masks = np.zeros((H, W), np.uint16)
        same = [d3fields.View(v.camera, rig.depth[i], v.features, masks, rig.rgb[i]) for i, v in enumerate(views)]
        true = [d3fields.View(rig.cameras[i], rig.depth[i], v.features, masks, rig.rgb[i]) for i, v in enumerate(views)]
        d_bag, valid_bag = d3fields.Field(views).geometry(points)
        d_same, valid_same = d3fields.Field(same).geometry(points)
        d_true, valid_true = d3fields.Field(true).geometry(points)
        np.testing.assert_array_equal(d_bag, d_same)
        np.testing.assert_array_equal(valid_bag, valid_same)
        assert valid_bag.mean() > 0.25
        np.testing.assert_array_equal(valid_bag, valid_true)
        assert np.abs(d_bag - d_true).max() < 1e-5


def test_uncompressed_chunks_read_the_same(rig: Rig, bag_path: Path, tmp_path: Path) -> None:
    """Uncompressed chunks (rosbag2's default) are read in place, zstd ones
    through the mcap crate: the same frames."""
    plain = tmp_path / "plain.mcap"
    rig.write(plain, compressed=False)
    assert plain.stat().st_size > 2 * bag_path.stat().st_size
    a = list(d3fields.Ros2Bag(plain).frames())
    b = list(d3fields.Ros2Bag(bag_path).frames())
    assert [t for t, _ in a] == [t for t, _ in b]
    for (_, va), (_, vb) in zip(a, b):
        for x, y in zip(va, vb):
            np.testing.assert_array_equal(x.depth, y.depth)
            np.testing.assert_array_equal(x.color, y.color)
            np.testing.assert_array_equal(x.camera.world_to_camera, y.camera.world_to_camera)


def test_world_frame_and_providers(rig: Rig, bag_path: Path) -> None:
    bag = d3fields.Ros2Bag(bag_path, world_frame="base_link")
    calls: List[int] = []

    def features(rgb: np.ndarray) -> np.ndarray:
        assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8
        return np.ones((6, 8, 5), np.float32)

    def labels(camera: int, rgb: np.ndarray) -> np.ndarray:
        calls.append(camera)
        return np.ones((H, W), np.uint16)

    stamp_ns, views = next(iter(bag.frames(features=features, labels=labels, num_instances=2)))
    assert stamp_ns == bag.stamps_ns[0]
    assert calls == [0, 1, 2] and views[0].channels == 5 and views[0].num_instances == 2
    want = np.asarray(rig.cameras[0].world_to_camera) @ rig.base
    np.testing.assert_allclose(views[0].camera.world_to_camera, want, atol=1e-9)
    with pytest.raises(TypeError, match="num_instances"):
        bag.frames(labels=labels)
    with pytest.raises(ValueError, match="tolerance_s"):
        d3fields.Ros2Bag(bag_path, tolerance_s=-1.0)


def test_bad_messages(rig: Rig, tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    rig.write(path, bad="encoding")
    with pytest.raises(ValueError, match=r"topic `/cam_1/color/image_raw`, message 2: unsupported colour encoding"):
        list(d3fields.Ros2Bag(path).frames())
    frames = d3fields.Ros2Bag(path, skip_bad=True).frames()
    assert len(list(frames)) == FRAMES - 1
    assert len(frames.skipped) == 1 and "message 2" in frames.skipped[0]

    rig.write(path, bad="short")
    with pytest.raises(ValueError, match=r"/cam_2/aligned_depth_to_color/image_raw`, message 1: .*exceeds"):
        list(d3fields.Ros2Bag(path).frames())
    with pytest.raises(ValueError, match="no tf path"):
        list(d3fields.Ros2Bag(path, world_frame="map").frames())
    truncated = tmp_path / "cut.mcap"
    truncated.write_bytes(path.read_bytes()[:5000])
    with pytest.raises(ValueError, match="MCAP"):
        d3fields.Ros2Bag(truncated)
    with pytest.raises(OSError):
        d3fields.Ros2Bag(tmp_path / "missing.mcap")


def test_perception_callbacks_on_a_bag(bag_path: Path, tiny_model_folders: Dict[str, Path]) -> None:
    """d3fields.models.Perception's callbacks on a bag's frames (the tiny
    random-weight models): DINOv2 grids, the segmenter's per-view labels as
    the masks, then association into scene instances."""
    from d3fields import models

    p = models.Perception(
        features=models.Dinov2Features.from_pretrained(tiny_model_folders["dinov2"]),
        segmenter=models.GroundedSam.from_pretrained(tiny_model_folders["detector"], tiny_model_folders["sam"], min_area_px=4),
        prompts=["mug"], box_threshold=0.0, text_threshold=0.0,
    )
    bag = d3fields.Ros2Bag(bag_path, world_frame="base_link")
    _, views = next(iter(bag.frames(features=p.features, labels=p.labels, num_instances=p.num_instances)))
    assert sorted(p.segmentations) == [0, 1, 2]
    for i, v in enumerate(views):
        assert v.grid_shape == (H // 10, W // 10) and v.channels == 32 and v.num_instances == models.MAX_INSTANCES + 1
        np.testing.assert_array_equal(v.masks, p.segmentations[i].labels)
    assert any(p.segmentations[i].num_labels > 0 for i in range(3))
    scene = p.associate(views)
    assert len({v.num_instances for v in scene}) == 1
    for v, s in zip(scene, views):
        np.testing.assert_array_equal(v.masks > 0, s.masks > 0)


def test_threads_sharing_one_frames_iterator_each_get_distinct_frames(bag_path: Path) -> None:
    import threading

    import time

    def slow_features(rgb: np.ndarray) -> np.ndarray:
        time.sleep(0.02)  # keep each frame in flight long enough to overlap
        return np.ones((6, 8, 5), np.float32)

    stamps_serial = [stamp for stamp, _ in d3fields.Ros2Bag(bag_path).frames()]
    frames = d3fields.Ros2Bag(bag_path).frames(features=slow_features)
    got: List[List[int]] = [[], []]
    errors: list = []

    def drain(k: int) -> None:
        try:
            for stamp, views in frames:
                got[k].append(stamp)
        except Exception as e:  # reported below
            errors.append(e)

    threads = [threading.Thread(target=drain, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert sorted(got[0] + got[1]) == sorted(stamps_serial)
    assert frames.remaining == 0
