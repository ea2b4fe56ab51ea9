"""Projected fields from Python: `Field.project` equals projecting the wide
descriptors, `Field.mesh(features="pca" | Pca | matrix)` gives the projected
attributes and PCA colours without the wide pass, and the errors name the
argument."""

from __future__ import annotations

import numpy as np
import pytest

import d3fields
from conftest import GOLDEN, GOLDEN_BOUNDS
from d3fields.synthetic import Tabletop, corner_cameras


@pytest.fixture(scope="module")
def field() -> d3fields.Field:
    g = GOLDEN
    scene = Tabletop(g["channels"], g["seed"])
    cams = corner_cameras(g["width"], g["height"], g["f"], g["distance"], g["height_m"])
    return d3fields.Field([scene.render(c, g["grid_rows"], g["grid_cols"], True) for c in cams], delta=0.3)


def test_project_equals_projecting_the_fused_descriptor(field: d3fields.Field) -> None:
    rng = np.random.default_rng(0)
    p = rng.uniform(-1, 1, size=(4, field.channels)).astype(np.float32)
    narrow = field.project(p)
    assert narrow.channels == 4 and narrow.num_instances == field.num_instances
    pts = rng.uniform(GOLDEN_BOUNDS[0], GOLDEN_BOUNDS[1], size=(3000, 3)).astype(np.float32)
    wide = field.query(pts)
    proj = narrow.query(pts)
    np.testing.assert_array_equal(wide["d"], proj["d"])
    np.testing.assert_array_equal(wide["masks"], proj["masks"])
    expect = wide["features"].astype(np.float64) @ p.T.astype(np.float64)
    scale = np.abs(wide["features"]).astype(np.float64) @ np.abs(p.T).astype(np.float64) + 1e-6
    assert np.max(np.abs(proj["features"] - expect) / scale) < 2e-6
    assert np.count_nonzero(expect) > 1000


def test_mesh_pca_colours_without_the_wide_pass(field: d3fields.Field) -> None:
    mesh = field.mesh(GOLDEN_BOUNDS, 0.008, features="pca")
    assert mesh.features.shape == (mesh.num_vertices, 3)
    assert mesh.pca is not None and mesh.pca.channels == field.channels
    colors = mesh.pca_colors
    assert colors.shape == (mesh.num_vertices, 3) and colors.dtype == np.uint8
    # The projected features are U f of the wide mesh's descriptors.
    wide = field.mesh(GOLDEN_BOUNDS, 0.008)
    np.testing.assert_array_equal(wide.vertices, mesh.vertices)
    np.testing.assert_array_equal(wide.instances, mesh.instances)
    uf = wide.features.astype(np.float64) @ mesh.pca.components.T.astype(np.float64)
    np.testing.assert_allclose(mesh.features, uf, atol=1e-4)
    # The same basis handed back colours the mesh the same way, in either path.
    again = field.mesh(GOLDEN_BOUNDS, 0.008, features=mesh.pca)
    np.testing.assert_array_equal(again.pca_colors, colors)
    background = mesh.instances == 0
    assert np.all(colors[background] == 204) and not np.all(colors[~background] == 204)


def test_mesh_with_a_matrix_and_errors(field: d3fields.Field) -> None:
    p = np.eye(2, field.channels, dtype=np.float32)
    mesh = field.mesh(GOLDEN_BOUNDS, 0.008, features=p)
    assert mesh.features.shape == (mesh.num_vertices, 2) and mesh.pca is None
    with pytest.raises(ValueError, match="pca_colors"):
        _ = mesh.pca_colors
    with pytest.raises(ValueError, match="colors"):
        mesh.save_ply("/tmp/never.ply", colors="pca")
    with pytest.raises(ValueError, match="projection"):
        field.project(np.ones((2, field.channels + 1), dtype=np.float32))
    with pytest.raises(ValueError, match="projection"):
        field.project(np.full((2, field.channels), np.nan, dtype=np.float32))
    with pytest.raises(TypeError, match="projection"):
        field.project("pca")
    with pytest.raises(ValueError, match="features"):
        field.mesh(GOLDEN_BOUNDS, 0.008, features="wide")
    other = d3fields.Pca.fit(np.random.default_rng(1).normal(size=(50, 3)).astype(np.float32))
    with pytest.raises(ValueError, match="features"):
        field.mesh(GOLDEN_BOUNDS, 0.008, features=other)
