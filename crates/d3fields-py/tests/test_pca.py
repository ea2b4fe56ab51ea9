"""Pca: a known principal subspace recovered, projections and colours
consistent with mean/components/ranges, save/load round trip, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import d3fields


def known_rows(n: int = 2000, c: int = 16, seed: int = 0):
    rng = np.random.default_rng(seed)
    basis, _ = np.linalg.qr(rng.standard_normal((c, 3)))
    coeff = rng.standard_normal((n, 3)) * np.array([10.0, 5.0, 2.0])
    mean = rng.standard_normal(c)
    rows = mean + coeff @ basis.T + 0.01 * rng.standard_normal((n, c))
    return rows.astype(np.float32), basis.T, mean


def test_known_directions_recovered() -> None:
    rows, basis, mean = known_rows()
    pca = d3fields.Pca.fit(rows)
    assert pca.channels == 16
    comps = pca.components
    assert comps.shape == (3, 16) and comps.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(comps, axis=1), 1.0, atol=1e-5)
    # Each component is ± the true direction (distinct variances 100, 25, 4).
    for j in range(3):
        assert abs(float(comps[j] @ basis[j])) > 0.999
    np.testing.assert_allclose(pca.mean, rows.mean(axis=0), atol=1e-4)
    assert pca.ranges.shape == (3, 2)
    y = pca.project(rows)
    assert y.shape == (len(rows), 3) and y.dtype == np.float32
    np.testing.assert_allclose(y, (rows - pca.mean) @ comps.T, atol=1e-3)
    np.testing.assert_allclose(pca.ranges[:, 0], y.min(axis=0), atol=1e-3)
    np.testing.assert_allclose(pca.ranges[:, 1], y.max(axis=0), atol=1e-3)


def test_colors_and_foreground() -> None:
    rows, _, _ = known_rows(500)
    instances = np.arange(len(rows)) % 3
    pca = d3fields.Pca.fit(rows, instances, max_samples=200, seed=4)
    rgb = pca.colors(rows, instances)
    assert rgb.shape == (len(rows), 3) and rgb.dtype == np.uint8
    grey = rgb[instances == 0]
    assert (grey == grey[0]).all() and 200 <= int(grey[0, 0]) <= 206
    plain = pca.colors(rows)
    np.testing.assert_array_equal(plain[instances != 0], rgb[instances != 0])


def test_save_load_round_trip(tmp_path: Path) -> None:
    rows, _, _ = known_rows(300, 8)
    pca = d3fields.Pca.fit(rows)
    path = tmp_path / "basis.d3pca"
    pca.save(path)
    back = d3fields.Pca.load(path)
    for name in ("mean", "components", "ranges"):
        np.testing.assert_array_equal(getattr(back, name), getattr(pca, name))
    np.testing.assert_array_equal(back.colors(rows), pca.colors(rows))
    assert repr(back) == "Pca(channels=8)"


def test_errors(tmp_path: Path) -> None:
    rows, _, _ = known_rows(50, 4)
    with pytest.raises(ValueError, match=r"`features` has shape \(50,\)"):
        d3fields.Pca.fit(rows[:, 0])
    with pytest.raises(ValueError, match="features"):
        d3fields.Pca.fit(rows[:1])
    with pytest.raises(ValueError, match=r"`instances` has shape \(3,\)"):
        d3fields.Pca.fit(rows, np.zeros(3, dtype=np.uint16))
    with pytest.raises(TypeError, match="instances"):
        d3fields.Pca.fit(rows, np.zeros(50))
    pca = d3fields.Pca.fit(rows)
    with pytest.raises(ValueError, match=r"`features` has shape \(50, 3\), expected \(N, 4\)"):
        pca.project(rows[:, :3])
    with pytest.raises(TypeError, match="features"):
        pca.colors(np.array([["a"] * 4]))
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"not a pca file at all")
    with pytest.raises(ValueError, match="D3PCA"):
        d3fields.Pca.load(bad)
