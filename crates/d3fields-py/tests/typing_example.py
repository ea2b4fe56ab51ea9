"""A short user script, checked by `mypy --strict` against the stubs (it is
also run by test_typing_example.py)."""

import tempfile
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np
from numpy.typing import NDArray

import d3fields
from d3fields.features import DINOv2Extractor, FeatureExtractor
from d3fields.synthetic import Tabletop, corner_cameras


def stand_in(x: NDArray[np.float32]) -> NDArray[np.float32]:
    h, w = x.shape[2] // 14, x.shape[3] // 14
    return np.zeros((1, h * w, 4), dtype=np.float32)


def build() -> Tuple[d3fields.Field, NDArray[np.float32]]:
    cams: List[d3fields.Camera] = corner_cameras(80, 60, 75.0, 0.8, 0.6)
    scene = Tabletop(channels=8, seed=7)
    views: List[d3fields.View] = [scene.render(c, grid_rows=6, grid_cols=8, color=True) for c in cams]
    field = d3fields.Field(views, mu=0.02, depth_interp="nearest")
    points: NDArray[np.float32] = d3fields.Grid([[-0.3, -0.3, 0.0], [0.3, 0.3, 0.1]], 0.05).points()
    return field, points


def record_load_plan(views: List[d3fields.View]) -> float:
    """Recorder/Replay, the reference layout, and the push planner."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        with d3fields.Recorder(root / "scene.mcap") as rec:
            rec.log_views(1, views)
            rec.log_keypoints(1, np.zeros((2, 3), dtype=np.float32), radius_m=0.01)
            rec.log_pushes(2, np.zeros((1, 2, 3)))
        replay = d3fields.Replay(root / "scene.mcap")
        times: List[int] = replay.times_ns
        replayed: List[d3fields.View] = replay.load(times[0], features=lambda rgb: np.zeros((3, 4, 2), dtype=np.float32))
        d3fields.write_reference_frame(root / "data", "0", views)
        layout = d3fields.ReferenceLayout(root / "data")
        loaded: List[d3fields.View] = layout.load_frame(layout.frames()[0])
        again = d3fields.load_reference_frame(root / "data", "0", labels=lambda i, rgb: np.zeros(rgb.shape[:2], dtype=np.uint16), num_instances=1)
    dynamics = d3fields.PushDynamics.load()
    kp = np.array([[0.0, 0.0, 0.02], [0.02, 0.0, 0.02], [0.0, 0.02, 0.02]], dtype=np.float32)
    ids = np.ones(3, dtype=np.uint32)
    moved: NDArray[np.float32] = dynamics.apply(kp, ids, [-0.05, 0.01], [0.03, 0.01])
    cam = d3fields.Sim.top_down_camera(64, 48, 60.0, height_m=1.0)
    cost = d3fields.GoalCost(3, [(cam, np.arange(3), np.full((3, 2), 30.0, dtype=np.float32), np.ones(3, dtype=np.float32))])
    planner = d3fields.PushPlanner(dynamics, cost, ids, samples=16, horizon=1, bounds=[[-0.1] * 4, [0.1] * 4], seed=3)
    push: NDArray[np.float32] = planner.command(kp)
    return float(moved.sum() + push.sum()) + len(replayed) + len(loaded) + len(again)


def main() -> float:
    field, points = build()
    cams = corner_cameras(80, 60, 75.0, 0.8, 0.6)
    d, valid = field.geometry(points)
    out: Dict[str, NDArray[np.generic]] = field.query(points, features=True, masks=True, color=True)
    grad: NDArray[np.float32] = field.backward(points, grad_d=np.ones(len(points)))
    grid, volume, _ = field.grid(np.array([[-0.3, -0.3, 0.0], [0.3, 0.3, 0.1]]), 0.05)
    extractor: FeatureExtractor = DINOv2Extractor(stand_in)
    feats: NDArray[np.float32] = extractor(np.zeros((60, 80, 3), dtype=np.uint8))
    cam = d3fields.Camera(75.0, 75.0, 39.5, 29.5, 80, 60, np.eye(4))
    view = d3fields.View(cam, np.ones((60, 80)), feats, np.zeros((60, 80), dtype=np.uint16), num_instances=2)
    uv, z = cam.project(points)
    front = z > 0
    keypoints: d3fields.Keypoints = d3fields.sample_keypoints(field, 1, [[-0.25, -0.2, -0.02], [0.0, 0.05, 0.15]], count=20)
    tracker = d3fields.Tracker(iterations=5)
    track: int = tracker.add(keypoints)
    steps = tracker.step(field)
    loss: float = float(steps[0]["loss_after"])
    goal = d3fields.GoalImage(np.zeros((6, 8, 8), dtype=np.float32), 80, 60)
    match = d3fields.goal_correspondence(goal, keypoints.descriptors, scale=10.0)
    cost = d3fields.GoalCost(len(keypoints), [(cams[0], np.arange(len(keypoints)), match["points"], match["confidence"])])
    c, dc = cost.cost_and_gradient(tracker.points(track))
    sim = d3fields.Sim(seed=1, objects=[("mug", 0.1, 0.1, 0.0), "box"])
    small = d3fields.Sim.top_down_camera(32, 24, 20.0, height_m=1.0)
    sim.add_camera("top", small)
    rendered: Dict[str, NDArray[np.generic]] = sim.render(small, channels=4, grid_rows=3, grid_cols=4)
    names: List[str] = [name for name, _ in sim.cameras]
    pose: NDArray[np.float64] = sim.pose(1)
    world: NDArray[np.float64] = sim.keypoints(2, np.zeros((2, 3)))
    q: NDArray[np.float64] = sim.joint_positions
    sim.step(2)
    d3fields.write_point_cloud_ply("/dev/null", points, np.zeros((len(points), 3), dtype=np.uint8))
    mesh: d3fields.Mesh = field.mesh([[-0.3, -0.3, -0.05], [0.3, 0.3, 0.15]], 0.05, normals="central")
    verts: NDArray[np.float32] = mesh.vertices
    data_bounds: NDArray[np.float32] = field.bounds(max_depth_m=field.max_depth_m, margin_m=0.01)
    sparse: d3fields.Mesh = field.mesh(step=0.05, dense=False, margin_steps=2.0, max_blocks=10_000)
    reason: Optional[str] = sparse.empty_reason
    extent: NDArray[np.float32] = sparse.bounds
    work: int = sparse.nodes_evaluated + sparse.blocks + len(reason or "") + int(extent.size + data_bounds.size)
    faces: NDArray[np.uint32] = mesh.faces
    mesh.save_ply("/dev/null", colors="instances")
    pca = d3fields.Pca.fit(np.random.default_rng(0).standard_normal((10, 4)))
    rgb: NDArray[np.uint8] = pca.colors(np.zeros((2, 4)))
    relabelled: List[NDArray[np.uint16]] = d3fields.associate([(cam, np.ones((60, 80)), np.ones((60, 80), dtype=np.uint16))])
    extra = work + float(verts.sum()) + len(faces) + int(rgb.sum()) + len(relabelled) + float(rendered["depth"].sum()) + len(names) + float(pose[0, 0] + world.sum() + q.sum()) + len(sim.objects)
    total = extra + loss + c + float(dc.sum()) + float(d[valid].sum()) + float(grad.sum()) + float(volume.sum()) + float(uv[front].sum())
    return total + len(out) + len(grid) + view.channels + record_load_plan(views_of(cams))


def views_of(cams: List[d3fields.Camera]) -> List[d3fields.View]:
    scene = Tabletop(channels=4, seed=7)
    return [scene.render(c, grid_rows=6, grid_cols=8, color=True) for c in cams]


if __name__ == "__main__":
    print(main())
