//! Property tests: bounds that hold for any scene and any finite query point.

use d3fields_core::field::reference::{grid_corners, view_term};
use d3fields_core::{DepthInterp, QueryOutputs, SimdLevel};
use proptest::prelude::*;

use super::scenes::{Scene, random_scene, to_f64};

fn scene(seed: u64) -> &'static Scene {
    use std::sync::OnceLock;
    static SCENES: OnceLock<Vec<Scene>> = OnceLock::new();
    &SCENES.get_or_init(|| {
        (0..4)
            .map(|s| random_scene(s, 12, if s % 2 == 0 { DepthInterp::Nearest } else { DepthInterp::Bilinear }, 10))
            .collect()
    })[seed as usize % 4]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn d_is_truncated_and_f_is_a_weighted_mix_of_sampled_features(
        seed in 0u64..4,
        x in -0.7f32..0.7, y in -0.7f32..0.7, z in -0.4f32..0.6,
    ) {
        let s = scene(seed);
        let field = &s.field;
        let mu = field.params().mu as f32;
        let out = field.query(&[[x, y, z]], None, QueryOutputs { color: true, ..Default::default() }).unwrap();
        prop_assert!(out.d[0].abs() <= mu * (1.0 + 1e-6));
        let f = out.features.unwrap();
        let r = &field.reference(&[to_f64([x, y, z])])[0];
        prop_assert!(r.weight <= 1.0 + 1e-9);
        for (c, &fc) in f.iter().enumerate() {
            // Bounds over the corners actually sampled by the visible views.
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for view in field.views() {
                let t = view_term(view, field.params(), to_f64([x, y, z]));
                if !t.visible { continue; }
                let k = view.camera().intrinsics();
                let d = view.descriptors();
                for (i, j, _) in grid_corners(d.rows(), d.cols(), k.height, k.width, t.uv) {
                    let v = d.get(i, j, c) as f64;
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
            if !r.valid {
                prop_assert_eq!(fc, 0.0);
                continue;
            }
            let fc = fc as f64;
            prop_assert!(fc >= r.weight * lo.min(0.0) - 1e-5 && fc <= r.weight * hi.max(0.0) + 1e-5 || (fc >= lo.min(0.0) - 1e-5 && fc <= hi.max(0.0) + 1e-5 && fc / r.weight.max(1e-12) >= lo - 1e-4 && fc / r.weight.max(1e-12) <= hi + 1e-4),
                "channel {} = {} outside weight {} × [{}, {}]", c, fc, r.weight, lo, hi);
        }
        let p = out.masks.unwrap();
        prop_assert!(p.iter().all(|&v| (-1e-6..=1.0 + 1e-6).contains(&v)));
        prop_assert!(p.iter().sum::<f32>() <= 1.0 + 1e-5);
    }

    #[test]
    fn outputs_are_finite_for_any_finite_input(
        seed in 0u64..4,
        x in -1e6f32..1e6, y in -1e6f32..1e6, z in -1e6f32..1e6, scale in prop::sample::select(vec![1e-6f32, 1e-3, 1.0, 1e3]),
    ) {
        let s = scene(seed);
        let p = [[x * scale, y * scale, z * scale], [x, y, z]];
        for level in [SimdLevel::Scalar, SimdLevel::Avx512] {
            let field = s.field.clone().with_simd(level);
            let out = field.query(&p, None, QueryOutputs { color: true, ..Default::default() }).unwrap();
            prop_assert!(out.d.iter().all(|v| v.is_finite()));
            prop_assert!(out.features.unwrap().iter().all(|v| v.is_finite()));
            prop_assert!(out.masks.unwrap().iter().all(|v| v.is_finite()));
            prop_assert!(out.color.unwrap().iter().all(|v| v.is_finite()));
            let g = field.backward(&p, d3fields_core::Cotangents { grad_d: &[1.0, 1.0], grad_f: &[1.0; 2 * 12], grad_p: &[] }).unwrap();
            prop_assert!(g.iter().flatten().all(|v| v.is_finite()));
        }
    }
}

#[test]
fn threaded_geometry_equals_single_chunk() {
    // More points than one parallel chunk, compared with the scalar fallback point by point.
    let s = random_scene(7, 4, DepthInterp::Nearest, 40_000);
    let fast = s.field.geometry(&s.points).unwrap();
    let scalar = s.field.clone().with_simd(SimdLevel::Scalar).geometry(&s.points).unwrap();
    let differ = fast.valid.iter().zip(&scalar.valid).filter(|(a, b)| a != b).count();
    assert!(differ <= 4, "{differ} validity flips out of 40000 (only rounding ties may differ)");
    let close = fast.d.iter().zip(&scalar.d).filter(|(a, b)| (*a - *b).abs() < 1e-6).count();
    assert!(close >= 40_000 - 4);
}
