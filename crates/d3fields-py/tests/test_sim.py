"""Sim: the rapier tabletop through the binding — the same renders as the Rust
crate (golden files written by examples/sim_golden.rs, bit for bit),
determinism, a Field over the rig's views whose surface labels match the
renders, pushes, the error paths, and a Sim → Field → PLY round trip."""

from __future__ import annotations

import struct
import threading
from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np
import pytest

import d3fields

GOLDEN_DIR = Path(__file__).parent / "data" / "sim_golden"

# The golden scene and camera: keep in step with examples/sim_golden.rs.
GOLDEN_OBJECTS = [("box", 0.1, 0.15, 0.4), "shoe", "mug"]
GOLDEN_SEED = 11
GOLDEN_EYE = [0.6, 0.45, 0.55]
GOLDEN_RENDER = dict(channels=8, grid_rows=6, grid_cols=8)
GOLDEN_NOISE = dict(depth_noise_m=0.002, dropout=0.05, seed=5)


def small_camera(eye: List[float] = GOLDEN_EYE) -> d3fields.Camera:
    """64 × 48 pixels, f = 60 px, looking at the table centre."""
    return d3fields.Camera.look_at(60.0, 60.0, 31.5, 23.5, 64, 48, eye, [0.0, 0.0, 0.0])


def golden(name: str) -> np.ndarray:
    return np.load(GOLDEN_DIR / f"{name}.npy")


@pytest.fixture(scope="module")
def sim() -> d3fields.Sim:
    return d3fields.Sim(seed=GOLDEN_SEED, objects=GOLDEN_OBJECTS)


@pytest.fixture(scope="module")
def rig_views(sim: d3fields.Sim) -> List[d3fields.View]:
    return sim.views(**GOLDEN_RENDER)


# --- the same numbers as Rust ------------------------------------------------


def test_render_matches_rust(sim: d3fields.Sim) -> None:
    out = sim.render(small_camera(), **GOLDEN_RENDER)
    assert set(out) == {"depth", "labels", "rgb", "features"}
    for key in out:
        np.testing.assert_array_equal(out[key], golden(key), err_msg=key)
        assert out[key].dtype == golden(key).dtype, key
    assert out["depth"].shape == (48, 64) and out["labels"].shape == (48, 64)
    assert out["rgb"].shape == (48, 64, 3) and out["features"].shape == (6, 8, 8)
    # The box, the shoe and the mug are all in view, and the table behind them.
    assert set(np.unique(out["labels"])) >= {0, 1, 2, 3}
    assert (out["depth"] > 0).mean() > 0.5


def test_noisy_render_matches_rust(sim: d3fields.Sim) -> None:
    noisy = sim.render(small_camera(), **GOLDEN_RENDER, **GOLDEN_NOISE)["depth"]
    np.testing.assert_array_equal(noisy, golden("depth_noisy"))
    clean = golden("depth")
    hit = clean > 0
    assert (noisy[hit] == 0).mean() > 0.01  # dropout
    kept = hit & (noisy > 0)
    assert 0.0005 < np.abs(noisy[kept] - clean[kept]).mean() < 0.005  # σ = 2 mm


def test_render_outputs_own_rust_buffers(sim: d3fields.Sim) -> None:
    for key, arr in sim.render(small_camera(), **GOLDEN_RENDER).items():
        assert not arr.flags.owndata and type(arr.base).__name__ == "PySliceContainer", key


# --- determinism ---------------------------------------------------------------


def test_same_seed_same_render_different_seed_differs(sim: d3fields.Sim) -> None:
    cam = small_camera()
    a = sim.render(cam, **GOLDEN_RENDER)
    b = d3fields.Sim(seed=GOLDEN_SEED, objects=GOLDEN_OBJECTS).render(cam, **GOLDEN_RENDER)
    c = d3fields.Sim(seed=GOLDEN_SEED + 1, objects=GOLDEN_OBJECTS).render(cam, **GOLDEN_RENDER)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert not np.array_equal(a["depth"], c["depth"])
    assert not np.array_equal(a["labels"], c["labels"])


def test_two_threads_render_concurrently(sim: d3fields.Sim) -> None:
    """render releases the GIL; concurrent renders of one Sim agree."""
    cams = [small_camera(), small_camera([-0.6, 0.45, 0.55])]
    expected = [sim.render(c, **GOLDEN_RENDER) for c in cams]
    results: Dict[int, Dict[str, np.ndarray]] = {}
    errors: List[BaseException] = []
    barrier = threading.Barrier(2)

    def work(k: int) -> None:
        try:
            barrier.wait()
            for _ in range(3):
                results[k] = sim.render(cams[k], **GOLDEN_RENDER)
        except BaseException as e:  # pragma: no cover - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    for k in range(2):
        for key in expected[k]:
            np.testing.assert_array_equal(results[k][key], expected[k][key])


# --- scene description ---------------------------------------------------------


def test_objects_cameras_and_robot(sim: d3fields.Sim) -> None:
    objs = sim.objects
    assert [o["instance_id"] for o in objs] == [1, 2, 3]
    assert [o["category"] for o in objs] == ["box", "shoe", "mug"]
    for o in objs:
        assert o["mass_kg"] > 0 and len(o["half_extents_m"]) == 3 and o["num_bodies"] == 1
        assert 0.8 <= o["scale"] <= 1.2
    assert sim.num_labels == 5 and sim.robot_label == 4
    # The placed box rests where it was put, on the table.
    box = sim.pose(1)
    assert box.shape == (4, 4) and box.dtype == np.float64
    np.testing.assert_allclose(box[:2, 3], [0.1, 0.15], atol=5e-3)
    np.testing.assert_allclose(box[2, 3], objs[0]["half_extents_m"][2], atol=2e-3)
    names = [name for name, _ in sim.cameras]
    assert names == ["corner_0", "corner_1", "corner_2", "corner_3"]
    cam0 = sim.cameras[0][1]
    assert (cam0.width, cam0.height, cam0.fx) == (640, 480, 600.0)
    np.testing.assert_allclose(cam0.center[2], 0.6)
    q = sim.joint_positions
    assert q.shape == (7,) and np.isfinite(q).all()
    assert sim.steps >= 360 and sim.dt_s == pytest.approx(1 / 240)
    assert "Sim(seed=11" in repr(sim)


def test_add_camera_and_top_down() -> None:
    s = d3fields.Sim(seed=2, objects=["box"])
    top = d3fields.Sim.top_down_camera(64, 48, 80.0, target=[0.0, 0.0, 0.0], height_m=1.0)
    np.testing.assert_allclose(top.center, [0.0, 0.0, 1.0], atol=1e-12)
    s.add_camera("reference", top)
    assert [n for n, _ in s.cameras][-1] == "reference"
    views = s.views(channels=4, grid_rows=6, grid_cols=8)
    assert len(views) == 5 and (views[-1].height, views[-1].width) == (48, 64)
    # Looking straight down at the table top from 1 m: depth 1 m off the box.
    depth = views[-1].depth
    assert np.median(depth) == pytest.approx(1.0, abs=1e-3)


def test_keypoints_follow_the_pose(sim: d3fields.Sim) -> None:
    pts = np.array([[0.0, 0.0, 0.0], [0.01, -0.02, 0.03]])
    world = sim.keypoints(2, pts)
    pose = sim.pose(2)
    np.testing.assert_allclose(world, pts @ pose[:3, :3].T + pose[:3, 3], atol=1e-12)


# --- Field over the rig's views --------------------------------------------------


def backproject(cam: d3fields.Camera, depth: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """World points of the pixels with a depth reading, and their (row, col)."""
    rows, cols = np.nonzero(depth > 0)
    z = depth[rows, cols].astype(np.float64)
    k = cam.intrinsic_matrix
    x = (cols - k[0, 2]) / k[0, 0] * z
    y = (rows - k[1, 2]) / k[1, 1] * z
    pc = np.stack([x, y, z, np.ones_like(z)], axis=1)
    return (pc @ cam.camera_to_world.T)[:, :3], np.stack([rows, cols], axis=1)


def test_field_from_views_labels_match_the_renders(sim: d3fields.Sim, rig_views: List[d3fields.View]) -> None:
    field = d3fields.Field(rig_views)
    assert field.num_views == 4 and field.num_instances == sim.num_labels
    assert field.channels == 8 and field.has_color
    view = rig_views[0]
    labels = view.masks
    np.testing.assert_array_equal(labels, sim.render(view.camera, **GOLDEN_RENDER)["labels"])
    points, px = backproject(view.camera, view.depth)
    pick = np.random.default_rng(0).choice(len(points), 4000, replace=False)
    points, px = points[pick], px[pick]
    out = field.query(points, features=False, masks=True)
    assert out["valid"].mean() > 0.99
    assert np.abs(out["d"][out["valid"]]).mean() < 0.005  # on the surface
    label = labels[px[:, 0], px[:, 1]]
    agree = out["masks"].argmax(axis=1) == label
    assert agree.mean() > 0.9, agree.mean()
    seen = [i for i in (1, 2, 3) if (label == i).sum() >= 20]
    assert seen, "no object in view"
    for instance in seen:  # each object in view is recognised
        assert agree[label == instance].mean() > 0.8, instance


def test_ply_round_trip(tmp_path: Path, rig_views: List[d3fields.View]) -> None:
    """Sim → views → Field → near-surface points → binary PLY → parsed back."""
    field = d3fields.Field(rig_views)
    grid, d, valid = field.grid([[-0.3, -0.3, 0.0], [0.3, 0.3, 0.15]], 0.01)
    near = (valid & (np.abs(d) < 0.005)).ravel()
    points = grid.points()[near]
    assert len(points) > 500
    colors = (np.clip(field.query(points, features=False, masks=False, color=True)["color"], 0, 1) * 255).astype(np.uint8)
    path = tmp_path / "cloud.ply"
    d3fields.write_point_cloud_ply(path, points, colors)

    vertices, parsed_colors = read_binary_ply(path)
    assert len(vertices) == len(points)
    np.testing.assert_array_equal(vertices, points)
    np.testing.assert_array_equal(parsed_colors, colors)

    d3fields.write_point_cloud_ply(str(tmp_path / "white.ply"), points[:3])
    _, white = read_binary_ply(tmp_path / "white.ply")
    np.testing.assert_array_equal(white, np.full((3, 3), 255, dtype=np.uint8))


def read_binary_ply(path: Path) -> Tuple[np.ndarray, np.ndarray]:
    """A plain parser for PLY with vertex x, y, z float and red, green, blue uchar."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    assert header[0] == "ply" and header[1] == "format binary_little_endian 1.0"
    count = next(int(line.split()[2]) for line in header if line.startswith("element vertex"))
    props = [line.split()[1:] for line in header if line.startswith("property")]
    assert props == [["float", "x"], ["float", "y"], ["float", "z"], ["uchar", "red"], ["uchar", "green"], ["uchar", "blue"]]
    record = struct.Struct("<fffBBB")
    body = data[end:]
    assert len(body) == count * record.size
    rows = [record.unpack_from(body, k * record.size) for k in range(count)]
    xyz = np.array([r[:3] for r in rows], dtype=np.float32).reshape(count, 3)
    rgb = np.array([r[3:] for r in rows], dtype=np.uint8).reshape(count, 3)
    return xyz, rgb


# --- pushes ---------------------------------------------------------------------


def test_push_moves_the_object_and_pose_reflects_it() -> None:
    s = d3fields.Sim(seed=3, objects=[("box", 0.0, 0.0, 0.0)])
    before = s.pose(1)
    report = s.push([0.0, -0.12], [0.0, 0.05], speed_m_s=0.1, height_m=0.01)
    after = s.pose(1)
    moved = after[:3, 3] - before[:3, 3]
    assert moved[1] > 0.04, moved  # pushed along +y
    assert abs(moved[2]) < 0.005  # still on the table
    k = report["steps"]
    assert report["tip_path"].shape == (k, 3) and report["times_s"].shape == (k,)
    assert np.all(np.diff(report["times_s"]) > 0)
    assert report["planned_tip_path"].shape[1] == 3
    assert report["sim_duration_s"] == pytest.approx(k * s.dt_s)
    assert report["max_tracking_error_m"] < 0.01
    # The tip came down to 1 cm and reached the end of the push.
    tip = report["tip_path"]
    assert np.min(np.linalg.norm(tip[:, :2] - [0.0, 0.05], axis=1)) < 0.01
    assert np.min(tip[:, 2]) == pytest.approx(0.01, abs=0.005)
    # Renders see the box where the pose says it is.
    cam = d3fields.Sim.top_down_camera(64, 48, 80.0, height_m=1.0)
    labels = s.render(cam, channels=4, grid_rows=6, grid_cols=8)["labels"]
    rows, cols = np.nonzero(labels == 1)
    uv, _ = cam.project(after[:3, 3][None, :])
    assert abs(cols.mean() - uv[0, 0]) < 2 and abs(rows.mean() - uv[0, 1]) < 2


def test_unreachable_push_raises_and_moves_nothing() -> None:
    s = d3fields.Sim(seed=3, objects=["box"])
    before, steps = s.pose(1), s.steps
    with pytest.raises(ValueError, match="unreachable"):
        s.push([2.0, 0.0], [2.1, 0.0])
    np.testing.assert_array_equal(s.pose(1), before)
    assert s.steps == steps


def test_pick_place_carries_a_box_and_misses_on_empty_table() -> None:
    s = d3fields.Sim(seed=3, objects=[("box", 0.0, 0.0, 0.0)], gripper=True)
    before = s.pose(1)
    top = 2.0 * before[2, 3]
    r = s.pick_place([0.0, 0.0, top - 0.025], 0.0, [0.1, -0.12, top - 0.021], 0.6)
    assert r["outcome"] == "placed" and r["instance_id"] == 1
    after = s.pose(1)
    # The simulator's own pose: at the place position, turned with the gripper, on the table.
    assert np.hypot(after[0, 3] - 0.1, after[1, 3] + 0.12) < 0.01
    assert abs(np.arctan2(after[1, 0], after[0, 0]) - 0.6) < 0.05
    assert abs(after[2, 3] - before[2, 3]) < 0.003
    assert r["sim_duration_s"] == pytest.approx(r["steps"] * s.dt_s)
    miss = s.pick_place([-0.2, 0.15, 0.03], 0.0, [-0.2, -0.1, 0.03], 0.0)
    assert miss["outcome"] == "missed" and miss["instance_id"] is None and miss["grasp_opening_m"] is None


def test_pick_place_errors_name_the_problem() -> None:
    rod = d3fields.Sim(seed=3, objects=["box"])
    with pytest.raises(ValueError, match="gripper"):
        rod.pick_place([0.0, 0.0, 0.03], 0.0, [0.1, 0.0, 0.03], 0.0)
    s = d3fields.Sim(seed=3, objects=["box"], gripper=True)
    steps = s.steps
    with pytest.raises(ValueError, match="unreachable"):
        s.pick_place([0.0, 0.0, 0.03], 0.0, [1.5, 0.0, 0.03], 0.0)
    assert s.steps == steps
    with pytest.raises(ValueError, match="grasp"):
        s.pick_place([0.0, 0.0], 0.0, [0.1, 0.0, 0.03], 0.0)
    with pytest.raises(ValueError, match=r"`grasp`: \[0.0, 0.0, NaN\] is not finite"):
        s.pick_place([0.0, 0.0, float("nan")], 0.0, [0.1, 0.0, 0.03], 0.0)


def test_step_advances_the_physics() -> None:
    s = d3fields.Sim(seed=4, objects=["mug"])
    n = s.steps
    s.step(10)
    s.step()
    assert s.steps == n + 11


def test_pusher_radius_is_the_scenes() -> None:
    wide = d3fields.Sim(seed=3, objects=["box"], pusher_radius_m=0.03)
    assert wide.pusher_radius_m == 0.03
    assert d3fields.Sim(seed=3, objects=["box"]).pusher_radius_m == 0.01
    paddle = d3fields.Sim(seed=3, objects=["box"], pusher_width_m=0.12)
    assert paddle.pusher_width_m == 0.12
    assert d3fields.Sim(seed=3, objects=["box"]).pusher_width_m == 0.0


# --- errors ---------------------------------------------------------------------


def test_errors_name_the_argument(sim: d3fields.Sim) -> None:
    with pytest.raises(ValueError, match=r"`objects\[1\]`: unknown category \"hat\""):
        d3fields.Sim(objects=["box", "hat"])
    with pytest.raises(ValueError, match=r"`objects\[0\]`: unknown category"):
        d3fields.Sim(objects=[("hat", 0.0, 0.0, 0.0)])
    with pytest.raises(TypeError, match=r"`objects`: expected a sequence"):
        d3fields.Sim(objects="shoe")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"`objects\[0\]`"):
        d3fields.Sim(objects=[3])  # type: ignore[list-item]
    with pytest.raises(TypeError, match=r"`objects\[0\]`"):
        d3fields.Sim(objects=[("box", 0.0, 0.0)])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="debris_count"):
        d3fields.Sim(objects=["debris"], debris_count=0)
    with pytest.raises(ValueError, match="pusher_radius_m"):
        d3fields.Sim(objects=["box"], pusher_radius_m=0.5)
    with pytest.raises(ValueError, match="pusher_width_m"):
        d3fields.Sim(objects=["box"], pusher_width_m=0.5)
    with pytest.raises(TypeError, match="`camera`"):
        sim.render("corner_0")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="`camera`"):
        sim.add_camera("x", None)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="grid_rows"):
        sim.render(small_camera(), grid_rows=100)
    with pytest.raises(ValueError, match=r"`dropout`: must be in \[0, 1\], got 2"):
        sim.render(small_camera(), dropout=2.0)
    with pytest.raises(ValueError, match=r"`points_in_object` has shape \(2, 2\), expected \(N, 3\)"):
        sim.keypoints(1, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="instance id 9"):
        sim.pose(9)
    with pytest.raises(ValueError, match="`instance_id`"):
        sim.pose(-1)
    with pytest.raises(ValueError, match=r"`start` has shape \(3,\), expected \(2,\)"):
        sim.push([0.0, 0.0, 0.0], [0.1, 0.0])
    with pytest.raises(ValueError, match="speed_m_s"):
        sim.push([0.0, 0.0], [0.1, 0.0], speed_m_s=-1.0)
    with pytest.raises(ValueError, match="`target` has shape"):
        d3fields.Sim.top_down_camera(target=[0.0, 0.0])


def test_ply_errors(tmp_path: Path) -> None:
    pts = np.zeros((4, 3), dtype=np.float32)
    with pytest.raises(ValueError, match=r"`points` has shape \(4, 2\), expected \(N, 3\)"):
        d3fields.write_point_cloud_ply(tmp_path / "a.ply", np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"`colors` has shape \(3, 3\), expected \(4, 3\)"):
        d3fields.write_point_cloud_ply(tmp_path / "a.ply", pts, np.zeros((3, 3), dtype=np.uint8))
    with pytest.raises(TypeError, match="`colors` has dtype"):
        d3fields.write_point_cloud_ply(tmp_path / "a.ply", pts, np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"`colors`: value 256"):
        d3fields.write_point_cloud_ply(tmp_path / "a.ply", pts, np.full((4, 3), 256))
    with pytest.raises(OSError):
        d3fields.write_point_cloud_ply(tmp_path / "missing" / "a.ply", pts)


def test_correspondence_pck_scores_any_features_on_their_own_grid() -> None:
    # The renderer's exact descriptors match across instances nearly
    # perfectly; the colour stand-in (10-pixel cells, colour only) does far
    # worse; both are scored on their own grids.
    exact = d3fields.correspondence_pck(pairs=1)
    assert [c["category"] for c in exact["categories"]] == ["box", "t_block", "mug", "shoe"]
    assert list(exact["thresholds"]) == [0.05, 0.1, 0.15]
    assert exact["mean"][1] >= 90.0 and all(c["points"] > 50 for c in exact["categories"])
    seen = []

    def colour(rgb: np.ndarray) -> np.ndarray:
        seen.append(rgb.shape)
        return d3fields.color_features(rgb)

    stand_in = d3fields.correspondence_pck(features=colour, pairs=1)
    assert seen and all(s == (144, 192, 3) for s in seen) and len(seen) == 8
    assert stand_in["mean"][1] < exact["mean"][1] - 20.0
    assert all(0 < c["points"] < e["points"] for c, e in zip(stand_in["categories"], exact["categories"]))
    with pytest.raises(ValueError, match="pairs"):
        d3fields.correspondence_pck(pairs=0)
    with pytest.raises(ValueError, match="dinov2-like"):
        d3fields.correspondence_pck(descriptors="dino")
    with pytest.raises(ValueError, match="features"):
        d3fields.correspondence_pck(features=lambda rgb: np.zeros((3,), np.float32), pairs=1)
    with pytest.raises(ZeroDivisionError):
        d3fields.correspondence_pck(features=lambda rgb: 1 / 0, pairs=1)
