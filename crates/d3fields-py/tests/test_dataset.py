"""The reference implementation's data layout: a Sim scene written with
`write_reference_frame` (and a frame written by hand with numpy + a PNG
encoder) loads back with the expected quantisation, cameras, feature and
label callables; the error paths."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path
from typing import List

import numpy as np
import pytest

import d3fields

from test_record import cell_means, quantised_rgb, small_cameras


@pytest.fixture(scope="module")
def sim_renders() -> List[dict]:
    sim = d3fields.Sim(seed=4, objects=["shoe", "mug"])
    return [dict(camera=cam, **sim.render(cam, channels=4, grid_rows=6, grid_cols=8)) for cam in small_cameras()]


@pytest.fixture(scope="module")
def sim_views(sim_renders: List[dict]) -> List[d3fields.View]:
    return [d3fields.View(r["camera"], r["depth"], r["features"], r["labels"], color=r["rgb"], num_instances=4) for r in sim_renders]


def quantised_depth(depth: np.ndarray) -> np.ndarray:
    """Millimetres as the writer rounds them (half away from zero, f32
    product), read back as mm · 1e-3 in float32; no reading → 0."""
    d = depth.astype(np.float32)
    scaled = (d * np.float32(1000)).astype(np.float64)
    ok = np.isfinite(d) & (d > 0) & (scaled < 65535.5)
    mm = np.where(ok, np.floor(np.where(ok, scaled, 0) + 0.5), 0).astype(np.uint16)
    return mm.astype(np.float32) * np.float32(1e-3)


def test_write_then_load(tmp_path: Path, sim_views: List[d3fields.View]) -> None:
    d3fields.write_reference_frame(tmp_path, "3", sim_views)
    d3fields.write_reference_frame(tmp_path, "12", sim_views)
    for i in range(2):
        for sub in ("color/3.png", "depth/3.png", "camera_extrinsics.npy", "camera_params.npy"):
            assert (tmp_path / f"camera_{i}" / sub).is_file()
    ext = np.load(tmp_path / "camera_1" / "camera_extrinsics.npy")
    assert ext.dtype == np.float64 and ext.shape == (4, 4)
    np.testing.assert_array_equal(ext, sim_views[1].camera.world_to_camera)
    par = np.load(tmp_path / "camera_0" / "camera_params.npy")
    np.testing.assert_array_equal(par, [60.0, 62.0, 31.5, 23.5])

    data = d3fields.ReferenceLayout(tmp_path)
    assert data.num_cameras == 2 and data.root == tmp_path
    assert data.frames() == ["3", "12"]  # numeric order
    cam = data.camera(1, 64, 48)
    np.testing.assert_array_equal(cam.world_to_camera, sim_views[1].camera.world_to_camera)
    views = data.load_frame("3")
    assert len(views) == 2
    for orig, got in zip(sim_views, views):
        np.testing.assert_array_equal(got.depth, quantised_depth(orig.depth))
        assert orig.color is not None and got.color is not None
        np.testing.assert_array_equal(got.color, quantised_rgb(orig.color))
        np.testing.assert_array_equal(got.camera.world_to_camera, orig.camera.world_to_camera)
        assert got.features.shape == (5, 7, 3) and got.num_instances == 1
        np.testing.assert_allclose(got.features, cell_means(got.color), atol=2e-6)
    again = d3fields.load_reference_frame(tmp_path, "12")
    np.testing.assert_array_equal(again[0].depth, views[0].depth)


def test_feature_and_label_callables(tmp_path: Path, sim_renders: List[dict], sim_views: List[d3fields.View]) -> None:
    d3fields.write_reference_frame(tmp_path, "0", sim_views)
    calls: List[int] = []

    def labels(camera: int, rgb: np.ndarray) -> np.ndarray:
        assert rgb.dtype == np.uint8 and rgb.shape == (48, 64, 3)
        calls.append(camera)
        return sim_renders[camera]["labels"].astype(np.int32)

    def features(rgb: np.ndarray) -> np.ndarray:
        return rgb[::8, ::8].astype(np.float32) / 255.0

    views = d3fields.ReferenceLayout(tmp_path).load_frame("0", features=features, labels=labels, num_instances=4)
    assert calls == [0, 1]
    for r, v in zip(sim_renders, views):
        np.testing.assert_array_equal(v.masks, r["labels"])
        assert v.num_instances == 4
        assert v.color is not None
        rgb8 = np.round(v.color * 255).astype(np.uint8)
        np.testing.assert_array_equal(v.features, rgb8[::8, ::8].astype(np.float32) / np.float32(255))
    field = d3fields.Field(views)
    assert field.num_views == 2

    with pytest.raises(TypeError, match="`num_instances`: is required with `labels`"):
        d3fields.load_reference_frame(tmp_path, "0", labels=labels)
    with pytest.raises(TypeError, match="`num_instances`: is only used with `labels`"):
        d3fields.load_reference_frame(tmp_path, "0", num_instances=3)
    with pytest.raises(ValueError, match=r"`labels\(camera, rgb\)` has shape \(4, 4\), expected \(48, 64\)"):
        d3fields.load_reference_frame(tmp_path, "0", labels=lambda i, rgb: np.zeros((4, 4), np.uint16), num_instances=2)
    with pytest.raises(TypeError, match=r"`labels\(camera, rgb\)` has dtype float64"):
        d3fields.load_reference_frame(tmp_path, "0", labels=lambda i, rgb: np.zeros((48, 64)), num_instances=2)
    with pytest.raises(ValueError, match="not below num_instances"):
        d3fields.load_reference_frame(tmp_path, "0", labels=lambda i, rgb: np.full((48, 64), 5), num_instances=2)
    with pytest.raises(ZeroDivisionError):
        d3fields.load_reference_frame(tmp_path, "0", features=lambda rgb: 1 / 0)


def png(path: Path, array: np.ndarray) -> None:
    """A minimal PNG encoder: (H, W, 3) uint8 RGB or (H, W) uint16 grey."""
    h, w = array.shape[:2]
    if array.dtype == np.uint8:
        color_type, bit_depth, raw = 2, 8, array.reshape(h, w * 3)
    else:
        color_type, bit_depth, raw = 0, 16, array.astype(">u2").view(np.uint8).reshape(h, w * 2)
    rows = b"".join(b"\x00" + raw[v].tobytes() for v in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, bit_depth, color_type, 0, 0, 0)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))


def write_by_hand(root: Path, h: int = 6, w: int = 8) -> tuple:
    rgb = (np.arange(h * w * 3).reshape(h, w, 3) * 5 % 256).astype(np.uint8)
    mm = (np.arange(h * w).reshape(h, w) * 7 + 500).astype(np.uint16)
    mm[0, 0] = 0
    ext = np.eye(4)
    ext[:3, 3] = [0.01, -0.02, 0.9]
    cam = root / "camera_0"
    png(cam / "color" / "000.png", rgb)
    png(cam / "depth" / "000.png", mm)
    np.save(cam / "camera_extrinsics.npy", ext)
    np.save(cam / "camera_params.npy", np.array([10.0, 11.0, 3.5, 2.5]))
    return rgb, mm, ext


def test_numpy_and_png_by_hand(tmp_path: Path) -> None:
    rgb, mm, ext = write_by_hand(tmp_path)
    data = d3fields.ReferenceLayout(tmp_path)
    assert data.num_cameras == 1 and data.frames() == ["000"]
    (view,) = data.load_frame("000")
    np.testing.assert_array_equal(view.depth, mm.astype(np.float32) * np.float32(1e-3))
    assert view.color is not None
    np.testing.assert_array_equal(view.color, rgb.astype(np.float32) / np.float32(255))
    np.testing.assert_array_equal(view.camera.world_to_camera, ext)
    c = view.camera
    assert (c.fx, c.fy, c.cx, c.cy, c.width, c.height) == (10.0, 11.0, 3.5, 2.5, 8, 6)


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(OSError, match="not a directory"):
        d3fields.ReferenceLayout(tmp_path / "missing")
    with pytest.raises(ValueError, match="no camera_0"):
        d3fields.ReferenceLayout(tmp_path)
    write_by_hand(tmp_path)
    data = d3fields.ReferenceLayout(tmp_path)
    with pytest.raises(OSError, match="001.png: No such file"):
        data.load_frame("001")
    with pytest.raises(ValueError, match=r"`i`: camera 1 does not exist \(1 cameras\)"):
        data.camera(1, 8, 6)
    np.save(tmp_path / "camera_0" / "camera_params.npy", np.array([10.0, 11.0, 3.5, 2.5], dtype=np.float32))
    with pytest.raises(ValueError, match="expected float64"):
        data.load_frame("000")
    np.save(tmp_path / "camera_0" / "camera_params.npy", np.array([10.0, 11.0, 3.5]))
    with pytest.raises(ValueError, match=r"shape \[3\], expected \[4\]"):
        data.load_frame("000")
    np.save(tmp_path / "camera_0" / "camera_params.npy", np.array([10.0, 11.0, 3.5, 2.5]))
    png(tmp_path / "camera_0" / "depth" / "000.png", np.zeros((6, 8, 3), np.uint8))
    with pytest.raises(ValueError, match="expected 16-bit grey"):
        data.load_frame("000")
    v = d3fields.View(d3fields.Camera(10, 10, 3.5, 2.5, 8, 6, np.eye(4)), np.ones((6, 8), np.float32), np.zeros((3, 4, 2), np.float32), np.zeros((6, 8), np.uint16))
    with pytest.raises(ValueError, match="colour"):
        d3fields.write_reference_frame(tmp_path / "out", "0", [v])
    with pytest.raises(TypeError, match=r"`views\[0\]`"):
        d3fields.write_reference_frame(tmp_path / "out", "0", ["x"])


def test_features_over_the_buffer_cap_raise_memory_error_before_copying(tmp_path: Path) -> None:
    # 512 × 640 × 4096 float32 is 5.4 GB, over the documented 4 GiB cap
    # (MAX_BUFFER_BYTES): refused before the copy, which used to abort the
    # interpreter ("memory allocation of … bytes failed") under a memory
    # limit. np.zeros maps the pages lazily, so the test itself costs nothing.
    write_by_hand(tmp_path, h=512, w=640)
    huge = np.zeros((512, 640, 4096), np.float32)
    with pytest.raises(MemoryError, match=r"`features`: the map features\(rgb\) returned would need 512 × 640 × 4096"):
        d3fields.load_reference_frame(tmp_path, "000", features=lambda rgb: huge)
    # A small map on the same path still loads.
    (view,) = d3fields.load_reference_frame(tmp_path, "000", features=lambda rgb: huge[:4, :4, :8])
    assert view.features.shape == (4, 4, 8)
