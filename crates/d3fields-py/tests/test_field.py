"""Field: the binding's numbers against the Rust core (golden files written by
examples/golden.rs, bit for bit), against the float64 reference, and against a
closed-form plane; plus geometry/query/backward/grid consistency and
zero-copy outputs."""

from pathlib import Path

import numpy as np
import pytest

import d3fields
from conftest import GOLDEN_BOUNDS, GOLDEN_STEP, plane_view

GOLDEN_DIR = Path(__file__).parent / "data" / "golden"


def golden(name: str) -> np.ndarray:
    return np.load(GOLDEN_DIR / f"{name}.npy")


# --- the same numbers as Rust ------------------------------------------------


def test_golden_points_are_the_grid() -> None:
    grid = d3fields.Grid(GOLDEN_BOUNDS, GOLDEN_STEP)
    np.testing.assert_array_equal(grid.points(), golden("points"))


def test_golden_query_bit_exact(tabletop_scalar) -> None:
    field, _ = tabletop_scalar
    assert field.simd == "scalar"
    out = field.query(golden("points"), features=True, masks=True, color=True)
    for key in ("d", "valid", "features", "masks", "color"):
        np.testing.assert_array_equal(out[key], golden(key), err_msg=key)
        assert out[key].dtype == golden(key).dtype
    assert out["valid"].sum() > 100


def test_golden_backward_bit_exact(tabletop_scalar) -> None:
    field, _ = tabletop_scalar
    g = field.backward(golden("points"), golden("grad_d"), golden("grad_f"), golden("grad_p"))
    np.testing.assert_array_equal(g, golden("grad_x"))


def test_golden_float64_input_gives_the_same_bits(tabletop_scalar) -> None:
    """float64 points are converted to the same float32 the core sees."""
    field, _ = tabletop_scalar
    pts64 = golden("points").astype(np.float64)
    out = field.query(pts64.tolist(), color=True)
    np.testing.assert_array_equal(out["d"], golden("d"))
    np.testing.assert_array_equal(out["features"], golden("features"))


def test_best_simd_close_to_golden(tabletop) -> None:
    """The best SIMD level rounds differently from scalar (FMA), which can
    flip the nearest depth pixel at a depth edge: almost all points agree."""
    field, _ = tabletop
    out = field.query(golden("points"), color=True)
    close = (
        (out["valid"] == golden("valid"))
        & (np.abs(out["d"] - golden("d")) <= 1e-6)
        & np.all(np.abs(out["features"] - golden("features")) <= 1e-5, axis=1)
        & np.all(np.abs(out["masks"] - golden("masks")) <= 1e-5, axis=1)
    )
    assert close.mean() >= 0.995, f"only {close.mean():.4f} of points agree"


# --- against the float64 reference -------------------------------------------


def test_query_matches_reference(tabletop) -> None:
    """f32 fast path vs f64 reference. Points next to a depth discontinuity
    can flip the nearest pixel under f32 rounding, so a small fraction may
    differ; the rest must agree tightly."""
    field, _ = tabletop
    pts = np.random.default_rng(0).uniform([-0.35, -0.35, -0.05], [0.35, 0.35, 0.2], (3000, 3)).astype(np.float32)
    fast = field.query(pts, color=True)
    ref = field.reference(pts)
    assert ref["d"].dtype == np.float64 and ref["features"].shape == (3000, field.channels)
    close = (
        (fast["valid"] == ref["valid"])
        & (np.abs(fast["d"] - ref["d"]) <= 1e-6)
        & np.all(np.abs(fast["features"] - ref["features"]) <= 1e-5, axis=1)
        & np.all(np.abs(fast["masks"] - ref["masks"]) <= 1e-5, axis=1)
        & np.all(np.abs(fast["color"] - ref["color"]) <= 1e-5, axis=1)
    )
    assert close.mean() >= 0.99, f"only {close.mean():.3f} of points agree"
    assert ref["valid"].sum() > 500


# --- closed form: a fronto-parallel plane ------------------------------------


def plane_expected(z: np.ndarray, mu: float, delta: float, depth: float = 1.0):
    di = depth - z
    valid = di > -mu
    d = np.where(valid, np.clip(di, -mu, mu) / (delta + 1.0), mu)
    w = np.exp(np.minimum(mu - np.abs(di), 0.0) / mu)
    weight = np.where(valid, w / (delta + 1.0), 0.0)
    return d, valid, weight


@pytest.mark.parametrize("interp", ["nearest", "bilinear"])
def test_plane_closed_form(plane, interp) -> None:
    mu, delta = 0.02, 1e-6
    field = d3fields.Field([plane], mu=mu, delta=delta, depth_interp=interp)
    z = np.linspace(0.9, 1.1, 201)
    xy = np.stack([0.1 * z, -0.05 * z], axis=1)  # inside the image at every z
    pts = np.column_stack([xy, z]).astype(np.float32)
    out = field.query(pts)
    d, valid, weight = plane_expected(pts[:, 2].astype(np.float64), mu, delta)
    np.testing.assert_array_equal(out["valid"], valid)
    np.testing.assert_allclose(out["d"], d, atol=1e-6)
    np.testing.assert_allclose(out["features"], weight[:, None] * np.arange(1, 5), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(out["masks"][:, 0], 0.0, atol=0)
    np.testing.assert_allclose(out["masks"][:, 1], weight, rtol=1e-5, atol=1e-6)
    ref = field.reference(pts)
    np.testing.assert_allclose(ref["d"], d, atol=1e-7)
    np.testing.assert_allclose(ref["weight"], weight, atol=1e-7)


def test_plane_backward_closed_form(plane) -> None:
    mu, delta = 0.02, 0.0
    field = d3fields.Field([plane], mu=mu, delta=delta)
    z = np.array([0.95, 0.97, 0.99, 1.005, 1.015])
    pts = np.column_stack([0.05 * z, 0.02 * z, z]).astype(np.float32)
    n = len(z)
    # d = 1 − z inside the band, so ∂d/∂z = −1 there and 0 where clamped at +μ.
    g = field.backward(pts, grad_d=np.ones(n))
    inside = np.abs(1.0 - z) < mu
    np.testing.assert_allclose(g[:, 2], np.where(inside, -1.0, 0.0), atol=1e-5)
    np.testing.assert_allclose(g[:, :2], 0.0, atol=1e-5)
    # f = w·feat with w = exp((μ − (1 − z))/μ) in front of the band: ∂(g·f)/∂z = (g·feat)·w/μ.
    gf = np.ones((n, 4))
    g = field.backward(pts, grad_f=gf)
    di = 1.0 - pts[:, 2].astype(np.float64)
    w = np.exp(np.minimum(mu - np.abs(di), 0.0) / mu)
    expected = np.where(di > mu, 10.0 * w / mu, 0.0)
    np.testing.assert_allclose(g[:, 2], expected, rtol=1e-4, atol=1e-4)


def test_noise_truncation_closed_form() -> None:
    # A wall 10 m away: view truncation mu_i = max(mu, k * (s0 + s2 * z**2)) at the point's depth z.
    wall = plane_view(10.0)
    mu, (k, s0, s2) = 0.012, (2.0, 0.001, 0.0004)
    field = d3fields.Field([wall], mu=mu, delta=0.0, noise_truncation=(k, s0, s2))
    assert field.noise_truncation == (k, s0, s2)
    assert d3fields.Field([wall]).noise_truncation is None
    default_model = d3fields.Field([wall], noise_truncation=True).noise_truncation
    assert default_model is not None and default_model[0] > 0
    z = np.linspace(9.6, 10.3, 141)
    pts = np.column_stack([0.05 * z, 0.02 * z, z]).astype(np.float32)
    mu_i = np.maximum(mu, k * (s0 + s2 * z**2))
    di = 10.0 - z
    out = field.query(pts)
    np.testing.assert_array_equal(out["valid"], di > -mu_i)
    np.testing.assert_allclose(out["d"], np.where(di > -mu_i, np.clip(di, -mu_i, mu_i), mu), atol=2e-6)
    # Where the band is k·sigma, d reaches beyond mu, which a fixed mu cannot give.
    assert (np.abs(out["d"][out["valid"]]) > 2 * mu).sum() > 20
    # d = mu_i in front of the band: the gradient is d(mu_i)/dz = 2·k·s2·z there.
    front = np.array([9.7, 9.75])
    g = field.backward(np.column_stack([0 * front, 0 * front, front]).astype(np.float32), grad_d=np.ones(2))
    np.testing.assert_allclose(g[:, 2], 2 * k * s2 * front, rtol=1e-4)


@pytest.mark.parametrize(
    "value, error, words",
    [("yes", TypeError, "noise_truncation"), ((1.0, 2.0), TypeError, "noise_truncation"),
     ((-1.0, 0.0, 0.0), ValueError, "noise_truncation.k"), ((1.0, 0.0, float("nan")), ValueError, "sigma_per_m2")],
)
def test_noise_truncation_errors_name_it(plane, value, error, words) -> None:
    with pytest.raises(error, match=words):
        d3fields.Field([plane], noise_truncation=value)


def test_smooth_depth_fits_a_far_wall_and_keeps_near_readings() -> None:
    rng = np.random.default_rng(0)
    h, w = 24, 32
    far = 10.0 + 0.05 * rng.standard_normal((h, w))
    smoothed = d3fields.smooth_depth(far.astype(np.float32))
    assert smoothed.dtype == np.float32 and smoothed.shape == (h, w)
    inner = (slice(6, -6), slice(6, -6))
    # 13 x 13 windows: the noise falls by about 13.
    assert np.abs(smoothed[inner] - 10.0).std() < np.abs(far[inner] - 10.0).std() / 5
    near = np.full((h, w), 1.0, np.float32)
    near[3, 4] = 0.0
    np.testing.assert_array_equal(d3fields.smooth_depth(near), near)
    # A target above the noise changes nothing either.
    np.testing.assert_array_equal(d3fields.smooth_depth(far.astype(np.float32), target_sigma_m=1.0), far.astype(np.float32))


@pytest.mark.parametrize(
    "kwargs, error, words",
    [({"depth": np.zeros((2, 3, 4), np.float32)}, ValueError, "depth"),
     ({"depth": np.ones((4, 4), np.float32), "target_sigma_m": 0.0}, ValueError, "target_sigma_m"),
     ({"depth": np.ones((4, 4), np.float32), "max_radius_px": 1000}, ValueError, "max_radius_px")],
)
def test_smooth_depth_errors_name_the_argument(kwargs, error, words) -> None:
    with pytest.raises(error, match=words):
        d3fields.smooth_depth(**kwargs)


# --- consistency between calls -----------------------------------------------


def test_geometry_equals_query(tabletop) -> None:
    field, _ = tabletop
    pts = golden("points")
    d, valid = field.geometry(pts)
    out = field.query(pts, features=False, masks=False)
    assert set(out) == {"d", "valid"}
    np.testing.assert_array_equal(d, out["d"])
    np.testing.assert_array_equal(valid, out["valid"])
    assert d.dtype == np.float32 and valid.dtype == np.bool_


def test_query_indices(tabletop) -> None:
    field, _ = tabletop
    pts = golden("points")
    idx = np.array([5, 0, 17, 17, 300])
    a = field.query(pts, indices=idx, color=True)
    b = field.query(pts[idx], color=True)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert a["features"].shape == (5, field.channels)


def test_grid_volume(tabletop) -> None:
    field, _ = tabletop
    grid, d, valid = field.grid(GOLDEN_BOUNDS, GOLDEN_STEP)
    assert grid.dims == (24, 24, 8) and grid.shape == d.shape == valid.shape == (8, 24, 24)
    assert len(grid) == 24 * 24 * 8
    d2, v2 = field.geometry(grid.points())
    np.testing.assert_array_equal(d, d2.reshape(grid.shape))
    np.testing.assert_array_equal(valid, v2.reshape(grid.shape))
    np.testing.assert_allclose(grid.min, GOLDEN_BOUNDS[0])


def test_empty_points(tabletop) -> None:
    field, _ = tabletop
    out = field.query(np.zeros((0, 3)))
    assert out["d"].shape == (0,) and out["features"].shape == (0, field.channels)
    assert field.backward(np.zeros((0, 3))).shape == (0, 3)


def test_properties(tabletop) -> None:
    field, views = tabletop
    assert (field.num_views, field.channels, field.num_instances, field.has_color) == (4, 8, 4, True)
    assert (field.mu, field.delta, field.depth_interp) == (0.02, 1e-6, "nearest")
    assert field.simd in ("scalar", "avx2", "avx512")
    assert len(field.views) == 4 and "Field(" in repr(field)


def test_outputs_own_rust_buffers(tabletop) -> None:
    """Large outputs are numpy arrays over the Rust Vec (no copy)."""
    field, _ = tabletop
    out = field.query(golden("points"), color=True)
    for key, arr in out.items():
        assert not arr.flags.owndata and type(arr.base).__name__ == "PySliceContainer", key
        assert arr.flags.c_contiguous and arr.flags.writeable
    g = field.backward(golden("points"), grad_d=golden("grad_d"))
    assert type(g.base).__name__ == "PySliceContainer"


def test_f16_descriptors_close_to_f32(plane) -> None:
    half = d3fields.View(plane.camera, plane.depth, plane.features.astype(np.float16), plane.masks, num_instances=2)
    pts = np.array([[0.0, 0.0, 0.995]], dtype=np.float32)
    a = d3fields.Field([plane]).query(pts)["features"]
    b = d3fields.Field([half]).query(pts)["features"]
    np.testing.assert_allclose(a, b, rtol=1e-3)


def test_float32_points_are_not_copied(tabletop) -> None:
    """numpy reports its allocations to tracemalloc; Rust's do not. A
    C-contiguous float32 input is read in place (no numpy allocation), a
    float64 one is converted once (N · 12 bytes)."""
    import tracemalloc

    field, _ = tabletop
    n = 200_000
    pts32 = np.random.default_rng(9).uniform(-0.3, 0.3, (n, 3)).astype(np.float32)
    pts64 = pts32.astype(np.float64)

    def peak(points) -> int:
        tracemalloc.start()
        tracemalloc.reset_peak()
        field.geometry(points)
        _, top = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        return top

    assert peak(pts32) < 64 * 1024
    assert peak(pts64) >= n * 12
