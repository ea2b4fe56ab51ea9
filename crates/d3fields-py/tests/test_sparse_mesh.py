"""Field.mesh over blocks around the readings (the default) against the dense
grid, the data's bounds (`Field.bounds`, `Field.mesh()` without bounds), the
field's depth range (`min_depth_m`, `max_depth_m`), and their errors and
defaults."""

from __future__ import annotations

from typing import Tuple

import numpy as np
import pytest

import d3fields
from conftest import GOLDEN, GOLDEN_BOUNDS, plane_view
from d3fields.synthetic import Tabletop, corner_cameras

SIM_BOUNDS = np.array([[-0.3, -0.3, 0.0], [0.3, 0.3, 0.15]], dtype=np.float32)


def tabletop_field(**kw: object) -> d3fields.Field:
    g = GOLDEN
    scene = Tabletop(g["channels"], g["seed"])
    cams = corner_cameras(g["width"], g["height"], g["f"], g["distance"], g["height_m"])
    return d3fields.Field([scene.render(c, g["grid_rows"], g["grid_cols"], True) for c in cams], **kw)


@pytest.fixture(scope="module")
def sim_field() -> d3fields.Field:
    sim = d3fields.Sim(seed=3, objects=["box", "mug"])
    return d3fields.Field(sim.views(channels=8, grid_rows=24, grid_cols=32))


def vertex_order(vertices: np.ndarray) -> np.ndarray:
    """The permutation sorting the rows of `vertices` (x, then y, then z)."""
    return np.lexsort(vertices.T[::-1])


def canonical_triangles(mesh: d3fields.Mesh) -> Tuple[np.ndarray, np.ndarray]:
    """The sorted vertices, and the triangles as sorted-vertex indices, each
    rotated to start at its smallest index (orientation kept), rows sorted."""
    order = vertex_order(mesh.vertices)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    tri = rank[mesh.faces.astype(np.int64)]
    shift = np.argmin(tri, axis=1)
    rows = np.arange(len(tri))[:, None]
    tri = tri[rows, (shift[:, None] + np.arange(3)) % 3]
    return mesh.vertices[order], tri[np.lexsort(tri.T[::-1])]


def assert_same_surface(sparse: d3fields.Mesh, dense: d3fields.Mesh) -> None:
    assert sparse.num_faces == dense.num_faces and sparse.num_vertices == dense.num_vertices
    vs, ts = canonical_triangles(sparse)
    vd, td = canonical_triangles(dense)
    np.testing.assert_array_equal(vs, vd)
    np.testing.assert_array_equal(ts, td)
    # The same vertex attributes at the same vertices.
    s, d = vertex_order(sparse.vertices), vertex_order(dense.vertices)
    np.testing.assert_allclose(sparse.normals[s], dense.normals[d], atol=1e-6)
    np.testing.assert_allclose(sparse.features[s], dense.features[d], atol=1e-6)
    np.testing.assert_array_equal(sparse.instances[s], dense.instances[d])


# --- (a) sparse = dense ---------------------------------------------------------


@pytest.mark.parametrize("depth_interp", ["nearest", "bilinear"])
@pytest.mark.parametrize("iso", [0.0, 0.005])
def test_sparse_mesh_equals_dense_on_the_tabletop(depth_interp: str, iso: float) -> None:
    field = tabletop_field(depth_interp=depth_interp)
    sparse = field.mesh(GOLDEN_BOUNDS, 0.01, iso=iso)
    dense = field.mesh(GOLDEN_BOUNDS, 0.01, iso=iso, dense=True)
    assert sparse.num_faces > 500
    assert_same_surface(sparse, dense)
    assert sparse.blocks > 0 and dense.blocks == 0
    assert sparse.nodes_evaluated == sparse.blocks * 512
    assert dense.nodes_evaluated == len(d3fields.Grid(GOLDEN_BOUNDS, 0.01)) == 60 * 60 * 20
    np.testing.assert_array_equal(sparse.bounds, GOLDEN_BOUNDS)
    np.testing.assert_array_equal(dense.bounds, GOLDEN_BOUNDS)
    assert sparse.empty_reason is None and dense.empty_reason is None


def test_sparse_mesh_equals_dense_in_the_simulator(sim_field: d3fields.Field) -> None:
    sparse = sim_field.mesh(SIM_BOUNDS, 0.005)  # positional (bounds, step), as before
    dense = sim_field.mesh(SIM_BOUNDS, 0.005, dense=True)
    assert sparse.num_faces > 5000
    assert_same_surface(sparse, dense)
    assert sparse.nodes_evaluated < dense.nodes_evaluated


# --- (b) the data's bounds ------------------------------------------------------


def test_mesh_without_bounds_lies_in_the_data_bounds() -> None:
    field = tabletop_field()
    data = field.bounds()
    assert data.shape == (2, 3) and data.dtype == np.float32
    assert np.all(data[0] < data[1])
    # The default margin is μ: the box of the readings grows by 0.02 m a side
    # (and by at least 1 mm: margin 0 pads by 1 mm).
    tight = field.bounds(margin_m=0.01)
    np.testing.assert_allclose(data - tight, [[-0.01] * 3, [0.01] * 3], atol=1e-5)
    np.testing.assert_array_equal(field.bounds(margin_m=0.0), field.bounds(margin_m=0.001))
    step = 0.02
    mesh = field.mesh(step=step)
    assert mesh.num_faces > 1000 and mesh.empty_reason is None
    v = mesh.vertices
    assert np.all(v >= data[0]) and np.all(v < data[1]), (v.min(0), v.max(0), data)
    # The region meshed is the data's box grown by μ + one step.
    np.testing.assert_array_equal(mesh.bounds, field.bounds(margin_m=field.mu + float(np.float32(step))))
    # The readings reach far beyond the hand-picked golden bounds (the table plane).
    assert np.all(data[0][:2] < GOLDEN_BOUNDS[0][:2]) and np.all(data[1][:2] > GOLDEN_BOUNDS[1][:2])
    # Sparse and dense agree on the data's bounds too.
    assert_same_surface(mesh, field.mesh(step=step, dense=True))


def test_empty_mesh_says_why() -> None:
    field = tabletop_field()
    far = field.mesh([[5.0, 5.0, 5.0], [5.1, 5.1, 5.1]], 0.05)
    assert far.num_faces == 0 and far.vertices.shape == (0, 3)
    assert far.nodes_evaluated == 0 and far.blocks == 0
    assert far.empty_reason is not None and "no readings" in far.empty_reason
    dense = field.mesh([[5.0, 5.0, 5.0], [5.1, 5.1, 5.1]], 0.05, dense=True)
    assert dense.empty_reason is not None and dense.nodes_evaluated == len(d3fields.Grid(far.bounds, 0.05))


# --- (c) the depth range --------------------------------------------------------


def two_walls() -> Tuple[d3fields.View, np.ndarray, np.ndarray]:
    """A camera at the origin looking along +z: a near wall at 0.5 m in the
    left half of the image, a far one at 2 m in the right half; and a point on
    each wall (on the ray of a pixel well inside its half)."""
    h, w, f = 12, 16, 20.0
    cam = d3fields.Camera(f, f, (w - 1) / 2, (h - 1) / 2, w, h, np.eye(4))
    depth = np.where(np.arange(w) < w // 2, 0.5, 2.0).astype(np.float32)
    depth = np.ascontiguousarray(np.broadcast_to(depth, (h, w)))
    feats = np.ones((h // 2, w // 2, 2), np.float32)
    view = d3fields.View(cam, depth, feats, np.zeros((h, w), np.uint16), num_instances=1)

    def on_ray(u: int, v: int, z: float) -> np.ndarray:
        return np.array([[(u - (w - 1) / 2) / f * z, (v - (h - 1) / 2) / f * z, z]], np.float32)

    return view, on_ray(3, 6, 0.5), on_ray(12, 6, 2.0)


def test_max_depth_drops_far_readings() -> None:
    view, near, far = two_walls()
    for kw in ({}, {"max_depth_m": 2.5}):
        field = d3fields.Field([view], **kw)
        assert field.geometry(near)[1][0] and field.geometry(far)[1][0], kw
    capped = d3fields.Field([view], max_depth_m=1.0)
    assert (capped.min_depth_m, capped.max_depth_m) == (0.0, 1.0)
    assert capped.geometry(near)[1][0]
    assert not capped.geometry(far)[1][0]
    assert "max_depth_m=1" in repr(capped)
    # min_depth_m drops the near wall instead.
    floor = d3fields.Field([view], min_depth_m=1.0)
    assert not floor.geometry(near)[1][0] and floor.geometry(far)[1][0]
    # The data's bounds follow the field's depth range, or the one asked for.
    full, near_only = d3fields.Field([view]).bounds(margin_m=0.0), capped.bounds(margin_m=0.0)
    assert full[1][2] == pytest.approx(2.001, abs=1e-5) and near_only[1][2] == pytest.approx(0.501, abs=1e-5)
    np.testing.assert_array_equal(d3fields.Field([view]).bounds(max_depth_m=1.0, margin_m=0.0), near_only)
    np.testing.assert_array_equal(capped.bounds(max_depth_m=np.inf, margin_m=0.0), full)


def test_max_depth_caps_the_data_bounds_of_the_mesh() -> None:
    field = tabletop_field(max_depth_m=1.2)
    full = tabletop_field().bounds()
    capped = field.bounds()
    assert np.all(capped[0] >= full[0]) and np.all(capped[1] <= full[1])
    assert np.prod(capped[1] - capped[0]) < 0.5 * np.prod(full[1] - full[0])
    mesh = field.mesh(step=0.02)
    assert mesh.num_faces > 100
    np.testing.assert_array_equal(mesh.bounds, field.bounds(margin_m=field.mu + float(np.float32(0.02))))


# --- (d) errors -----------------------------------------------------------------


def test_bad_arguments_raise_value_error_naming_them() -> None:
    field = tabletop_field()
    b = GOLDEN_BOUNDS
    cases = [
        (lambda: field.mesh([[0.0, 0.0, 0.0], [0.0, 1.0, 1.0]], 0.01), r"`bounds`: axis 0"),
        (lambda: field.mesh([[0.0, 0.0, 0.0], [1.0, 1.0, -1.0]], 0.01, dense=True), r"`bounds`: axis 2"),
        (lambda: field.mesh([[0.0, 0.0, 0.0], [np.nan, 1.0, 1.0]], 0.01), r"`bounds`"),
        (lambda: field.mesh([[0.0, 0.0, 0.0], [np.inf, 1.0, 1.0]], 0.01), r"`bounds`"),
        (lambda: field.mesh([0.0, 0.0, 0.0], 0.01), r"`bounds` has shape \(3,\), expected \(2, 3\)"),
        (lambda: field.mesh(np.zeros((3, 2)), 0.01), r"`bounds` has shape \(3, 2\)"),
        (lambda: field.mesh(b, 0.0), r"`step`"),
        (lambda: field.mesh(b, -0.01, dense=True), r"`step`"),
        (lambda: field.mesh(step=-0.01), r"`step`"),
        (lambda: field.mesh(b, float("nan")), r"`step`"),
        (lambda: field.mesh([[-20.0] * 3, [20.0] * 3], 0.01, dense=True), r"`step`.*more than 268435456"),
        (lambda: field.mesh(b, 0.005, max_blocks=1), r"`max_blocks`: the surface needs \d+ blocks"),
        (lambda: field.mesh(b, 0.01, margin_steps=-1.0), r"`margin_steps`"),
        (lambda: d3fields.Field(field.views, max_depth_m=0.0), r"`max_depth_m`"),
        (lambda: d3fields.Field(field.views, min_depth_m=2.0, max_depth_m=1.0), r"`max_depth_m`"),
        (lambda: d3fields.Field(field.views, max_depth_m=float("nan")), r"`max_depth_m`"),
        (lambda: d3fields.Field(field.views, min_depth_m=-1.0), r"`max_depth_m`.*0 ≤ min_depth_m"),
        (lambda: field.bounds(max_depth_m=-1.0), r"`max_depth_m`"),
        (lambda: field.bounds(min_depth_m=3.0, max_depth_m=2.0), r"`max_depth_m`"),
        (lambda: field.bounds(margin_m=-0.1), r"`margin_m`"),
        (lambda: field.bounds(max_depth_m=0.01), r"`views`: no depth readings within \[0, 0.01\] m"),
    ]
    for call, pattern in cases:
        with pytest.raises(ValueError, match=pattern):
            call()
    with pytest.raises(TypeError, match="step"):
        field.mesh(b, "fine")  # type: ignore[arg-type]


# --- (e) defaults ---------------------------------------------------------------


def test_defaults_list_the_new_arguments() -> None:
    d = d3fields.defaults()
    assert d["Field"]["min_depth_m"] == 0.0 and d["Field"]["max_depth_m"] == float("inf")
    m = d["Field.mesh"]
    assert m["step"] == pytest.approx(0.004) and m["dense"] is False
    assert m["margin_steps"] == 2.0 and m["max_blocks"] == 1 << 20
    assert d["Field.bounds"] == {"margin_m": pytest.approx(0.02)}
    field = tabletop_field()
    assert (field.min_depth_m, field.max_depth_m) == (d["Field"]["min_depth_m"], d["Field"]["max_depth_m"])
    # The default step is the listed one: the first step of the lattice.
    mesh = field.mesh(GOLDEN_BOUNDS)
    assert mesh.num_faces > 0
    assert_same_surface(mesh, field.mesh(GOLDEN_BOUNDS, m["step"], dense=True))


def test_plane_view_bounds_are_the_wall() -> None:
    field = d3fields.Field([plane_view(1.0)])
    b = field.bounds(margin_m=0.0)
    # 16 × 12 pixels at f = 20 px: x in ±7.5/20 m, y in ±5.5/20 m at z = 1 m (+1 mm padding).
    np.testing.assert_allclose(b, [[-0.376, -0.276, 0.999], [0.376, 0.276, 1.001]], atol=1e-5)
