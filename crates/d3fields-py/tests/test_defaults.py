"""Every Python default has one home, the Rust library: `d3fields.defaults()`
(built in Rust from the `Default` impls and the binding crate's named
constants) lists them; the extension's signatures default to None and the stub
says `...`; leaving an argument out does what passing the listed value does;
and where a binding reads its settings back, they are the listed ones."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path
from typing import Any, Callable, Dict

import numpy as np
import pytest

import d3fields
from d3fields import _core
from d3fields.synthetic import Tabletop, corner_cameras, w1_cameras

DEFAULTS: Dict[str, Dict[str, Any]] = d3fields.defaults()
STUB = Path(_core.__file__).with_name("_core.pyi")
# Wall-clock entries of a result: never compared.
WALL_CLOCK = {"wall_s", "planning_s", "planning_wall_s", "physics_wall_s"}


def runtime(name: str) -> Any:
    """The extension's callable for a `defaults()` key ("Field", "Field.query", "associate")."""
    owner, _, member = name.partition(".")
    obj = getattr(_core, owner)
    return getattr(obj, member) if member else obj


def stub_functions() -> Dict[str, ast.FunctionDef]:
    """The stub's functions by `defaults()`-style key (a class's `__new__` under the class name)."""
    out: Dict[str, ast.FunctionDef] = {}
    for node in ast.parse(STUB.read_text()).body:
        if isinstance(node, ast.FunctionDef):
            out[node.name] = node
        elif isinstance(node, ast.ClassDef):
            for item in node.body:
                if isinstance(item, ast.FunctionDef):
                    out[node.name if item.name == "__new__" else f"{node.name}.{item.name}"] = item
    return out


def stub_defaults(fn: ast.FunctionDef) -> Dict[str, ast.expr]:
    args = fn.args
    positional = args.posonlyargs + args.args
    pairs = list(zip(positional[len(positional) - len(args.defaults):], args.defaults))
    pairs += [(a, d) for a, d in zip(args.kwonlyargs, args.kw_defaults) if d is not None]
    return {a.arg: d for a, d in pairs}


def is_ellipsis(node: ast.expr) -> bool:
    return isinstance(node, ast.Constant) and node.value is Ellipsis


def is_none(node: ast.expr) -> bool:
    return isinstance(node, ast.Constant) and node.value is None


# --- where the defaults are written ------------------------------------------


def test_the_stub_leaves_every_default_to_the_extension() -> None:
    functions = stub_functions()
    for name, values in DEFAULTS.items():
        assert name in functions, f"{name} is not in the stub"
        got = stub_defaults(functions[name])
        for arg in values:
            assert arg in got and is_ellipsis(got[arg]), f"stub {name}({arg}=...): {ast.dump(got.get(arg, ast.Pass()))}"
    # No literal default anywhere in the stub, and every `...` is listed.
    for name, fn in functions.items():
        for arg, node in stub_defaults(fn).items():
            if is_ellipsis(node):
                assert arg in DEFAULTS.get(name, {}), f"stub {name}({arg}=...) is not in defaults()"
            else:
                assert is_none(node), f"stub {name}({arg}={ast.unparse(node)}) restates a default"


def test_the_extension_signatures_default_to_none() -> None:
    for name, values in DEFAULTS.items():
        params = inspect.signature(runtime(name)).parameters
        for arg in values:
            assert arg in params and params[arg].default is None, f"{name}: {params.get(arg)}"
    # No literal default in any binding signature.
    callables = []
    for attr in _core.__all__ if hasattr(_core, "__all__") else dir(_core):
        obj = getattr(_core, attr)
        if inspect.isclass(obj):
            callables.append((attr, obj))
            callables += [(f"{attr}.{m}", getattr(obj, m)) for m in vars(obj) if not m.startswith("_")]
        elif callable(obj):
            callables.append((attr, obj))
    checked = 0
    for name, obj in callables:
        try:
            sig = inspect.signature(obj)
        except (TypeError, ValueError):
            continue
        checked += 1
        for p in sig.parameters.values():
            assert p.default in (inspect.Parameter.empty, None), f"{name}({p.name}={p.default!r}) restates a default"
    assert checked > 40


def test_defaults_have_the_python_types() -> None:
    for name, values in DEFAULTS.items():
        for arg, value in values.items():
            assert isinstance(value, (bool, int, float, str, tuple)), (name, arg, value)
    assert DEFAULTS["Recorder.log_keypoints"]["color"] == (255, 0, 0)


# --- what a binding reads back -------------------------------------------------


@pytest.fixture(scope="module")
def scene() -> Tabletop:
    return Tabletop(4, 3)


@pytest.fixture(scope="module")
def cams() -> list:
    return corner_cameras(64, 48, 60.0, 0.8, 0.6)


@pytest.fixture(scope="module")
def field(scene: Tabletop, cams: list) -> d3fields.Field:
    return d3fields.Field([scene.render(c, 6, 8, True) for c in cams])


@pytest.fixture(scope="module")
def sim() -> d3fields.Sim:
    return d3fields.Sim(seed=2, objects=["box"])


def test_read_back_settings_are_the_rust_defaults(scene: Tabletop, cams: list, sim: d3fields.Sim) -> None:
    d = DEFAULTS
    f = d3fields.Field([scene.render(c, 6, 8) for c in cams])
    assert (f.mu, f.delta, f.depth_interp) == (d["Field"]["mu"], d["Field"]["delta"], d["Field"]["depth_interp"])
    net = d3fields.PushDynamics.load()
    p = d["PushDynamics.load"]
    assert (net.step_length_m, net.max_substeps, net.pusher_height_m, net.rigid) == (
        p["step_length_m"], p["max_substeps"], p["pusher_height_m"], p["rigid"])
    assert Tabletop().channels == d["Tabletop"]["channels"] and Tabletop.w1().channels == d["Tabletop.w1"]["channels"]
    v = scene.render(cams[0])
    r = d["Tabletop.render"]
    assert v.grid_shape == (r["grid_rows"], r["grid_cols"]) and v.has_color == r["color"]
    for cam, w in [(corner_cameras()[0], d["corner_cameras"]), (w1_cameras()[0], d["w1_cameras"])]:
        assert (cam.width, cam.height, cam.fx) == (w["width"], w["height"], w["f"])
    c = d["corner_cameras"]
    centre = corner_cameras()[0].center
    assert np.isclose(np.hypot(centre[0], centre[1]), c["distance"]) and np.isclose(centre[2], c["height_m"])
    t = d3fields.Sim.top_down_camera()
    td = d["Sim.top_down_camera"]
    assert (t.width, t.height, t.fx) == (td["width"], td["height"], td["focal_px"])
    assert np.isclose(t.center[2], td["height_m"])
    s = d3fields.Sim(objects=["box"])
    assert (s.seed, s.pusher_radius_m, s.pusher_width_m) == (d["Sim"]["seed"], d["Sim"]["pusher_radius_m"],
                                                            d["Sim"]["pusher_width_m"])
    before = sim.steps
    sim.step()
    assert sim.steps - before == d["Sim.step"]["n"]
    rd = d["Sim.render"]
    assert sim.render(sim.cameras[0][1])["features"].shape == (rd["grid_rows"], rd["grid_cols"], rd["channels"])


def test_planner_reads_back_its_defaults(field: d3fields.Field, cams: list) -> None:
    planner, _ = planner_case(field, cams[0])
    p = planner()
    assert (p.samples, p.horizon) == (DEFAULTS["PushPlanner"]["samples"], DEFAULTS["PushPlanner"]["horizon"])


# --- leaving an argument out is passing the listed value ------------------------


def assert_same(a: Any, b: Any, where: str = "") -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            if k not in WALL_CLOCK:
                assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype, where
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, d3fields.Camera):
        assert_same((a.intrinsic_matrix, a.world_to_camera, a.width, a.height),
                    (b.intrinsic_matrix, b.world_to_camera, b.width, b.height), where)
    elif isinstance(a, d3fields.View):
        assert_same((a.camera, a.depth, a.features, a.masks, a.color), (b.camera, b.depth, b.features, b.masks, b.color),
                    where)
    elif isinstance(a, d3fields.Keypoints):
        assert_same((a.instance, a.points, a.descriptors), (b.instance, b.points, b.descriptors), where)
    elif isinstance(a, d3fields.Mesh):
        assert_same((a.vertices, a.faces, a.normals, a.features, a.masks, a.instances),
                    (b.vertices, b.faces, b.normals, b.features, b.masks, b.instances), where)
    elif isinstance(a, d3fields.Pca):
        assert_same((a.mean, a.components, a.ranges), (b.mean, b.components, b.ranges), where)
    elif isinstance(a, Tabletop):
        x = np.linspace(-0.2, 0.2, 15).reshape(5, 3)
        assert_same((a.channels, a.boxes, a.descriptor(x)), (b.channels, b.boxes, b.descriptor(x)), where)
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def planner_case(field: d3fields.Field, cam: d3fields.Camera):
    """A planner of 12 keypoints of box 1 towards a goal 2 cm along +x: (make, run)."""
    bounds = np.array([[-0.3, -0.3, -0.05], [0.3, 0.3, 0.15]], np.float32)
    kp = d3fields.sample_keypoints(field, 1, bounds, count=12)
    goal_px, _ = cam.project(kp.points + np.float32([0.02, 0.0, 0.0]))
    idx = np.arange(len(kp), dtype=np.int64)
    cost = d3fields.GoalCost(len(kp), [(cam, idx, goal_px.astype(np.float32), np.ones(len(kp), np.float32))])
    net = d3fields.PushDynamics.load()
    ids = np.zeros(len(kp), np.int64)

    def make(**kw: Any) -> d3fields.PushPlanner:
        return d3fields.PushPlanner(net, cost, ids, **kw)

    def run(**kw: Any) -> Any:
        p = make(**kw)
        u = p.command(kp.points)
        return u, p.costs, p.weights, p.sampled_actions, p.nominal

    return make, run


def cases(scene: Tabletop, cams: list, field: d3fields.Field, sim: d3fields.Sim, tmp: Path) -> Dict[str, Callable[..., Any]]:
    bounds = np.array([[-0.3, -0.3, -0.05], [0.3, 0.3, 0.15]], np.float32)
    views = [scene.render(c, 6, 8, True) for c in cams]
    renders = [sim.render(cam, channels=4, grid_rows=6, grid_cols=8) for _, cam in sim.cameras[:2]]
    segs = [(cam, r["depth"], r["labels"]) for (_, cam), r in zip(sim.cameras[:2], renders)]
    kp = d3fields.sample_keypoints(field, 1, bounds, count=20)
    goal = d3fields.GoalImage(views[0].features, cams[0].width, cams[0].height)
    rng = np.random.default_rng(0)
    feats = rng.normal(size=(300, 5)).astype(np.float32)
    ids = np.zeros(len(kp), np.int64)
    runs = iter(range(1000))

    def log_keypoints(**kw: Any) -> bytes:
        path = tmp / f"keypoints{next(runs)}.mcap"
        with d3fields.Recorder(path) as rec:
            rec.log_keypoints(0, kp.points, **kw)
        return path.read_bytes()

    def track(**kw: Any) -> Any:
        t = d3fields.Tracker(**kw)
        t.add(kp)
        return t.step(field), t.points(0)

    def non_rigid(**kw: Any) -> Any:
        return track(mode="non_rigid", **kw)

    def apply(**kw: Any) -> Any:
        net = d3fields.PushDynamics.load(**kw)
        return net.apply(kp.points, ids, [-0.05, 0.0], [0.03, 0.01]), net.substeps([-0.05, 0.0], [0.03, 0.01])

    def fresh_sim(**kw: Any) -> Any:
        s = d3fields.Sim(objects=["box"], **kw)
        return s.seed, s.pose(1), s.pusher_radius_m, s.pusher_width_m

    def step(**kw: Any) -> Any:
        s = d3fields.Sim(seed=4, objects=["box"])
        s.step(**kw)
        return s.steps, s.pose(1)

    def push(**kw: Any) -> Any:
        s = d3fields.Sim(seed=4, objects=["box"])
        return s.push([0.0, -0.1], [0.0, -0.07], **kw), s.pose(1)

    def ros2_bag(**kw: Any) -> Any:
        from test_ros2 import Rig  # the rig written with mcap-ros2-support

        path = tmp / "ros2_rig.mcap"
        if not path.exists():
            Rig().write(path)
        bag = d3fields.Ros2Bag(path, **kw)
        return bag.stamps_ns, list(bag.frames())

    _, plan = planner_case(field, cams[0])
    return {
        "associate": lambda **kw: d3fields.associate(segs, **kw),
        "goal_correspondence": lambda **kw: d3fields.goal_correspondence(goal, kp.descriptors, **kw),
        # One pair: the default 16 would take seconds; the other defaults are compared.
        "correspondence_pck": lambda **kw: d3fields.correspondence_pck(**{**kw, "pairs": 1}),
        "PushDynamics.load": apply,
        "Field": lambda **kw: d3fields.Field(views, **kw).query(kp.points),
        "Field.query": lambda **kw: field.query(kp.points, **kw),
        "Field.mesh": lambda **kw: field.mesh(bounds, **kw),
        "Field.bounds": lambda **kw: field.bounds(**kw),
        "sample_keypoints": lambda **kw: d3fields.sample_keypoints(field, 1, bounds, **kw),
        "farthest_point_sampling": lambda **kw: d3fields.farthest_point_sampling(kp.points, 5, **kw),
        "Pca.fit": lambda **kw: d3fields.Pca.fit(feats, **kw),
        "Recorder.log_keypoints": log_keypoints,
        "Sim": fresh_sim,
        "Sim.top_down_camera": lambda **kw: d3fields.Sim.top_down_camera(**kw),
        "Sim.render": lambda **kw: sim.render(sim.cameras[0][1], **kw),
        "Sim.views": lambda **kw: sim.views(**kw),
        "Sim.step": step,
        "Sim.push": push,
        "Tabletop": lambda **kw: Tabletop(**kw),
        "Tabletop.w1": lambda **kw: Tabletop.w1(**kw),
        "Tabletop.render": lambda **kw: scene.render(cams[0], **kw),
        "corner_cameras": lambda **kw: corner_cameras(**kw),
        "w1_cameras": lambda **kw: w1_cameras(**kw),
        "Tracker": track,
        "Tracker(non_rigid)": non_rigid,
        "rearrange_task": lambda **kw: d3fields.rearrange_task(**kw),
        "render_goals": lambda **kw: d3fields.render_goals(**kw),
        "benchmark_units": lambda **kw: d3fields.benchmark_units(**kw),
        "push_data_shards": lambda **kw: d3fields.push_data_shards(40, **kw),
        "PushPlanner": plan,
        "Ros2Bag": ros2_bag,
        # Depth from 4 to 12 m with noise, so every default matters.
        "smooth_depth": lambda **kw: d3fields.smooth_depth(
            (np.linspace(4.0, 12.0, 48 * 64).reshape(48, 64)
             + 0.03 * np.random.default_rng(0).standard_normal((48, 64))).astype(np.float32), **kw),
    }


# A default episode (15 pushes of the learned planner in the simulator) is too
# slow for the suite: `rearrange`, `benchmark_episode` and `rearrange_bench`
# (20 seeds of every task) are held to the stub and signature checks above.
NOT_RUN = {"rearrange", "benchmark_episode", "rearrange_bench"}


@pytest.fixture(scope="module")
def all_cases(scene, cams, field, sim, tmp_path_factory) -> Dict[str, Callable[..., Any]]:
    return cases(scene, cams, field, sim, tmp_path_factory.mktemp("defaults"))


def test_every_default_has_a_case(all_cases) -> None:
    assert set(DEFAULTS) - NOT_RUN == {k for k in all_cases if "(" not in k}


@pytest.mark.parametrize("name", sorted(set(DEFAULTS) - NOT_RUN) + ["Tracker(non_rigid)"])
def test_leaving_arguments_out_passes_the_rust_defaults(name: str, all_cases) -> None:
    run = all_cases[name]
    values = dict(DEFAULTS[name.split("(")[0]])
    if name == "Tracker(non_rigid)":
        values.pop("mode")
    assert_same(run(), run(**values), name)
