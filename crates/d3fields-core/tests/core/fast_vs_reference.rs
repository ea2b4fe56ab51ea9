//! The fast f32 path (every SIMD level) against the scalar f64 reference.

use d3fields_core::{DepthInterp, QueryOutputs, SimdLevel};

use super::scenes::{near_depth_edge, near_discontinuity, random_scene, to_f64, with_noise_truncation};

/// Relative error of d, normalised by μ; of f, p, colour, normalised by the
/// magnitude of the view values (≤ 1 here). f32 query points carry an
/// absolute precision proportional to their distance from the origin, so
/// beyond 1 m the scale grows with ‖x‖. With bilinear depth, points whose
/// depth neighbours straddle a depth edge (> 3 cm apart) are skipped: there
/// the depth varies by up to the edge height per pixel, and an f32 rounding
/// of the pixel coordinate moves it by more than the tolerance.
fn check(seed: u64, channels: usize, interp: DepthInterp, level: SimdLevel, f16: bool) -> usize {
    check_with(seed, channels, interp, level, f16, false)
}

/// `check`, optionally with the noise truncation of
/// [`with_noise_truncation`]; the d tolerance is relative to μ (its smallest value).
fn check_with(seed: u64, channels: usize, interp: DepthInterp, level: SimdLevel, f16: bool, noise: bool) -> usize {
    let scene = random_scene(seed, channels, interp, 4000);
    let mut field = scene.field.clone().with_simd(level);
    if noise {
        field = with_noise_truncation(&field);
    }
    if f16 {
        let views = field.views().iter().cloned().map(|v| v.with_f16_descriptors()).collect();
        field = d3fields_core::Field::new(views, *field.params()).unwrap().with_simd(level);
    }
    let mu = field.params().mu;
    let out = field.query(&scene.points, None, QueryOutputs { features: true, masks: true, color: true }).unwrap();
    let geometry = field.geometry(&scene.points).unwrap();
    assert_eq!(geometry.d, out.d);
    assert_eq!(geometry.valid, out.valid);
    let pts64: Vec<[f64; 3]> = scene.points.iter().map(|&p| to_f64(p)).collect();
    let reference = field.reference(&pts64);
    let (c, m) = (field.channels(), field.instances());
    let (features, masks, color) = (out.features.unwrap(), out.masks.unwrap(), out.color.unwrap());
    let mut checked = 0;
    let mut n_valid = 0;
    let (mut max_d, mut max_f) = (0.0f64, 0.0f64);
    // f16 storage rounds the stored values by up to 2^-11 relative.
    let tol_f = if f16 { 1e-3 } else { 1e-5 };
    for (n, r) in reference.iter().enumerate() {
        if near_discontinuity(&field, pts64[n], 1e-3, 1e-5)
            || (interp == DepthInterp::Bilinear && near_depth_edge(&field, pts64[n], 0.03))
        {
            continue;
        }
        let scale = pts64[n].iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0);
        checked += 1;
        assert_eq!(out.valid[n], r.valid, "seed {seed} point {n} {:?}: valid", scene.points[n]);
        n_valid += r.valid as usize;
        let ed = (out.d[n] as f64 - r.d).abs() / (mu * scale);
        max_d = max_d.max(ed);
        assert!(ed <= 1e-5, "seed {seed} {level:?} point {n}: d {} vs {} (rel {ed:.2e})", out.d[n], r.d);
        for k in 0..c {
            let e = (features[n * c + k] as f64 - r.features[k]).abs() / scale;
            max_f = max_f.max(e);
            assert!(
                e <= tol_f,
                "seed {seed} {level:?} point {n} channel {k}: {} vs {}",
                features[n * c + k],
                r.features[k]
            );
        }
        for k in 0..m {
            assert!((masks[n * m + k] as f64 - r.masks[k]).abs() <= 1e-5 * scale, "seed {seed} point {n} mask {k}");
        }
        let rc = r.color.unwrap();
        for k in 0..3 {
            assert!((color[n * 3 + k] as f64 - rc[k]).abs() <= 1e-5 * scale, "seed {seed} point {n} colour {k}");
        }
    }
    assert!(checked > if interp == DepthInterp::Bilinear { 2000 } else { 3800 }, "only {checked} points checked");
    assert!(n_valid > 500, "only {n_valid} valid points: the scene does not exercise the field");
    eprintln!(
        "seed {seed} C={channels} {interp:?} {level:?} f16={f16}: max rel err d {max_d:.2e}, f {max_f:.2e} over {checked} points"
    );
    n_valid
}

#[test]
fn nearest_depth_all_levels() {
    for seed in 0..4 {
        for level in [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512] {
            check(seed, 37, DepthInterp::Nearest, level, false);
        }
    }
}

#[test]
fn bilinear_depth_all_levels() {
    for seed in 10..13 {
        for level in [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512] {
            check(seed, 70, DepthInterp::Bilinear, level, false);
        }
    }
}

/// A truncation that grows with depth (μ_i = max(μ, 0.031·z²)): the SIMD
/// kernels' per-lane μ_i against the reference's, and d beyond μ where the
/// noise band holds (a fixed μ could not give it).
#[test]
fn noise_truncation_all_levels() {
    for seed in [0, 10] {
        let interp = if seed == 0 { DepthInterp::Nearest } else { DepthInterp::Bilinear };
        for level in [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512] {
            check_with(seed, 19, interp, level, false, true);
        }
        let field = with_noise_truncation(&random_scene(seed, 19, interp, 1).field);
        let scene = random_scene(seed, 19, interp, 4000);
        let mu = field.params().mu as f32;
        let g = field.geometry(&scene.points).unwrap();
        let beyond = g.d.iter().zip(&g.valid).filter(|&(&d, &v)| v && d.abs() > 1.05 * mu).count();
        assert!(beyond > 50, "seed {seed}: only {beyond} points with |d| beyond μ");
    }
}

#[test]
fn f16_descriptors() {
    for level in [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512] {
        check(21, 130, DepthInterp::Nearest, level, true);
    }
}

#[test]
fn query_indices_select_in_order() {
    let scene = random_scene(5, 8, DepthInterp::Nearest, 500);
    let all = scene.field.query(&scene.points, None, QueryOutputs::default()).unwrap();
    let idx = [499usize, 3, 3, 250];
    let some = scene.field.query(&scene.points, Some(&idx), QueryOutputs::default()).unwrap();
    let (fa, fs) = (all.features.unwrap(), some.features.unwrap());
    for (j, &i) in idx.iter().enumerate() {
        assert_eq!(some.d[j], all.d[i]);
        assert_eq!(&fs[j * 8..(j + 1) * 8], &fa[i * 8..(i + 1) * 8]);
    }
}

#[test]
fn f16_output_is_the_f32_output_rounded() {
    use half::f16;
    // Chunked output (more points than one task), masks and colour alongside.
    let scene = random_scene(8, 19, DepthInterp::Nearest, 1000);
    for level in [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512] {
        let field = scene.field.clone().with_simd(level);
        let (n, c, m) = (scene.points.len(), field.channels(), field.instances());
        let (mut f32s, mut masks, mut color) = (vec![0.0; n * c], vec![0.0; n * m], vec![0.0; n * 3]);
        field.describe_into(&scene.points, &mut f32s, &mut masks, &mut color).unwrap();
        let (mut f16s, mut masks16, mut color16) = (vec![f16::ZERO; n * c], vec![0.0; n * m], vec![0.0; n * 3]);
        field.describe_into_f16(&scene.points, &mut f16s, &mut masks16, &mut color16).unwrap();
        let rounded: Vec<f16> = f32s.iter().map(|&x| f16::from_f32(x)).collect();
        assert_eq!(f16s, rounded, "{level:?}");
        assert_eq!((masks16, color16), (masks, color), "{level:?}");
        assert!(f32s.iter().filter(|&&x| x != 0.0).count() > n, "{level:?}: the scene does not exercise the field");
    }
    let mut short = vec![f16::ZERO; 5];
    let e = scene.field.describe_into_f16(&scene.points, &mut short, &mut [], &mut []).unwrap_err().to_string();
    assert!(e.contains("features"), "{e}");
}
