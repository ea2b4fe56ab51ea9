//! `Field::backward` against central finite differences of the f64 reference.

use d3fields_core::{Cotangents, DepthInterp, SimdLevel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::scenes::{near_discontinuity, random_scene, to_f64, with_noise_truncation};

/// A point is smooth for FD if no view has a kink or jump within the FD
/// step's reach: pixel/cell boundaries, the clamp and weight kinks at |d| = μ,
/// the visibility threshold, and edge clamping of the grids.
fn smooth(field: &d3fields_core::Field, x: [f64; 3]) -> bool {
    use d3fields_core::field::reference::view_term;
    if near_discontinuity(field, x, 0.02, 2e-4) {
        return false;
    }
    let p = field.params();
    field.views().iter().all(|view| {
        let t = view_term(view, p, x);
        if !t.visible {
            return true;
        }
        // The kink of μ_i = max(μ, k·σ(z)) where the two meet.
        let noise_kink = p.noise_truncation.is_some_and(|n| (n.mu_at(0.0, t.r) - p.mu).abs() < 2e-4);
        let k = view.camera().intrinsics();
        let d = view.descriptors();
        let j = (t.uv[0] + 0.5) * d.cols() as f64 / k.width as f64 - 0.5;
        let i = (t.uv[1] + 0.5) * d.rows() as f64 / k.height as f64 - 0.5;
        let near_int = |c: f64| (c - c.round()).abs() < 0.02;
        !noise_kink
            && (t.d.abs() - t.mu).abs() > 2e-4
            && !near_int(j)
            && !near_int(i)
            && !near_int(t.uv[0])
            && !near_int(t.uv[1])
    })
}

fn check(seed: u64, interp: DepthInterp, level: SimdLevel) {
    check_with(seed, interp, level, false);
}

/// `check`, optionally with a noise truncation ([`with_noise_truncation`]),
/// where μ_i and so the clamp and the weights vary with the point's depth.
fn check_with(seed: u64, interp: DepthInterp, level: SimdLevel, noise: bool) {
    let scene = random_scene(seed, 24, interp, 3000);
    let mut field = scene.field.clone().with_simd(level);
    if noise {
        field = with_noise_truncation(&field);
    }
    let (c, m) = (field.channels(), field.instances());
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
    let pts: Vec<[f32; 3]> = scene
        .points
        .iter()
        .copied()
        .filter(|&p| {
            let r = &field.reference(&[to_f64(p)])[0];
            r.valid && smooth(&field, to_f64(p))
        })
        .take(150)
        .collect();
    assert!(pts.len() >= 100, "only {} smooth valid points", pts.len());
    let n = pts.len();
    let grad_d: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let grad_f: Vec<f32> = (0..n * c).map(|_| rng.random_range(-1.0..1.0)).collect();
    let grad_p: Vec<f32> = (0..n * m).map(|_| rng.random_range(-1.0..1.0)).collect();
    let g = field.backward(&pts, Cotangents { grad_d: &grad_d, grad_f: &grad_f, grad_p: &grad_p }).unwrap();
    let loss = |k: usize, x: [f64; 3]| -> f64 {
        let r = &field.reference(&[x])[0];
        grad_d[k] as f64 * r.d
            + r.features.iter().zip(&grad_f[k * c..(k + 1) * c]).map(|(a, &b)| a * b as f64).sum::<f64>()
            + r.masks.iter().zip(&grad_p[k * m..(k + 1) * m]).map(|(a, &b)| a * b as f64).sum::<f64>()
    };
    let h = 1e-6;
    let mut worst = 0.0f64;
    for (k, p) in pts.iter().enumerate() {
        let x = to_f64(*p);
        for a in 0..3 {
            let (mut xp, mut xm) = (x, x);
            xp[a] += h;
            xm[a] -= h;
            let fd = (loss(k, xp) - loss(k, xm)) / (2.0 * h);
            let an = g[k][a] as f64;
            let err = (an - fd).abs() / (1.0 + fd.abs());
            worst = worst.max(err);
            assert!(err < 2e-3, "seed {seed} {interp:?} {level:?} point {k} axis {a}: analytic {an} vs FD {fd}");
        }
    }
    // Points where some view's noise band is in force beyond its kinks: the
    // terms whose gradient goes through ∂μ_i/∂z.
    let through_mu = pts
        .iter()
        .filter(|p| {
            field.views().iter().any(|v| {
                let t = d3fields_core::field::reference::view_term(v, field.params(), to_f64(**p));
                t.visible && t.mu > field.params().mu && t.d.abs() > t.mu
            })
        })
        .count();
    if noise {
        assert!(through_mu >= 20, "only {through_mu} points exercise ∂μ_i/∂z");
    }
    eprintln!(
        "backward seed {seed} {interp:?} {level:?} noise {noise}: worst rel err {worst:.2e} over {n} points \
         ({through_mu} through ∂μ_i/∂z)"
    );
}

#[test]
fn backward_matches_finite_differences_nearest() {
    for level in [SimdLevel::Scalar, SimdLevel::Avx512] {
        check(1, DepthInterp::Nearest, level);
    }
}

#[test]
fn backward_matches_finite_differences_bilinear() {
    for level in [SimdLevel::Scalar, SimdLevel::Avx2] {
        check(2, DepthInterp::Bilinear, level);
    }
}

/// With μ_i = max(μ, k·σ(z)) the clamped d (= μ_i) and the weights
/// beyond μ_i depend on the depth through μ_i: their gradient is checked
/// too, at points where the noise band is the one in force.
#[test]
fn backward_matches_finite_differences_with_a_noise_truncation() {
    for (seed, interp, level) in
        [(1, DepthInterp::Nearest, SimdLevel::Scalar), (2, DepthInterp::Bilinear, SimdLevel::Avx512)]
    {
        check_with(seed, interp, level, true);
    }
}

#[test]
fn invalid_points_get_zero_gradient() {
    let scene = random_scene(3, 4, DepthInterp::Nearest, 10);
    let far = [[50.0f32, 50.0, 50.0]];
    let g = scene.field.backward(&far, Cotangents { grad_d: &[1.0], grad_f: &[1.0; 4], grad_p: &[] }).unwrap();
    assert_eq!(g, vec![[0.0; 3]]);
}
