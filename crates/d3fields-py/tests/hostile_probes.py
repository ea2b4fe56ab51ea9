"""The probe table of test_hostile.py: every public call of ``d3fields`` with
one argument replaced by a hostile value.

Each table row is ``Entry(name, build, args)``: ``build(env)`` returns the
callable and keyword arguments of a good call, and ``args`` lists, per Python
argument name, the bad values tried (``Bad(cls, value, expect)``; ``value``
is the value itself or a function of the good value). Every probe is the good
call with one argument replaced, called by keyword. Expectations:

* ``"error"``: ValueError, TypeError, OSError or MemoryError (OverflowError
  for a negative or huge int given to an unsigned parameter: PyO3's
  conversion) whose message or PEP 678 notes name the argument (for files:
  the path);
* ``"ok"``: returns, and for ``noncontig`` / ``readonly`` / ``list`` inputs
  the same result as the good call;
* ``"clean"``: either of the two.

Never acceptable: ``PanicException``, a "(please report)" RuntimeError, any
other exception type, an abort (the probes run in worker processes, see
test_hostile.py) or a hang. Besides the per-argument probes, each row gets
an unknown keyword (``kw``) and, per required argument, a missing one
(``missing``). The table is the documentation of what was probed.

The worker entry point is ``python -m hostile_probes <first> <last>``: it
prints ``S <index>`` before and ``R <json>`` after each probe.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

import d3fields
from d3fields.synthetic import Tabletop, corner_cameras, w1_cameras

NAN = float("nan")
INF = float("inf")
CLEAN_ERRORS = (ValueError, TypeError, OSError, MemoryError)


# --------------------------------------------------------------------------- fixtures


class Env:
    """Fixtures built lazily, once per worker process (immutable ones cached;
    ``fresh_*`` build a new mutable object per probe)."""

    def __init__(self) -> None:
        self._cache: Dict[str, Any] = {}
        self.tmp = Path(tempfile.mkdtemp(prefix="d3fields-hostile-"))

    def _get(self, key: str, make: Callable[[], Any]) -> Any:
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    # the controller ------------------------------------------------------
    @property
    def goal_images(self) -> List[Any]:
        def make() -> List[Any]:
            out = []
            for g in d3fields.render_goals("push_single", 0):
                h, w = g["labels"].shape
                image = d3fields.GoalImage(g["features"], w, h, g["labels"])
                out.append((image, [(k + 1, int(i)) for k, i in enumerate(g["objects"])], d3fields.reference_camera()))
            return out

        return self._get("goal_images", make)

    @property
    def robot_views(self) -> List[Dict[str, Any]]:
        return self._get("robot_views", lambda: d3fields.SimRobot("push_single", 0).observe())

    def fresh_controller(self) -> d3fields.Controller:
        return d3fields.Controller(self.goal_images, ["t_block"], push_budget=1, samples=8, iterations=1)

    # cameras, views, fields -------------------------------------------------
    @property
    def cam(self) -> d3fields.Camera:
        return self._get("cam", lambda: d3fields.Camera(20.0, 20.0, 7.5, 5.5, 16, 12, np.eye(4)))

    @property
    def plane_parts(self) -> Dict[str, Any]:
        def make() -> Dict[str, Any]:
            return dict(
                camera=self.cam,
                depth=np.full((12, 16), 1.0, np.float32),
                features=np.ascontiguousarray(np.broadcast_to(np.arange(1, 5, dtype=np.float32), (6, 8, 4))),
                masks=np.ones((12, 16), np.uint16),
                color=np.full((12, 16, 3), 0.5, np.float32),
                num_instances=2,
            )

        return self._get("plane_parts", make)

    @property
    def plane(self) -> d3fields.View:
        return self._get("plane", lambda: d3fields.View(**self.plane_parts))

    @property
    def tabletop(self) -> Tabletop:
        return self._get("tabletop", lambda: Tabletop(8, 7))

    @property
    def views(self) -> List[d3fields.View]:
        def make() -> List[d3fields.View]:
            cams = corner_cameras(80, 60, 75.0, 0.8, 0.6)
            return [self.tabletop.render(c, 6, 8, True) for c in cams]

        return self._get("views", make)

    @property
    def field(self) -> d3fields.Field:
        return self._get("field", lambda: d3fields.Field(self.views))

    bounds = np.array([[-0.3, -0.3, -0.05], [0.3, 0.3, 0.15]], np.float32)

    @property
    def points(self) -> np.ndarray:
        def make() -> np.ndarray:
            g = np.linspace(-0.2, 0.2, 5, dtype=np.float32)
            return np.stack(np.meshgrid(g, g, np.float32([0.0, 0.05])), -1).reshape(-1, 3).copy()

        return self._get("points", make)

    @property
    def mesh(self) -> d3fields.Mesh:
        return self._get("mesh", lambda: self.field.mesh(step=0.02))

    @property
    def pca(self) -> d3fields.Pca:
        return self._get("pca", lambda: d3fields.Pca.fit(self.features_nc))

    @property
    def features_nc(self) -> np.ndarray:
        return self._get(
            "features_nc", lambda: np.random.default_rng(0).standard_normal((50, 8)).astype(np.float32)
        )

    @property
    def keypoints(self) -> d3fields.Keypoints:
        return self._get("keypoints", lambda: d3fields.sample_keypoints(self.field, 1, self.bounds, count=10))

    def fresh_tracker(self) -> d3fields.Tracker:
        t = d3fields.Tracker(iterations=3)
        t.add(self.keypoints)
        return t

    # goals and planning -----------------------------------------------------
    @property
    def goal_features(self) -> np.ndarray:
        return self._get(
            "goal_features", lambda: np.random.default_rng(1).standard_normal((6, 8, 8)).astype(np.float32)
        )

    @property
    def goal(self) -> d3fields.GoalImage:
        return self._get("goal", lambda: d3fields.GoalImage(self.goal_features, 80, 60))

    @property
    def cost_term(self) -> Tuple[Any, np.ndarray, np.ndarray, np.ndarray]:
        def make() -> Tuple[Any, np.ndarray, np.ndarray, np.ndarray]:
            idx = np.arange(4, dtype=np.int64)
            px = np.array([[10.0, 10.0], [20.0, 10.0], [10.0, 20.0], [20.0, 20.0]], np.float32)
            return (d3fields.reference_camera(), idx, px, np.ones(4, np.float32))

        return self._get("cost_term", make)

    @property
    def cost(self) -> d3fields.GoalCost:
        return self._get("cost", lambda: d3fields.GoalCost(6, [self.cost_term]))

    @property
    def kp6(self) -> np.ndarray:
        return np.array(
            [[0.0, 0.0, 0.02], [0.03, 0.0, 0.02], [0.0, 0.03, 0.02], [0.3, 0.3, 0.02], [0.33, 0.3, 0.02], [0.3, 0.33, 0.02]],
            np.float32,
        )

    ids6 = np.array([1, 1, 1, 2, 2, 2], np.int64)

    @property
    def dynamics(self) -> d3fields.PushDynamics:
        return self._get("dynamics", lambda: d3fields.PushDynamics.load())

    def fresh_planner(self) -> d3fields.PushPlanner:
        return d3fields.PushPlanner(self.dynamics, self.cost, self.ids6, samples=8)

    # simulator ----------------------------------------------------------------
    def fresh_sim(self, **kw: Any) -> d3fields.Sim:
        return d3fields.Sim(**kw)

    @property
    def sim_cam(self) -> d3fields.Camera:
        return self._get("sim_cam", lambda: d3fields.Sim.top_down_camera(width=32, height=24, focal_px=30.0))

    # files ------------------------------------------------------------------------
    def file(self, name: str, data: bytes) -> str:
        path = self.tmp / name
        path.write_bytes(data)
        return str(path)

    @property
    def mcap(self) -> str:
        def make() -> str:
            path = self.tmp / "good.mcap"
            with d3fields.Recorder(path) as rec:
                rec.log_views(5, [self.plane])
            return str(path)

        return self._get("mcap", make)

    @property
    def replay(self) -> d3fields.Replay:
        return self._get("replay", lambda: d3fields.Replay(self.mcap))

    @property
    def layout_root(self) -> str:
        def make() -> str:
            root = self.tmp / "layout"
            d3fields.write_reference_frame(root, "0", [self.plane])
            return str(root)

        return self._get("layout_root", make)

    @property
    def pca_file(self) -> str:
        def make() -> str:
            path = self.tmp / "good.pca"
            self.pca.save(path)
            return str(path)

        return self._get("pca_file", make)

    @property
    def checkpoint(self) -> str:
        def make() -> str:
            # A safetensors file: 8-byte header length, JSON header, data.
            header = json.dumps({"w": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}}).encode()
            return self.file("small.safetensors", len(header).to_bytes(8, "little") + header + b"\0\0\0\0")

        return self._get("checkpoint", make)


# --------------------------------------------------------------------------- the table


@dataclass
class Bad:
    """One hostile value of an argument: class, value (or a function of the
    good value), expectation ("error" | "ok" | "clean")."""

    cls: str
    value: Any
    expect: str = "error"
    tag: str = ""

    def make(self, good: Any) -> Any:
        return self.value(good) if callable(self.value) and not isinstance(self.value, type) else self.value


@dataclass
class Entry:
    name: str
    build: Callable[[Env], Tuple[Callable[..., Any], Dict[str, Any]]]
    args: Dict[str, List[Bad]]
    required: Sequence[str] = ()
    #: False for calls whose result is not comparable (fresh objects with state).
    compare: bool = True
    #: What the good call does ("ok"; "clean" where it is meant to fail
    #: early, e.g. an unreachable pick, or "skip" where it would run for minutes).
    good: str = "ok"
    #: Other names a message may use for an argument (e.g. "term 0" for `terms`).
    aliases: Dict[str, List[str]] = field(default_factory=dict)


def _nan_at(a: np.ndarray) -> np.ndarray:
    b = np.array(a, dtype=np.float64 if a.dtype.kind != "f" else a.dtype, copy=True)
    b.flat[b.size // 2] = np.nan
    return b


def _inf_at(a: np.ndarray) -> np.ndarray:
    b = np.array(a, dtype=np.float64 if a.dtype.kind != "f" else a.dtype, copy=True)
    b.flat[0] = np.inf
    return b


def _noncontig(a: np.ndarray) -> np.ndarray:
    wide = np.repeat(np.asarray(a)[..., None], 2, axis=-1)
    out = wide[..., 0]
    assert not out.flags.c_contiguous or out.size <= 1
    return out


def _readonly(a: np.ndarray) -> np.ndarray:
    b = np.array(a, copy=True)
    b.flags.writeable = False
    return b


def _cut_last(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    return a[..., :-1] if a.shape[-1] > 1 else np.concatenate([a, a], axis=-1)


def _cut_first(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    return a[:-1] if a.shape[0] > 1 else np.concatenate([a, a], axis=0)


def array_bads(
    *,
    required: bool = True,
    nan: str = "error",
    inf: Optional[str] = None,
    empty: str = "clean",
    shape: str = "last",
    integer: bool = False,
) -> List[Bad]:
    """The classes of bad input for an array argument."""
    bads = [
        Bad("dtype", lambda a: np.asarray(a).astype(np.complex64), tag="complex"),
        Bad("dtype", lambda a: np.asarray(a).astype(str), tag="str"),
        Bad("dtype", lambda a: np.asarray(a).astype(object), "clean", tag="object"),
        Bad("ndim", lambda a: np.asarray(a)[None], tag="plus1"),
        Bad("ndim", lambda a: np.asarray(a).ravel() if np.ndim(a) > 1 else np.asarray(a)[0], tag="minus1"),
        Bad("empty", lambda a: np.asarray(a)[:0], empty),
        Bad("noncontig", _noncontig, "ok"),
        Bad("readonly", _readonly, "ok"),
        Bad("list", lambda a: np.asarray(a).tolist(), "ok"),
        Bad("none", None, "error" if required else "ok"),
        Bad("type", "abc", tag="str"),
        Bad("type", object(), tag="object"),
    ]
    if shape == "last":
        bads.append(Bad("shape", _cut_last, tag="last"))
    elif shape == "first":
        bads.append(Bad("shape", _cut_first, tag="first"))
    if integer:
        bads.append(Bad("dtype", lambda a: np.asarray(a).astype(np.float32), tag="float"))
        bads.append(Bad("range", lambda a: np.asarray(a, np.int64) * 0 - 1, tag="negative"))
    else:
        bads.append(Bad("nan", _nan_at, nan))
        bads.append(Bad("inf", _inf_at, inf or nan))
    return bads


def float_bads(
    *, required: bool = False, nan: str = "error", negative: Optional[str] = None, zero: Optional[str] = None,
    inf: Optional[str] = None,
) -> List[Bad]:
    """NaN, ±inf, a string, a list, None (and optionally negative, zero)."""
    bads = [
        Bad("nan", NAN, nan),
        Bad("inf", INF, inf or nan, tag="pos"),
        Bad("inf", -INF, inf or nan, tag="neg"),
        Bad("type", "abc", tag="str"),
        Bad("type", [1.0], tag="list"),
        Bad("none", None, "error" if required else "ok"),
    ]
    if negative:
        bads.append(Bad("range", -0.5, negative, tag="negative"))
    if zero:
        bads.append(Bad("range", 0.0, zero, tag="zero"))
    return bads


def int_bads(*, required: bool = False, zero: Optional[str] = None, negative: str = "error") -> List[Bad]:
    """A negative int, a float, a string, 2**70, None (and optionally zero)."""
    bads = [
        Bad("range", -1, negative, tag="negative"),
        Bad("type", 1.5, tag="float"),
        Bad("type", "abc", tag="str"),
        Bad("range", 2**70, tag="huge"),
        Bad("none", None, "error" if required else "ok"),
    ]
    if zero:
        bads.append(Bad("range", 0, zero, tag="zero"))
    return bads


def str_bads(*, required: bool = False) -> List[Bad]:
    return [Bad("range", "no-such-name", tag="unknown"), Bad("type", 3, tag="int"), Bad("none", None, "error" if required else "ok")]


def obj_bads(*, required: bool = True) -> List[Bad]:
    """A wrong object type where a d3fields object is expected."""
    return [Bad("type", "abc", tag="str"), Bad("type", 3, tag="int"), Bad("none", None, "error" if required else "ok")]


def path_bads(env_dir: Callable[[], Path], *, reader: bool = True) -> List[Bad]:
    """Missing, a directory, empty, random, truncated (readers); a missing parent (writers)."""
    if not reader:
        return [Bad("file", lambda _: str(env_dir() / "no" / "such" / "dir" / "out.bin"), tag="missing_parent"),
                Bad("file", lambda _: str(env_dir()), tag="directory"), Bad("type", 3, tag="int")]
    rng = np.random.default_rng(3)
    junk = rng.integers(0, 256, 4096, dtype=np.uint8).tobytes()

    def write(name: str, data: bytes) -> str:
        p = env_dir() / name
        p.write_bytes(data)
        return str(p)

    return [
        Bad("file", lambda _: str(env_dir() / "missing.bin"), tag="missing"),
        Bad("file", lambda _: str(env_dir()), tag="directory"),
        Bad("file", lambda _: write("empty.bin", b""), tag="empty"),
        Bad("file", lambda _: write("random.bin", junk), tag="random"),
        Bad("file", lambda good: write("truncated.bin", Path(good).read_bytes()[: max(1, len(Path(good).read_bytes()) // 2)]) if Path(good).is_file() else write("t.bin", b"\x89"), tag="truncated"),
        Bad("type", 3, tag="int"),
    ]


def callback_bads() -> List[Bad]:
    return [
        Bad("type", 3, tag="notcallable"),
        Bad("callback", lambda _: (lambda *a: np.zeros((2, 2, 2, 2), np.float32)), tag="wrong_ndim"),
        Bad("callback", lambda _: (lambda *a: "abc"), tag="returns_str"),
        Bad("callback", lambda _: (lambda *a: (_ for _ in ()).throw(KeyError("boom"))), "raises:KeyError", tag="raises"),
    ]


#: Sizes that cannot fit in memory: MemoryError or ValueError naming the argument.
def size_bads(*values: int) -> List[Bad]:
    return [Bad("size", v, tag=f"{v:.0e}".replace("+", "")) for v in values]


def build_table() -> List[Entry]:
    E = Entry
    tmp: Callable[[], Path] = lambda: ENV.tmp
    rows: List[Entry] = []
    add = rows.append

    # Camera ----------------------------------------------------------------------------------
    cam_kw = dict(fx=20.0, fy=20.0, cx=7.5, cy=5.5, width=16, height=12, world_to_camera=np.eye(4))
    add(E("Camera", lambda env: (d3fields.Camera, dict(cam_kw)), {
        "fx": float_bads(required=True, negative="error", zero="error"),
        "fy": float_bads(required=True, negative="error", zero="error"),
        "cx": float_bads(required=True),
        "cy": float_bads(required=True),
        "width": int_bads(required=True, zero="error") + size_bads(10**12),
        "height": int_bads(required=True, zero="error"),
        "world_to_camera": array_bads() + [Bad("range", np.diag([2.0, 1, 1, 1]), tag="not_rigid")],
    }, required=list(cam_kw)))
    la_kw = dict(fx=20.0, fy=20.0, cx=7.5, cy=5.5, width=16, height=12, eye=np.array([1.0, 1.0, 1.0]), target=np.zeros(3))
    add(E("Camera.look_at", lambda env: (d3fields.Camera.look_at, dict(la_kw, up=np.array([0.0, 0.0, 1.0]))), {
        "fx": float_bads(required=True, negative="error"),
        "eye": array_bads() + [Bad("range", lambda a: np.zeros(3), tag="eye_is_target")],
        "target": array_bads(),
        "up": array_bads(required=False) + [Bad("range", np.array([1.0, 1.0, 1.0]), tag="parallel"),
                                            Bad("range", np.zeros(3), tag="zero")],
    }, required=list(la_kw)))
    add(E("Camera.project", lambda env: (env.cam.project, dict(points=env.points)), {
        "points": array_bads(nan="clean"),
    }, required=["points"]))

    # View ------------------------------------------------------------------------------------
    add(E("View", lambda env: (d3fields.View, dict(env.plane_parts)), {
        "camera": obj_bads(),
        "depth": array_bads(nan="ok", empty="error") + [Bad("range", lambda a: -a, "clean", tag="negative")],
        "features": array_bads(empty="error", shape="none")
        + [Bad("dtype", lambda a: np.asarray(a, np.float16), "ok", tag="float16")]
        + size_bads(),
        "masks": array_bads(integer=True, empty="error", shape="none")
        + [Bad("range", lambda a: np.full(a.shape, 70000, np.int64), tag="over_u16"),
           Bad("range", lambda a: np.full(a.shape, 5, np.uint16), tag="over_num_instances")],
        "color": array_bads(required=False, nan="error"),
        "num_instances": int_bads(zero="error") + size_bads(10**9, 10**12),
    }, required=["camera", "depth", "features", "masks"]))
    add(E("View.masks65535", lambda env: (d3fields.View, dict(env.plane_parts, masks=np.full((12, 16), 65535, np.uint16), num_instances=None)), {
        "masks": [Bad("size", lambda a: a, "clean", tag="label65535")],
    }, good="clean"))  # 65 536 instance channels: MemoryError past MAX_INSTANCES

    # Grid ------------------------------------------------------------------------------------
    add(E("Grid", lambda env: (d3fields.Grid, dict(bounds=env.bounds, step=0.05)), {
        "bounds": array_bads() + [Bad("range", lambda a: a[::-1].copy(), tag="inverted")],
        "step": float_bads(required=True, negative="error", zero="error") + size_bads() + [Bad("size", 1e-7, tag="tiny")],
    }, required=["bounds", "step"]))

    # Field ------------------------------------------------------------------------------------
    add(E("Field", lambda env: (d3fields.Field, dict(views=env.views)), {
        "views": [Bad("empty", [], tag="list"), Bad("type", "abc", tag="str"), Bad("type", [1, 2], tag="ints"),
                  Bad("none", None), Bad("size", lambda v: list(v) * 100, tag="too_many"),
                  Bad("range", lambda v: [v[0], ENV.plane], tag="inconsistent")],  # "view 1: ..." names it
        "mu": float_bads(negative="error", zero="error"),
        "delta": float_bads(negative="error"),
        "depth_interp": str_bads(),
        "min_depth_m": float_bads(negative="error"),
        "max_depth_m": float_bads(negative="error", inf="clean") ,
        "simd": str_bads(),
    }, required=["views"], aliases={"views": ["view 1"]}))
    add(E("Field.geometry", lambda env: (env.field.geometry, dict(points=env.points)), {"points": array_bads()}, required=["points"]))
    add(E("Field.query", lambda env: (env.field.query, dict(points=env.points)), {
        "points": array_bads() + size_bads(),
        "features": [Bad("type", "abc", tag="str"), Bad("none", None, "ok")],
        "color": [Bad("type", "abc", tag="str")],
        "indices": array_bads(required=False, integer=True, shape="none", empty="clean")
        + [Bad("range", np.array([10**9]), tag="out_of_range")],
    }, required=["points"]))
    add(E("Field.query_huge", lambda env: (env.field.query, dict(points=np.zeros((1, 3), np.float32))), {
        "points": [Bad("size", lambda a: np.broadcast_to(np.float32(0.0), (3 * 10**8, 3)), tag="3e8_points")],
    }))
    add(E("Field.backward", lambda env: (env.field.backward, dict(points=env.points, grad_d=np.ones(len(env.points), np.float32))), {
        "points": array_bads(),
        "grad_d": array_bads(required=False, shape="first"),
        "grad_f": array_bads(required=False, shape="last"),
        "grad_p": array_bads(required=False, shape="last"),
    }, required=["points"]))
    add(E("Field.reference", lambda env: (env.field.reference, dict(points=env.points)), {"points": array_bads(nan="clean")}, required=["points"]))
    add(E("Field.grid", lambda env: (env.field.grid, dict(bounds=env.bounds, step=0.05)), {
        "bounds": array_bads(),
        "step": float_bads(required=True, negative="error", zero="error") + [Bad("size", 1e-7, tag="tiny")],
    }, required=["bounds", "step"]))
    add(E("Field.bounds", lambda env: (env.field.bounds, dict()), {
        "min_depth_m": float_bads(negative="error"),
        "max_depth_m": float_bads(negative="error", inf="clean"),
        "margin_m": float_bads(negative="clean"),
    }))
    add(E("Field.mesh", lambda env: (env.field.mesh, dict(step=0.02)), {
        "bounds": array_bads(required=False, empty="error"),
        "step": float_bads(negative="error", zero="error") + [Bad("size", 1e-7, tag="tiny")],
        "iso": float_bads(),
        "normals": str_bads(),
        "features": [Bad("range", "nope", tag="unknown_str"), Bad("type", 3, tag="int"),
                     Bad("shape", np.ones((3, 5), np.float32), tag="projection_channels")],
        "margin_steps": float_bads(negative="error"),
        "max_blocks": int_bads(zero="clean"),
    }))
    add(E("Field.project", lambda env: (env.field.project, dict(projection=np.ones((3, 8), np.float32))), {
        "projection": array_bads(empty="error") + [Bad("type", 3, tag="int")],
    }, required=["projection"]))

    # Mesh -----------------------------------------------------------------------------------------
    add(E("Mesh.save_ply", lambda env: (env.mesh.save_ply, dict(path=str(env.tmp / "m.ply"))), {
        "path": path_bads(tmp, reader=False),
        "colors": [Bad("range", "nope", tag="unknown_str"), Bad("shape", np.zeros((2, 3), np.uint8), tag="rows"),
                   Bad("dtype", lambda _: np.zeros((ENV.mesh.num_vertices, 3), np.float32) + 0.5, tag="float")],
        "pca": [Bad("type", 3, tag="int")],
    }, required=["path"]))

    # Pca ----------------------------------------------------------------------------------------------
    add(E("Pca.fit", lambda env: (d3fields.Pca.fit, dict(features=env.features_nc)), {
        "features": array_bads(empty="error", shape="none") + [Bad("shape", np.ones((50, 2), np.float32), "clean", tag="two_channels")],
        "instances": array_bads(required=False, integer=True, shape="first"),
        "max_samples": int_bads(zero="clean"),
        "seed": [Bad("range", -1, tag="negative"), Bad("type", "abc", tag="str")],
    }, required=["features"]))
    add(E("Pca.load", lambda env: (d3fields.Pca.load, dict(path=env.pca_file)), {"path": path_bads(tmp)}, required=["path"]))
    add(E("Pca.save", lambda env: (env.pca.save, dict(path=str(env.tmp / "x.pca"))), {"path": path_bads(tmp, reader=False)}, required=["path"]))
    add(E("Pca.project", lambda env: (env.pca.project, dict(features=env.features_nc)), {"features": array_bads(nan="clean")}, required=["features"]))
    add(E("Pca.colors", lambda env: (env.pca.colors, dict(features=env.features_nc)), {
        "features": array_bads(),
        "instances": array_bads(required=False, integer=True, shape="first"),
    }, required=["features"]))

    # associate --------------------------------------------------------------------------------------
    def seg(env: Env) -> List[Tuple[Any, ...]]:
        p = env.plane_parts
        return [(p["camera"], p["depth"], p["masks"]), (p["camera"], p["depth"], p["masks"])]

    add(E("associate", lambda env: (d3fields.associate, dict(segmentations=seg(env))), {
        "segmentations": [Bad("type", 3, tag="int"), Bad("type", [3], tag="item_int"), Bad("type", [(1, 2)], tag="short_tuple"),
                          Bad("shape", lambda s: [(s[0][0], s[0][1][:-1], s[0][2])], tag="depth_rows"),
                          Bad("dtype", lambda s: [(s[0][0], s[0][1], s[0][2].astype(np.float32))], tag="labels_float"),
                          Bad("empty", [], "clean"), Bad("none", None)],
        "voxel_m": float_bads(negative="error", zero="error"),
        "iou": float_bads(negative="error") + [Bad("range", 2.0, tag="above_one")],
    }, required=["segmentations"]))

    # Tabletop / cameras -------------------------------------------------------------------------
    add(E("Tabletop", lambda env: (Tabletop, dict(channels=8, seed=1)), {
        "channels": int_bads(zero="clean") + size_bads(10**9, 10**12),
        "seed": [Bad("range", -1, tag="negative"), Bad("type", "abc", tag="str")],
    }))
    add(E("Tabletop.w1", lambda env: (Tabletop.w1, dict(channels=8)), {"channels": int_bads(zero="clean") + size_bads(10**12)}))
    add(E("Tabletop.with_motion", lambda env: (env.tabletop.with_motion, dict(box=0, yaw=0.1, translation=np.zeros(3))), {
        "box": int_bads(required=True) + [Bad("range", 99, tag="out_of_range")],
        "yaw": float_bads(required=True, nan="clean"),
        "translation": array_bads(nan="clean"),
    }, required=["box", "yaw", "translation"]))
    for meth in ("object_to_world", "world_to_object"):
        add(E(f"Tabletop.{meth}", (lambda m: lambda env: (getattr(env.tabletop, m), dict(box=0, points=env.points)))(meth), {
            "box": [Bad("range", 99, tag="out_of_range"), Bad("range", -1, tag="negative")],
            "points": array_bads(nan="clean"),
        }, required=["box", "points"]))
    add(E("Tabletop.render", lambda env: (env.tabletop.render, dict(camera=corner_cameras(16, 12, 15.0, 0.8, 0.6)[0], grid_rows=3, grid_cols=4)), {
        "camera": obj_bads(),
        "grid_rows": int_bads(zero="error") + [Bad("size", 10**6, "clean", tag="1e06")],
        "grid_cols": int_bads(zero="error"),
    }, required=["camera"]))
    add(E("Tabletop.descriptor", lambda env: (env.tabletop.descriptor, dict(points=env.points)), {"points": array_bads(nan="clean")}, required=["points"]))
    add(E("Tabletop.cast", lambda env: (env.tabletop.cast, dict(origin=np.array([0.0, 0.0, 1.0]), direction=np.array([0.0, 0.0, -1.0]))), {
        "origin": array_bads(nan="clean"),
        "direction": array_bads(nan="clean") + [Bad("range", np.zeros(3), "clean", tag="zero")],
    }, required=["origin", "direction"]))
    add(E("corner_cameras", lambda env: (corner_cameras, dict(width=16, height=12)), {
        "width": int_bads(zero="error") + size_bads(10**12),
        "f": float_bads(negative="error", zero="error"),
        "distance": float_bads(negative="clean", zero="error"),
        "height_m": float_bads(),
    }))
    add(E("w1_cameras", lambda env: (w1_cameras, dict(width=16, height=12)), {
        "width": int_bads(zero="error"),
        "f": float_bads(negative="error", zero="error"),
    }))

    # keypoints / tracking ----------------------------------------------------------------------------
    add(E("Keypoints", lambda env: (d3fields.Keypoints, dict(instance=1, points=np.zeros((3, 3), np.float32), descriptors=np.zeros((3, 8), np.float32))), {
        "instance": int_bads(required=True),
        "points": array_bads(empty="clean"),
        "descriptors": array_bads(shape="first"),
    }, required=["instance", "points", "descriptors"]))
    add(E("sample_keypoints", lambda env: (d3fields.sample_keypoints, dict(field=env.field, instance=1, bounds=env.bounds, count=5)), {
        "field": obj_bads(),
        "instance": int_bads(required=True) + [Bad("range", 99, tag="out_of_range")],
        "bounds": array_bads() + [Bad("range", lambda a: a[::-1].copy(), tag="inverted")],
        "count": int_bads(zero="error") + [Bad("size", 10**12, "clean", tag="1e12")],
        "max_abs_d": float_bads(negative="error"),
        "min_instance_probability": float_bads(negative="error") + [Bad("range", 1.5, tag="above_one")],
        "coarse_step": float_bads(negative="error", zero="error") + [Bad("size", 1e-7, tag="tiny")],
        "fine_step": float_bads(negative="error", zero="error") + [Bad("size", 1e-7, tag="tiny")],
        "seed": [Bad("range", -1, tag="negative")],
    }, required=["field", "instance", "bounds"]))
    add(E("farthest_point_sampling", lambda env: (d3fields.farthest_point_sampling, dict(points=env.points, count=5)), {
        "points": array_bads(),
        "count": int_bads(required=True, zero="clean") + [Bad("size", 10**12, "clean", tag="huge_count")],
    }, required=["points", "count"]))
    add(E("Tracker", lambda env: (d3fields.Tracker, dict()), {
        "lr": float_bads(negative="error", zero="error"),
        "lr_final": float_bads(negative="error"),
        "iterations": int_bads(zero="clean"),
        "descriptor_weight": float_bads(negative="error"),
        "distance_weight": float_bads(negative="error"),
        "regularizer_weight": float_bads(negative="error"),
        "mode": str_bads(),
    }, compare=False))
    add(E("Tracker.non_rigid", lambda env: (d3fields.Tracker, dict(mode="non_rigid")), {
        "rigidity_weight": float_bads(negative="error"),
        "neighbours": int_bads(zero="clean") + [Bad("size", 10**12, "clean", tag="1e12")],
        "offset_lr": float_bads(negative="error", zero="error"),
    }, compare=False))
    add(E("Tracker.add", lambda env: (d3fields.Tracker().add, dict(keypoints=env.keypoints)), {
        "keypoints": obj_bads() + [Bad("nan", lambda k: d3fields.Keypoints(k.instance, _nan_at(k.points), k.descriptors), tag="nan_point"),
                                   Bad("nan", lambda k: d3fields.Keypoints(k.instance, k.points, _nan_at(k.descriptors)), tag="nan_descriptor")],
    }, required=["keypoints"], compare=False, aliases={"keypoints": ["points", "descriptors"]}))
    add(E("Tracker.points", lambda env: (env.fresh_tracker().points, dict(track=0)), {
        "track": [Bad("range", 5, tag="out_of_range"), Bad("range", -1, tag="negative"), Bad("type", "abc", tag="str")],
    }, required=["track"]))
    add(E("Tracker.instance", lambda env: (env.fresh_tracker().instance, dict(track=0)), {
        "track": [Bad("range", 5, tag="out_of_range"), Bad("range", -1, tag="negative")],
    }, required=["track"]))
    add(E("Tracker.step", lambda env: (env.fresh_tracker().step, dict(field=env.field)), {
        "field": obj_bads() + [Bad("range", lambda f: d3fields.Field([ENV.plane]), tag="other_channels")],
    }, required=["field"], compare=False))

    # goals ---------------------------------------------------------------------------------------------
    add(E("GoalImage", lambda env: (d3fields.GoalImage, dict(features=env.goal_features, width=80, height=60)), {
        "features": array_bads(empty="error", shape="none"),
        "width": int_bads(required=True, zero="error") + [Bad("size", 10**12, "clean", tag="1e12")],
        "height": int_bads(required=True, zero="error"),
        "labels": array_bads(required=False, integer=True)
        + [Bad("shape", np.zeros((3, 3), np.int64), tag="size")],
    }, required=["features", "width", "height"]))
    add(E("GoalImage.cell_center", lambda env: (env.goal.cell_center, dict(i=0, j=0)), {
        "i": [Bad("range", 99, "clean", tag="out_of_range"), Bad("range", -1, tag="negative"), Bad("type", "abc", tag="str")],
        "j": [Bad("range", 99, "clean", tag="out_of_range")],  # a cell centre outside the image is well defined
    }, required=["i", "j"]))
    add(E("goal_correspondence", lambda env: (d3fields.goal_correspondence, dict(goal=env.goal, keypoint_descriptors=env.features_nc[:5])), {
        "goal": obj_bads(),
        "keypoint_descriptors": array_bads(),
        "scale": float_bads(negative="error", zero="error"),
        "instance": [Bad("range", -1, tag="negative"), Bad("range", 99, "clean", tag="absent")],
    }, required=["goal", "keypoint_descriptors"]))
    add(E("GoalCost", lambda env: (d3fields.GoalCost, dict(n_keypoints=6, terms=[env.cost_term])), {
        "n_keypoints": int_bads(required=True, zero="error") + [Bad("range", 2, tag="below_indices")],
        "terms": [Bad("type", 3, tag="int"), Bad("type", [3], tag="item_int"), Bad("type", [(1, 2)], tag="short_tuple"),
                  Bad("empty", [], "clean"), Bad("none", None),
                  Bad("shape", lambda t: [(t[0][0], t[0][1], t[0][2][:2], t[0][3])], tag="goal_px_rows"),
                  Bad("nan", lambda t: [(t[0][0], t[0][1], _nan_at(t[0][2]), t[0][3])], tag="goal_px"),
                  Bad("nan", lambda t: [(t[0][0], t[0][1], t[0][2], _nan_at(t[0][3]))], tag="weights"),
                  Bad("range", lambda t: [(t[0][0], t[0][1], t[0][2], -t[0][3])], tag="negative_weights"),
                  Bad("range", lambda t: [(t[0][0], t[0][1] + 10, t[0][2], t[0][3])], tag="index_out_of_range")],
    }, required=["n_keypoints", "terms"], aliases={"terms": ["term 0"], "n_keypoints": ["keypoints"]}))
    for meth in ("cost", "cost_and_gradient"):
        add(E(f"GoalCost.{meth}", (lambda m: lambda env: (getattr(env.cost, m), dict(keypoints=env.kp6)))(meth), {
            "keypoints": array_bads(shape="last", nan="clean") + [Bad("shape", lambda a: a[:3], tag="rows")],
        }, required=["keypoints"]))
    add(E("GoalCost.cost_batch", lambda env: (env.cost.cost_batch, dict(sets=np.stack([env.kp6, env.kp6]))), {
        "sets": array_bads(empty="clean", nan="clean"),
    }, required=["sets"]))

    # Sim ---------------------------------------------------------------------------------------------
    add(E("Sim", lambda env: (d3fields.Sim, dict()), {
        "seed": [Bad("range", -1, tag="negative"), Bad("type", "abc", tag="str")],
        "objects": [Bad("type", 3, tag="int"), Bad("range", ["nope"], tag="unknown"), Bad("type", [3], tag="item_int"),
                    Bad("type", [("box", 0.0)], tag="short_tuple"), Bad("nan", [("box", NAN, 0.0, 0.0)], tag="x"),
                    Bad("range", [("box", 5.0, 5.0, 0.0)], tag="off_table"),
                    Bad("range", [("box", 0.0, 0.0, 0.0), ("box", 0.0, 0.0, 0.0)], tag="overlap"),
                    Bad("empty", [], "clean"), Bad("size", ["box"] * 10**4, tag="many")],
        "debris_count": int_bads(zero="clean") + size_bads(10**9),
        "pusher_radius_m": float_bads(negative="error", zero="error") + [Bad("range", 1.0, tag="too_big")],
        "pusher_width_m": float_bads(negative="error") + [Bad("range", 1.0, tag="too_big")],
        "gripper": [Bad("type", "abc", tag="str")],
    }, compare=False))
    add(E("Sim.add_camera", lambda env: (env.fresh_sim().add_camera, dict(name="extra", camera=env.sim_cam)), {
        "name": [Bad("type", 3, tag="int"), Bad("none", None)],
        "camera": obj_bads(),
    }, required=["name", "camera"], compare=False))
    add(E("Sim.top_down_camera", lambda env: (d3fields.Sim.top_down_camera, dict(width=32, height=24, focal_px=30.0)), {
        "width": int_bads(zero="error"),
        "focal_px": float_bads(negative="error", zero="error"),
        "target": array_bads(required=False),
        "height_m": float_bads(negative="error", zero="error"),
    }))
    add(E("Sim.render", lambda env: (env.fresh_sim().render, dict(camera=env.sim_cam, channels=4, grid_rows=3, grid_cols=4)), {
        "camera": obj_bads(),
        "channels": int_bads(zero="clean") + size_bads(10**6, 10**12),
        # None: the default 48 rows, more than this 24-row camera has.
        "grid_rows": [b for b in int_bads(zero="error") if b.cls != "none"] + [Bad("none", None, "clean")] + size_bads(10**6),
        "depth_noise_m": float_bads(negative="error"),
        "dropout": float_bads(negative="error") + [Bad("range", 1.5, tag="above_one")],
    }))
    add(E("Sim.render_big_camera", lambda env: (env.fresh_sim().render, dict(camera=d3fields.Camera(100.0, 100.0, 8.0, 8.0, 16, 16, np.eye(4)), channels=2, grid_rows=4, grid_cols=4)), {
        "camera": [Bad("size", lambda c: d3fields.Camera(100.0, 100.0, 8192.0, 8192.0, 16384, 16384, np.eye(4)), tag="16384sq")],
    }, aliases={"camera": ["width × height"]}))
    add(E("Sim.views", lambda env: (env.fresh_sim().views, dict(channels=2, grid_rows=2, grid_cols=2)), {
        "channels": size_bads(10**12),
        "depth_noise_m": float_bads(negative="error"),
        "dropout": [Bad("range", 1.5, tag="above_one"), Bad("nan", NAN)],
    }, compare=False))
    add(E("Sim.step", lambda env: (env.fresh_sim().step, dict(n=2)), {
        "n": int_bads(zero="clean") + [Bad("hang", 10**9, "clean", tag="1e9_steps")],
    }, compare=False))
    add(E("Sim.pose", lambda env: (env.fresh_sim().pose, dict(instance_id=1)), {
        "instance_id": [Bad("range", 99, tag="unknown"), Bad("range", 0, tag="table"), Bad("range", -1, tag="negative"), Bad("type", "abc", tag="str")],
    }, required=["instance_id"]))
    add(E("Sim.keypoints", lambda env: (env.fresh_sim().keypoints, dict(instance_id=1, points_in_object=np.zeros((2, 3)))), {
        "instance_id": [Bad("range", 99, tag="unknown")],
        "points_in_object": array_bads(nan="clean"),
    }, required=["instance_id", "points_in_object"]))
    add(E("Sim.push", lambda env: (env.fresh_sim().push, dict(start=np.array([0.0, -0.12]), end=np.array([0.0, -0.10]))), {
        "start": array_bads(),
        "end": array_bads() + [Bad("range", np.array([5.0, 5.0]), tag="unreachable")],
        "speed_m_s": float_bads(negative="error", zero="error") + [Bad("hang", 1e-6, "clean", tag="slow")],
        "height_m": float_bads(negative="error") + [Bad("range", 5.0, tag="too_high")],
    }, required=["start", "end"], compare=False, aliases={"end": ["unreachable"]}))
    add(E("Sim.pick_place", lambda env: (env.fresh_sim(gripper=True).pick_place, dict(grasp=np.array([5.0, 5.0, 0.05]), grasp_yaw_rad=0.0, place=np.array([0.1, 0.1, 0.05]), place_yaw_rad=0.0)), {
        "grasp": [Bad("nan", np.array([NAN, 0.0, 0.05])), Bad("shape", np.zeros(2), tag="last"), Bad("type", "abc", tag="str")],
        "grasp_yaw_rad": [Bad("nan", NAN), Bad("type", "abc", tag="str")],
        "place": [Bad("nan", np.array([NAN, 0.0, 0.05])), Bad("shape", np.zeros(2), tag="last")],
        "place_yaw_rad": [Bad("inf", INF)],
    }, compare=False, good="clean"))
    add(E("Sim.pick_place_rod", lambda env: (env.fresh_sim().pick_place, dict(grasp=np.array([5.0, 5.0, 0.05]), grasp_yaw_rad=0.0, place=np.array([0.1, 0.1, 0.05]), place_yaw_rad=0.0)), {
        "grasp": [Bad("range", lambda g: g, tag="no_gripper")],
    }, compare=False, good="clean", aliases={"grasp": ["gripper"]}))

    # files ------------------------------------------------------------------------------------------
    add(E("write_point_cloud_ply", lambda env: (d3fields.write_point_cloud_ply, dict(path=str(env.tmp / "p.ply"), points=env.points)), {
        "path": path_bads(tmp, reader=False),
        "points": array_bads(nan="clean"),  # PLY holds any float
        "colors": array_bads(required=False, integer=True) + [Bad("range", lambda _: np.full((len(ENV.points), 3), 300), tag="over_255")],
    }, required=["path", "points"]))
    add(E("Recorder", lambda env: (d3fields.Recorder, dict(path=str(env.tmp / "r.mcap"))), {
        "path": path_bads(tmp, reader=False),
    }, required=["path"], compare=False))

    def rec(env: Env) -> d3fields.Recorder:
        return d3fields.Recorder(env.tmp / "probe.mcap")

    add(E("Recorder.log_views", lambda env: (rec(env).log_views, dict(t_ns=1, views=[env.plane])), {
        "t_ns": int_bads(required=True),
        "views": [Bad("type", 3, tag="int"), Bad("type", [3], tag="item_int"), Bad("none", None), Bad("empty", [], "clean")],
    }, required=["t_ns", "views"], compare=False))
    add(E("Recorder.log_point_cloud", lambda env: (rec(env).log_point_cloud, dict(t_ns=1, points=env.points, colors=np.zeros((len(env.points), 3), np.uint8))), {
        "points": array_bads(),
        "colors": array_bads(integer=True, shape="first"),
    }, required=["t_ns", "points", "colors"], compare=False))
    add(E("Recorder.log_mesh", lambda env: (rec(env).log_mesh, dict(t_ns=1, id="m", vertices=np.zeros((3, 3), np.float32), faces=np.array([[0, 1, 2]]), colors=np.zeros((3, 3), np.uint8))), {
        "vertices": array_bads(),
        "faces": array_bads(integer=True) + [Bad("range", np.array([[0, 1, 7]]), tag="index_out_of_range")],
        "colors": array_bads(integer=True, shape="first"),
        "id": [Bad("type", 3, tag="int")],
    }, required=["t_ns", "id", "vertices", "faces", "colors"], compare=False))
    add(E("Recorder.log_link_frames", lambda env: (rec(env).log_link_frames, dict(t_ns=1, links=[("world", "a", np.eye(4))])), {
        "links": [Bad("type", 3, tag="int"), Bad("type", [("world", "a")], tag="short_tuple"),
                  Bad("nan", [("world", "a", np.full((4, 4), NAN))]), Bad("shape", [("world", "a", np.eye(3))], tag="3x3")],
    }, required=["t_ns", "links"], compare=False))
    add(E("Recorder.log_joint_states", lambda env: (rec(env).log_joint_states, dict(t_ns=1, names=["a", "b"], positions=np.zeros(2))), {
        "names": [Bad("type", 3, tag="int"), Bad("type", [1, 2], tag="ints")],
        "positions": array_bads(shape="first"),
    }, required=["t_ns", "names", "positions"], compare=False))
    add(E("Recorder.log_keypoints", lambda env: (rec(env).log_keypoints, dict(t_ns=1, points=env.points)), {
        "points": array_bads(),
        "radius_m": float_bads(negative="error"),
        "color": [Bad("range", (300, 0, 0), tag="over_255"), Bad("type", "red", tag="str"), Bad("shape", (1, 2), tag="two")],
    }, required=["t_ns", "points"], compare=False))
    add(E("Recorder.log_pushes", lambda env: (rec(env).log_pushes, dict(t_ns=1, pushes=np.zeros((2, 2, 3)))), {
        "pushes": array_bads(),
    }, required=["t_ns", "pushes"], compare=False))
    add(E("Replay", lambda env: (d3fields.Replay, dict(path=env.mcap)), {"path": path_bads(tmp)}, required=["path"], compare=False))
    add(E("Replay.load", lambda env: (env.replay.load, dict(t_ns=5)), {
        "t_ns": [Bad("range", 6, tag="absent"), Bad("range", -1, tag="negative"), Bad("type", "abc", tag="str")],  # "t = 6 ns"
        "features": callback_bads() + [Bad("size", lambda _: (lambda rgb: np.broadcast_to(np.float32(0), (10**4, 10**4, 10**4))), tag="huge_map")],
    }, required=["t_ns"], compare=False, aliases={"t_ns": ["t = "]}))
    add(E("Ros2Bag", lambda env: (d3fields.Ros2Bag, dict(path=env.mcap)), {
        "path": path_bads(tmp),
        "tolerance_s": [b for b in float_bads(negative="error") if b.cls != "none"],
        "world_frame": [Bad("type", 3, tag="int")],
    }, required=["path"], compare=False, good="clean"))
    add(E("ReferenceLayout", lambda env: (d3fields.ReferenceLayout, dict(root=env.layout_root)), {
        "root": [Bad("file", lambda _: str(ENV.tmp / "missing-root"), tag="missing"), Bad("file", lambda _: ENV.mcap, tag="file"),
                 Bad("file", lambda _: str(ENV.tmp), tag="no_camera_0"), Bad("type", 3, tag="int")],
    }, required=["root"], compare=False))

    def layout(env: Env) -> d3fields.ReferenceLayout:
        return d3fields.ReferenceLayout(env.layout_root)

    add(E("ReferenceLayout.camera", lambda env: (layout(env).camera, dict(i=0, width=16, height=12)), {
        "i": [Bad("range", 5, tag="out_of_range"), Bad("range", -1, tag="negative")],
        "width": int_bads(required=True, zero="error") + size_bads(10**12),
    }, required=["i", "width", "height"]))
    add(E("ReferenceLayout.load_frame", lambda env: (layout(env).load_frame, dict(t="0")), {
        "t": [Bad("file", "7", tag="absent"), Bad("type", 3, tag="int"), Bad("file", "../../escaped", tag="escape")],
        "features": callback_bads(),
        "num_instances": int_bads(zero="clean") + size_bads(10**9),
    }, required=["t"], compare=False))
    add(E("ReferenceLayout.load_frame.labels", lambda env: (layout(env).load_frame, dict(t="0", labels=lambda i, rgb: np.ones(rgb.shape[:2], np.int64), num_instances=2)), {
        "labels": callback_bads(),
    }, compare=False))
    add(E("load_reference_frame", lambda env: (d3fields.load_reference_frame, dict(root=env.layout_root, t="0")), {
        "root": [Bad("file", lambda _: str(ENV.tmp / "missing-root"), tag="missing")],
        "t": [Bad("file", "7", tag="absent")],
    }, required=["root", "t"], compare=False))
    add(E("color_features", lambda env: (d3fields.color_features, dict(rgb=np.zeros((12, 21, 3), np.uint8))), {
        "rgb": array_bads(integer=True) + [Bad("range", lambda a: np.asarray(a, np.int64) + 256, tag="above255")],
    }, required=["rgb"]))
    add(E("correspondence_pck", lambda env: (d3fields.correspondence_pck, dict(pairs=1)), {
        "pairs": int_bads(zero="error") + size_bads(10**12),
        "descriptors": [Bad("range", "dino", tag="unknown"), Bad("range", "-1", tag="negative"), Bad("type", 3, tag="int")],
        "features": callback_bads(),
        "seed": [Bad("range", -1, tag="negative"), Bad("type", "abc", tag="str")],
    }, compare=False))
    add(E("write_reference_frame", lambda env: (d3fields.write_reference_frame, dict(root=str(env.tmp / "w"), t="1", views=[env.plane])), {
        "root": [Bad("file", lambda _: ENV.mcap, tag="is_file"), Bad("type", 3, tag="int")],
        "t": [Bad("file", "../../escaped", tag="escape"), Bad("file", "a/b", tag="slash"), Bad("type", 3, tag="int")],
        "views": [Bad("type", 3, tag="int"), Bad("empty", [], "clean"), Bad("none", None)],
    }, required=["root", "t", "views"], compare=False))

    # dynamics / planning --------------------------------------------------------------------------------
    add(E("PushDynamics.load", lambda env: (d3fields.PushDynamics.load, dict()), {
        "path": path_bads(tmp, reader=True)[:-1] + [Bad("file", lambda _: ENV.checkpoint, tag="not_a_model")],
        "step_length_m": float_bads(negative="error", zero="error"),
        "max_substeps": int_bads(zero="error") + [Bad("size", 10**12, "clean", tag="1e12")],
        "pusher_height_m": float_bads(),
    }, compare=False))
    add(E("PushDynamics.apply", lambda env: (env.dynamics.apply, dict(keypoints=env.kp6, instance_ids=env.ids6, start=np.array([0.1, 0.0]), end=np.array([0.0, 0.0]))), {
        "keypoints": array_bads(shape="last", empty="clean") + [Bad("shape", lambda a: a[:3], tag="rows")],
        "instance_ids": array_bads(integer=True, shape="first"),
        "start": array_bads(),
        "end": array_bads(),
    }, required=["keypoints", "instance_ids", "start", "end"]))
    add(E("PushDynamics.substeps", lambda env: (env.dynamics.substeps, dict(start=np.array([0.1, 0.0]), end=np.array([0.0, 0.0]))), {
        "start": array_bads(),
        "end": array_bads(),
    }, required=["start", "end"]))
    add(E("PushPlanner", lambda env: (d3fields.PushPlanner, dict(dynamics=env.dynamics, cost=env.cost, instance_ids=env.ids6, samples=8)), {
        "dynamics": obj_bads(),
        "cost": obj_bads(),
        "instance_ids": array_bads(integer=True, shape="first"),
        "samples": int_bads(zero="error") + size_bads(10**7, 10**12),
        "horizon": int_bads(zero="error") + size_bads(10**9),
        "lambda_": float_bads(negative="error", zero="error"),
        "noise_std_m": float_bads(negative="error") + [Bad("shape", np.ones(3), tag="three"), Bad("nan", np.array([0.1, NAN, 0.1, 0.1]), tag="vector")],
        "noise_covariance": array_bads(required=False) + [Bad("range", -np.eye(4), tag="negative_definite")],
        "noise_mean": array_bads(required=False),
        # Without noise_support_points the bandwidth is unused (documented).
        "noise_bandwidth": float_bads(negative="clean", zero="clean", nan="clean"),
        "bounds": array_bads(required=False) + [Bad("range", np.array([[1.0] * 4, [-1.0] * 4]), tag="inverted")],
        "u_init": array_bads(required=False),
        "iterations": int_bads(zero="error") + [Bad("size", 10**12, "clean", tag="1e12")],  # no allocation; a command() would run long
        "chunk_size": int_bads(zero="error"),
        "running_weight": float_bads(negative="error"),
        "terminal_weight": float_bads(negative="error"),
        "noise_support_points": int_bads(zero="error"),
    }, required=["dynamics", "cost", "instance_ids"], compare=False))
    add(E("PushPlanner.kernel", lambda env: (d3fields.PushPlanner, dict(dynamics=env.dynamics, cost=env.cost, instance_ids=env.ids6, samples=8, horizon=3, noise_support_points=2)), {
        "noise_bandwidth": float_bads(negative="error", zero="error"),
        "noise_support_points": [Bad("range", 4, tag="above_horizon"), Bad("range", 1, tag="one")],
    }, compare=False))
    add(E("PushPlanner.command", lambda env: (env.fresh_planner().command, dict(keypoints=env.kp6)), {
        "keypoints": array_bads() + [Bad("shape", lambda a: a[:3], tag="rows")],
    }, required=["keypoints"]))
    add(E("PushPlanner.set_nominal", lambda env: (env.fresh_planner().set_nominal, dict(nominal=np.zeros((1, 4), np.float32))), {
        "nominal": array_bads() + [Bad("shape", np.zeros((3, 4), np.float32), tag="rows")],
    }, required=["nominal"]))

    # rearrangement / benchmark / push data --------------------------------------------------------------
    add(E("rearrange_task", lambda env: (d3fields.rearrange_task, dict()), {
        "task": str_bads(), "seed": [Bad("range", -1, tag="negative"), Bad("type", "abc", tag="str")],
    }))
    add(E("render_goals", lambda env: (d3fields.render_goals, dict()), {"task": [Bad("range", "nope", tag="unknown"), Bad("type", 3, tag="int")]}))
    # rearrange: only arguments checked before the loop runs (a good call takes minutes).
    add(E("rearrange", lambda env: (d3fields.rearrange, dict(push_budget=1)), {
        "task": [Bad("range", "nope", tag="unknown"), Bad("type", 3, tag="int")],
        "dynamics": [Bad("range", "nope", tag="unknown")],
        "samples": [Bad("range", 0, tag="zero"), Bad("range", -1, tag="negative"), *size_bads(10**12)],
        "iterations": [Bad("range", 0, tag="zero"), *size_bads(10**12)],
        "ids": [Bad("range", "nope", tag="unknown")],
        "goal_images": [Bad("type", 3, tag="int"), Bad("type", [3], tag="item_int")],
        "record": [Bad("file", lambda _: str(ENV.tmp / "no" / "such" / "r.mcap"), tag="missing_parent")],
    }, compare=False, good="skip"))
    # Controller and SimRobot ---------------------------------------------------------------------------
    add(E("Controller", lambda env: (d3fields.Controller, dict(goal_images=env.goal_images, classes=["t_block"])), {
        "goal_images": [Bad("type", 3, tag="int"), Bad("type", [3], tag="item_int"), Bad("empty", [], tag="none_given"),
                        Bad("none", None)],
        "classes": [Bad("type", 3, tag="int"), Bad("range", ["nope"], tag="unknown"), Bad("empty", [], tag="too_few"),
                    Bad("none", None)],
        "ids": [Bad("range", "nope", tag="unknown"), Bad("type", 3, tag="int")],
        "workspace": [Bad("range", ((0.0, 0.0, 0.0), (0.0, 1.0, 1.0)), tag="empty"),
                      Bad("nan", ((NAN, 0.0, 0.0), (1.0, 1.0, 1.0)), tag="x"),
                      Bad("range", ((0.0, 0.0, 0.5), (1.0, 1.0, 1.0)), tag="pusher_below"),
                      Bad("type", "abc", tag="str"), Bad("type", (1.0, 2.0), tag="short")],
        "dynamics": [Bad("range", "nope", tag="unknown")],
        "push_budget": [Bad("range", 0, tag="zero"), Bad("range", -1, tag="negative")],
        "samples": [Bad("range", 0, tag="zero"), Bad("range", -1, tag="negative")],
    }, required=["goal_images", "classes"], compare=False))
    add(E("Controller.act", lambda env: (env.fresh_controller().act, dict(views=env.robot_views)), {
        "views": [Bad("type", 3, tag="int"), Bad("type", ["abc"], tag="item_str"), Bad("empty", [], tag="no_cameras"),
                  Bad("none", None),
                  Bad("shape", lambda v: [{**v[0], "depth": v[0]["depth"][:-1]}] + v[1:], tag="depth_rows"),
                  Bad("nan", lambda v: [{**v[0], "features": _nan_at(v[0]["features"])}] + v[1:], tag="features"),
                  Bad("dtype", lambda v: [{**v[0], "labels": v[0]["labels"].astype(np.float32)}] + v[1:], tag="labels"),
                  Bad("type", lambda v: [{k: x for k, x in v[0].items() if k != "camera"}] + v[1:], tag="no_camera")],
        "last": [Bad("type", 3, tag="int"), Bad("range", {"decision": 0, "outcome": "executed"}, tag="never_made"),
                 Bad("range", {"decision": -1, "outcome": "executed"}, tag="negative")],
    }, required=["views"], compare=False, good="skip"))
    add(E("SimRobot", lambda env: (d3fields.SimRobot, dict(task="push_single", seed=0)), {
        "task": [Bad("range", "nope", tag="unknown"), Bad("type", 3, tag="int")],
        "seed": [Bad("range", -1, tag="negative"), Bad("type", "abc", tag="str")],
        "ids": [Bad("range", "nope", tag="unknown")],
    }, compare=False))
    add(E("SimRobot.execute", lambda env: (d3fields.SimRobot("push_single", 0).execute, dict(
            decision={"kind": "push", "id": 0, "start_m": (-0.3, -0.2), "end_m": (-0.28, -0.2), "height_m": 0.01})), {
        "decision": [Bad("type", 3, tag="int"), Bad("none", None), Bad("range", {"kind": "done"}, tag="done"),
                     Bad("range", {"kind": "push"}, tag="no_points"),
                     Bad("nan", {"kind": "push", "id": 0, "start_m": (NAN, 0.0), "end_m": (0.0, 0.0), "height_m": 0.01},
                         tag="start"),
                     Bad("nan", {"kind": "push", "id": 0, "start_m": (0.0, 0.0), "end_m": (0.0, 0.0), "height_m": NAN},
                         tag="height")],
    }, required=["decision"], compare=False, good="skip"))
    add(E("benchmark_units", lambda env: (d3fields.benchmark_units, dict(seeds=1)), {
        "tasks": [Bad("range", ["nope"], tag="unknown"), Bad("type", 3, tag="int"), Bad("empty", [], "clean")],
        "dynamics": [Bad("range", ["nope"], tag="unknown")],
        "seeds": int_bads(zero="clean") + [Bad("size", 10**12, tag="1e12")],
    }, aliases={"tasks": ["task"]}))
    add(E("benchmark_episode", lambda env: (d3fields.benchmark_episode, dict(task="push_single", seed=0, dynamics="gnn", push_budget=1)), {
        "task": [Bad("range", "nope", tag="unknown"), Bad("none", None)],
        "dynamics": [Bad("range", "nope", tag="unknown")],
        "samples": [Bad("range", 0, tag="zero")],
    }, required=["task", "seed", "dynamics"], compare=False, good="skip"))
    add(E("benchmark_report", lambda env: (d3fields.benchmark_report, dict(units=[], episodes=[])), {
        "units": [Bad("type", 3, tag="int"), Bad("type", [{"task": 3}], tag="bad_unit")],
        "episodes": [Bad("type", 3, tag="int"), Bad("type", [{"nope": 1}], tag="bad_episode")],
    }, required=["units", "episodes"]))
    add(E("rearrange_bench", lambda env: (d3fields.rearrange_bench, dict(tasks=["push_single"], seeds=1, push_budget=1)), {
        "tasks": [Bad("range", ["nope2"], tag="unknown")],
        "seeds": [Bad("range", -1, tag="negative")],
    }, compare=False, good="skip", aliases={"tasks": ["task"]}))
    add(E("push_data_shards", lambda env: (d3fields.push_data_shards, dict(sequences=4)), {
        "sequences": int_bads(required=True, zero="clean") + [Bad("size", 10**15, "clean", tag="1e15")],
        "categories": [Bad("range", ["nope"], tag="unknown"), Bad("empty", [], "error")],
        "shard_size": int_bads(zero="error"),
        "push_length_m": float_bads(negative="error", zero="error"),
    }, required=["sequences"]))
    add(E("generate_push_shard", lambda env: (d3fields.generate_push_shard, dict(categories=["box"], seed_base=0, count=0, push_length_m=0.1)), {
        "categories": [Bad("range", ["nope"], tag="unknown"), Bad("type", 3, tag="int")],
        "count": [Bad("range", -1, tag="negative"), Bad("size", 10**12, tag="1e12")],
        "push_length_m": float_bads(required=True, negative="error", zero="error"),
    }, required=["categories", "seed_base", "count", "push_length_m"], compare=False))
    add(E("defaults", lambda env: (d3fields.defaults, dict()), {}))
    add(E("reference_camera", lambda env: (d3fields.reference_camera, dict()), {}))
    add(E("rearrange_tasks", lambda env: (d3fields.rearrange_tasks, dict()), {}))
    return rows


# --------------------------------------------------------------------------- probes


@dataclass
class Probe:
    id: str
    entry: str
    cls: str
    arg: Optional[str]
    expect: str
    run: Callable[[Env], Any] = field(repr=False)


_GOOD: Dict[str, Any] = {}


def _good_result(env: Env, entry: Entry, arg: Optional[str] = None) -> Any:
    """The good call's result; for an optional argument the good call leaves
    out, the result with that argument's good value (DEFAULT_ARRAYS)."""
    fn, kw = entry.build(env)
    key = entry.name
    if arg is not None and arg not in kw and (entry.name, arg) in DEFAULT_ARRAYS:
        key = f"{entry.name}:{arg}"
        kw = dict(kw, **{arg: DEFAULT_ARRAYS[(entry.name, arg)](env)})
    if key not in _GOOD:
        _GOOD[key] = fn(**kw)
    return _GOOD[key]


def _replace(entry: Entry, arg: str, bad: Bad) -> Callable[[Env], Any]:
    def run(env: Env) -> Any:
        fn, kw = entry.build(env)
        good = kw.get(arg)
        if good is None:
            # Optional arguments not in the good call: derive from the default-like fixture.
            good = DEFAULT_ARRAYS.get((entry.name, arg), (lambda e: None))(env)
        value = bad.make(good)
        kw = dict(kw)
        kw[arg] = value
        return fn(**kw)

    return run


#: Good values of optional array arguments that the good call leaves out.
DEFAULT_ARRAYS: Dict[Tuple[str, str], Callable[[Env], Any]] = {
    ("View", "color"): lambda env: env.plane_parts["color"],
    ("Field.query", "indices"): lambda env: np.arange(3, dtype=np.int64),
    ("Field.backward", "grad_f"): lambda env: np.ones((len(env.points), 8), np.float32),
    ("Field.backward", "grad_p"): lambda env: np.ones((len(env.points), env.field.num_instances), np.float32),
    ("Field.mesh", "bounds"): lambda env: env.bounds,
    ("Pca.fit", "instances"): lambda env: np.ones(50, np.int64),
    ("Pca.colors", "instances"): lambda env: np.ones(50, np.int64),
    ("GoalImage", "labels"): lambda env: np.ones((60, 80), np.int64),
    ("Camera.look_at", "up"): lambda env: np.array([0.0, 0.0, 1.0]),
    ("Sim.top_down_camera", "target"): lambda env: np.zeros(3),
    ("write_point_cloud_ply", "colors"): lambda env: np.zeros((len(env.points), 3), np.uint8),
    ("PushPlanner", "noise_covariance"): lambda env: np.eye(4) * 0.01,
    ("PushPlanner", "noise_mean"): lambda env: np.zeros(4),
    ("PushPlanner", "bounds"): lambda env: np.array([[-0.5] * 4, [0.5] * 4]),
    ("PushPlanner", "u_init"): lambda env: np.zeros(4, np.float32),
    ("PushDynamics.load", "path"): lambda env: env.checkpoint,
}


def build_probes() -> List[Probe]:
    probes: List[Probe] = []
    for entry in build_table():
        if entry.good != "skip":
            probes.append(Probe(f"{entry.name}:good", entry.name, "good", None, entry.good, (lambda e: lambda env: _good_result(env, e))(entry)))
        for arg, bads in entry.args.items():
            seen: Dict[str, int] = {}
            for bad in bads:
                key = f"{bad.cls}-{bad.tag}" if bad.tag else bad.cls
                seen[key] = seen.get(key, 0) + 1
                if seen[key] > 1:
                    key = f"{key}{seen[key]}"
                probes.append(Probe(f"{entry.name}:{arg}:{key}", entry.name, bad.cls, arg, bad.expect, _replace(entry, arg, bad)))
        if entry.args or entry.required:
            probes.append(Probe(f"{entry.name}:*:kw", entry.name, "keyword", "not_an_argument", "error", _with_kw(entry)))
        for arg in entry.required:
            probes.append(Probe(f"{entry.name}:{arg}:missing", entry.name, "keyword", arg, "error", _without(entry, arg)))
    return probes


def _with_kw(entry: Entry) -> Callable[[Env], Any]:
    def run(env: Env) -> Any:
        fn, kw = entry.build(env)
        return fn(**kw, not_an_argument=1)

    return run


def _without(entry: Entry, arg: str) -> Callable[[Env], Any]:
    def run(env: Env) -> Any:
        fn, kw = entry.build(env)
        kw = {k: v for k, v in kw.items() if k != arg}
        return fn(**kw)

    return run


# --------------------------------------------------------------------------- judging


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if type(a).__module__.startswith("d3fields") or type(a).__name__ in {"Camera", "View", "Field", "Grid", "Keypoints", "Mesh", "Pca"}:
        # Objects without a repr of their own cannot be compared this way.
        return type(a) is type(b) and (" at 0x" in repr(a) or repr(a) == repr(b))
    return bool(a == b)


def _message(e: BaseException) -> str:
    notes = getattr(e, "__notes__", None) or []
    return " ".join([str(e), *map(str, notes)])


def judge(probe: Probe, env: Env) -> Dict[str, Any]:
    """Runs one probe: {"id", "outcome", "type", "message", "ok"}."""
    entry = ENTRIES[probe.entry]
    try:
        result = probe.run(env)
    except BaseException as e:  # noqa: BLE001 - every exception is judged
        if isinstance(e, (KeyboardInterrupt, SystemExit)):
            raise
        kind = type(e).__name__
        msg = _message(e)
        if probe.expect.startswith("raises:"):
            ok = kind == probe.expect.split(":", 1)[1]
            return dict(id=probe.id, outcome="propagated" if ok else "wrongtype", type=kind, message=msg[:400], ok=ok)
        if "PanicException" in kind or "please report" in msg or "internal error" in msg:
            outcome = "internal"
        elif isinstance(e, CLEAN_ERRORS) or (isinstance(e, OverflowError) and probe.cls in {"range", "size"}):
            names = [probe.arg] if probe.arg else []
            if probe.arg:
                names += entry.aliases.get(probe.arg, [])
            if probe.cls in {"empty", "shape"}:
                # A length that disagrees with another argument may be blamed on either.
                names += [*entry.args, *entry.required]
            named = any(n and (f"'{n}'" in msg or f"`{n}`" in msg or n in msg) for n in names) if names else True
            if probe.cls == "file" and not named:
                named = bool(re.search(r"(/|\\|\.\w+:)", msg))  # a path in the message
            outcome = "clean" if named else "unnamed"
        else:
            outcome = "wrongtype"
        ok = outcome == "clean" and probe.expect in {"error", "clean"}
        return dict(id=probe.id, outcome=outcome, type=kind, message=msg[:400], ok=ok)
    outcome = "ok"
    if probe.expect.startswith("raises:"):
        return dict(id=probe.id, outcome="ok", type="", message="expected the callback's exception", ok=False)
    ok = probe.expect in {"ok", "clean"}
    note = ""
    if ok and probe.cls in {"noncontig", "readonly", "list"} and entry.compare:
        try:
            same = _same(result, _good_result(env, entry, probe.arg))
        except Exception as e:  # noqa: BLE001
            same, note = False, f"compare failed: {e}"
        if not same:
            ok, outcome, note = False, "different", note or "result differs from the good call's"
    return dict(id=probe.id, outcome=outcome, type="", message=note, ok=ok)


import re  # noqa: E402  (used in judge)

ENV = Env()
PROBES = build_probes()
ENTRIES = {e.name: e for e in build_table()}


def main(argv: Sequence[str]) -> None:
    first, last = int(argv[0]), int(argv[1])
    for i in range(first, last):
        print(f"S {i}", flush=True)
        try:
            r = judge(PROBES[i], ENV)
        except BaseException as e:  # noqa: BLE001
            r = dict(id=PROBES[i].id, outcome="worker", type=type(e).__name__, message=traceback.format_exc()[-400:], ok=False)
        print("R " + json.dumps(r), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
