//! A plane at a known depth seen by a fronto-parallel camera: d is known in
//! closed form in front of, behind and beyond μ of the surface.

use d3fields_core::{Camera, DescriptorMap, Field, FieldParams, InstanceMasks, Intrinsics, QueryOutputs, View};
use nalgebra::Matrix4;

fn plane_field(depth: f32) -> Field {
    let k = Intrinsics::new(100.0, 100.0, 31.5, 23.5, 64, 48).unwrap();
    let cam = Camera::new(k, Matrix4::identity()).unwrap();
    // Descriptors constant per cell: channel 0 = 1, channel 1 = cell column.
    let (h, w) = (4, 8);
    let desc = (0..h * w).flat_map(|k| [1.0, (k % w) as f32]).collect();
    let view = View::new(
        cam,
        vec![depth; 64 * 48],
        DescriptorMap::new(h, w, 2, desc).unwrap(),
        InstanceMasks::labels(vec![1; 64 * 48], 2).unwrap(),
    )
    .unwrap();
    Field::new(vec![view], FieldParams::default()).unwrap()
}

#[test]
fn plane_distance_in_front_behind_and_beyond_mu() {
    let field = plane_field(1.0);
    let mu = 0.02f32;
    let delta = 1e-6f32;
    // (z of the point, expected validity, expected d)
    let cases = [
        (0.5, true, mu),       // far in front: truncated to +μ
        (0.99, true, 0.01),    // in front within μ
        (1.0, true, 0.0),      // on the surface
        (1.015, true, -0.015), // behind within μ
        (1.019, true, -0.019),
        (1.021, false, mu), // deeper than μ behind: not visible → invalid
        (3.0, false, mu),
    ];
    for &(z, valid, d_true) in &cases {
        for &(x, y) in &[(0.0f32, 0.0f32), (0.1 * z, -0.05 * z)] {
            let g = field.geometry(&[[x, y, z]]).unwrap();
            assert_eq!(g.valid[0], valid, "z = {z}");
            let expect = if valid { d_true / (1.0 + delta) } else { mu };
            assert!((g.d[0] - expect).abs() < 2e-6, "z = {z}: d = {} expected {expect}", g.d[0]);
        }
    }
}

#[test]
fn weights_decay_beyond_mu_and_masks_follow_labels() {
    let field = plane_field(1.0);
    let mu = 0.02f64;
    let out = field.query(&[[0.0, 0.0, 0.95], [0.0, 0.0, 0.99]], None, QueryOutputs::default()).unwrap();
    let f = out.features.unwrap();
    let p = out.masks.unwrap();
    // Point 0: d = 0.05 > μ → w = exp((μ − 0.05)/μ).
    let w0 = ((mu - 0.05) / mu).exp() / (1.0 + 1e-6);
    assert!((f[0] as f64 - w0).abs() < 1e-6, "{} vs {w0}", f[0]);
    assert!((p[1] as f64 - w0).abs() < 1e-6 && p[0].abs() < 1e-7);
    // Point 1: |d| < μ → w = 1.
    assert!((f[2] as f64 - 1.0 / (1.0 + 1e-6)).abs() < 1e-6);
}

#[test]
fn points_outside_the_image_or_behind_the_camera_are_invalid() {
    let field = plane_field(1.0);
    // u = 100 x / z + 31.5 is outside [−0.5, 63.5) for x/z > 0.32.
    let g = field.geometry(&[[0.5, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]]).unwrap();
    assert_eq!(g.valid, vec![false, false, false]);
    assert!(g.d.iter().all(|&d| d == 0.02));
}

#[test]
fn descriptor_grid_centres_follow_the_tiling_convention() {
    // A 4 × 8 grid over 48 × 64 pixels: cell (i, j) centre at u = (j + 0.5)·8 − 0.5.
    let field = plane_field(1.0);
    let z = 1.0f32;
    for j in 0..8 {
        let u = (j as f32 + 0.5) * 8.0 - 0.5;
        let x = (u - 31.5) / 100.0 * z;
        let out = field.query(&[[x, 0.0, z]], None, QueryOutputs::default()).unwrap();
        let col = out.features.unwrap()[1] * (1.0 + 1e-6);
        assert!((col - j as f32).abs() < 1e-4, "cell {j}: sampled column {col}");
    }
    // Halfway between two centres the value is the mean; beyond the outermost centre it clamps.
    let x_mid = ((3.5 * 8.0 - 0.5 + 4.0) - 31.5) / 100.0;
    let out = field.query(&[[x_mid, 0.0, 1.0], [-0.3, 0.0, 1.0]], None, QueryOutputs::default()).unwrap();
    let f = out.features.unwrap();
    assert!((f[1] * (1.0 + 1e-6) - 3.5).abs() < 1e-4);
    assert!(f[3].abs() < 1e-6, "left of the first centre clamps to column 0");
}
