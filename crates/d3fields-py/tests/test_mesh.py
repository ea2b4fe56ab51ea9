"""Field.mesh and Mesh: Sim → views → Field → mesh → save_ply → parsed back by
a plain PLY parser; the binding's mesh equals the Rust core's mesh of the
golden tabletop (examples/golden.rs, bit for bit); attributes and errors."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np
import pytest

import d3fields
from conftest import GOLDEN_BOUNDS, GOLDEN_STEP

GOLDEN_DIR = Path(__file__).parent / "data" / "golden"
SIM_BOUNDS = np.array([[-0.3, -0.3, 0.0], [0.3, 0.3, 0.15]], dtype=np.float32)

PLY_TYPES = {"float": "f", "uchar": "B", "int": "i", "uint": "I"}


def read_ply(path: Path) -> Tuple[Dict[str, np.ndarray], np.ndarray]:
    """A plain binary little-endian PLY reader: vertex properties by name and
    the (F, 3) triangle indices."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    lines = data[:end].decode("ascii").splitlines()
    assert lines[0] == "ply" and lines[1] == "format binary_little_endian 1.0"
    elements: List[Tuple[str, int, List[Tuple[str, ...]]]] = []
    for line in lines[2:]:
        words = line.split()
        if words[0] == "element":
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property":
            elements[-1][2].append(tuple(words[1:]))
    (vname, nv, vprops), (fname, nf, fprops) = elements
    assert (vname, fname) == ("vertex", "face")
    assert fprops == [("list", "uchar", "int", "vertex_indices")]
    fmt = "<" + "".join(PLY_TYPES[p[0]] for p in vprops)
    size = struct.calcsize(fmt)
    rows = [struct.unpack_from(fmt, data, end + k * size) for k in range(nv)]
    vertex = {p[1]: np.array([r[j] for r in rows]) for j, p in enumerate(vprops)}
    offset = end + nv * size
    faces = []
    for _ in range(nf):
        (count,) = struct.unpack_from("<B", data, offset)
        assert count == 3
        faces.append(struct.unpack_from("<3i", data, offset + 1))
        offset += 1 + 12
    assert offset == len(data)
    return vertex, np.array(faces, dtype=np.int64).reshape(-1, 3)


@pytest.fixture(scope="module")
def sim_mesh() -> d3fields.Mesh:
    sim = d3fields.Sim(seed=3, objects=["box", "mug"])
    field = d3fields.Field(sim.views(channels=8, grid_rows=24, grid_cols=32))
    return field.mesh(SIM_BOUNDS, 0.01)


def test_sim_mesh_ply_round_trip(sim_mesh: d3fields.Mesh, tmp_path: Path) -> None:
    mesh = sim_mesh
    v, f = mesh.vertices, mesh.faces
    assert v.dtype == np.float32 and v.shape == (mesh.num_vertices, 3) and len(mesh) == len(v)
    assert f.dtype == np.uint32 and f.shape == (mesh.num_faces, 3)
    assert len(v) > 100 and len(f) > 100
    path = tmp_path / "mesh.ply"
    mesh.save_ply(path, colors="instances")
    vertex, faces = read_ply(path)
    assert len(vertex["x"]) == len(v) and len(faces) == len(f)
    assert faces.min() >= 0 and faces.max() < len(v)
    np.testing.assert_array_equal(np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1).astype(np.float32), v)
    np.testing.assert_array_equal(faces, f.astype(np.int64))
    np.testing.assert_array_equal(np.stack([vertex["nx"], vertex["ny"], vertex["nz"]], axis=1).astype(np.float32), mesh.normals)
    assert set(vertex) == {"x", "y", "z", "nx", "ny", "nz", "red", "green", "blue"}


def test_sim_mesh_attributes(sim_mesh: d3fields.Mesh) -> None:
    mesh = sim_mesh
    n = mesh.normals
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-4)
    assert mesh.features.shape == (len(n), 8)
    masks = mesh.masks
    assert masks.shape[0] == len(n) and masks.shape[1] >= 3
    np.testing.assert_array_equal(mesh.instances, np.argmax(masks, axis=1).astype(np.uint16))
    # Both objects (ids 1, 2) appear on the mesh.
    assert {1, 2} <= set(np.unique(mesh.instances).tolist())
    with pytest.raises(ValueError, match="colors"):
        mesh.colors


def test_save_ply_colour_options(sim_mesh: d3fields.Mesh, tmp_path: Path) -> None:
    mesh = sim_mesh
    rgb = np.zeros((mesh.num_vertices, 3), dtype=np.uint8)
    rgb[:, 1] = 200
    mesh.save_ply(tmp_path / "a.ply", colors=rgb)
    vertex, _ = read_ply(tmp_path / "a.ply")
    np.testing.assert_array_equal(vertex["green"], 200)
    mesh.save_ply(tmp_path / "b.ply", colors="pca")
    pca = d3fields.Pca.fit(mesh.features, mesh.instances)
    mesh.save_ply(tmp_path / "c.ply", colors="pca", pca=pca)
    vb, _ = read_ply(tmp_path / "b.ply")
    vc, _ = read_ply(tmp_path / "c.ply")
    expected = pca.colors(mesh.features, mesh.instances)
    for k, name in enumerate(("red", "green", "blue")):
        np.testing.assert_array_equal(vb[name], expected[:, k])
        np.testing.assert_array_equal(vc[name], expected[:, k])
    mesh.save_ply(tmp_path / "d.ply")
    vd, _ = read_ply(tmp_path / "d.ply")
    assert "red" not in vd


def test_save_ply_errors(sim_mesh: d3fields.Mesh, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="colors"):
        sim_mesh.save_ply(tmp_path / "x.ply", colors="rainbow")
    with pytest.raises(ValueError, match=r"`colors` has shape \(2, 3\)"):
        sim_mesh.save_ply(tmp_path / "x.ply", colors=np.zeros((2, 3), dtype=np.uint8))
    with pytest.raises(TypeError, match="colors"):
        sim_mesh.save_ply(tmp_path / "x.ply", colors=np.zeros((sim_mesh.num_vertices, 3)))
    with pytest.raises(TypeError, match="pca"):
        sim_mesh.save_ply(tmp_path / "x.ply", colors="instances", pca=d3fields.Pca.fit(sim_mesh.features))
    with pytest.raises(OSError):
        sim_mesh.save_ply(tmp_path / "missing" / "x.ply")


# --- the same mesh as Rust ---------------------------------------------------


def test_golden_mesh_bit_exact(tabletop_scalar) -> None:
    field, _ = tabletop_scalar
    # examples/golden.rs runs the dense extractor (vertices in layer order);
    # the sparse default has the same vertices in block order (test_sparse_mesh.py).
    mesh = field.mesh(GOLDEN_BOUNDS, GOLDEN_STEP, dense=True)
    for name, got in (
        ("vertices", mesh.vertices),
        ("faces", mesh.faces),
        ("normals", mesh.normals),
        ("features", mesh.features),
        ("instances", mesh.instances),
    ):
        expected = np.load(GOLDEN_DIR / f"mesh_{name}.npy")
        assert got.dtype == expected.dtype, name
        np.testing.assert_array_equal(got, expected, err_msg=name)
    assert mesh.num_faces > 50


def test_mesh_options_and_errors(tabletop) -> None:
    field, _ = tabletop
    a = field.mesh(GOLDEN_BOUNDS, GOLDEN_STEP, normals="analytic", features=False, masks=False, color=True)
    assert a.colors.shape == (a.num_vertices, 3)
    with pytest.raises(ValueError, match="features"):
        a.features
    with pytest.raises(ValueError, match="instances"):
        a.instances
    shifted = field.mesh(GOLDEN_BOUNDS, GOLDEN_STEP, iso=0.005)
    assert shifted.num_vertices > 0
    with pytest.raises(ValueError, match="normals"):
        field.mesh(GOLDEN_BOUNDS, GOLDEN_STEP, normals="sobel")
    with pytest.raises(ValueError, match=r"`bounds` has shape \(3,\)"):
        field.mesh([0.0, 0.0, 0.0], GOLDEN_STEP)
    with pytest.raises(ValueError, match="step"):
        field.mesh(GOLDEN_BOUNDS, -1.0)
    with pytest.raises(ValueError, match="iso"):
        field.mesh(GOLDEN_BOUNDS, GOLDEN_STEP, iso=float("nan"))
    empty = field.mesh([[5.0, 5.0, 5.0], [5.1, 5.1, 5.1]], 0.05)
    assert empty.vertices.shape == (0, 3) and empty.faces.shape == (0, 3)
    assert "Mesh(" in repr(a)
