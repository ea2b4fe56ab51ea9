//! `Field::backward` against central finite differences of the f64 reference.

use d3fields_core::{Cotangents, DepthInterp, SimdLevel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::scenes::{near_discontinuity, random_scene, to_f64};

/// A point is smooth for FD if no view has a kink or jump within the FD
/// step's reach: pixel/cell boundaries, the clamp and weight kinks at |d| = μ,
/// the visibility threshold, and edge clamping of the grids.
fn smooth(field: &d3fields_core::Field, x: [f64; 3]) -> bool {
    use d3fields_core::field::reference::view_term;
    if near_discontinuity(field, x, 0.02, 2e-4) {
        return false;
    }
    let mu = field.params().mu;
    field.views().iter().all(|view| {
        let t = view_term(view, field.params(), x);
        if !t.visible {
            return true;
        }
        let k = view.camera().intrinsics();
        let d = view.descriptors();
        let j = (t.uv[0] + 0.5) * d.cols() as f64 / k.width as f64 - 0.5;
        let i = (t.uv[1] + 0.5) * d.rows() as f64 / k.height as f64 - 0.5;
        let near_int = |c: f64| (c - c.round()).abs() < 0.02;
        (t.d.abs() - mu).abs() > 2e-4 && !near_int(j) && !near_int(i) && !near_int(t.uv[0]) && !near_int(t.uv[1])
    })
}

fn check(seed: u64, interp: DepthInterp, level: SimdLevel) {
    let scene = random_scene(seed, 24, interp, 3000);
    let field = scene.field.clone().with_simd(level);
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
    eprintln!("backward seed {seed} {interp:?} {level:?}: worst rel err {worst:.2e} over {n} points");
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

#[test]
fn invalid_points_get_zero_gradient() {
    let scene = random_scene(3, 4, DepthInterp::Nearest, 10);
    let far = [[50.0f32, 50.0, 50.0]];
    let g = scene.field.backward(&far, Cotangents { grad_d: &[1.0], grad_f: &[1.0; 4], grad_p: &[] }).unwrap();
    assert_eq!(g, vec![[0.0; 3]]);
}
