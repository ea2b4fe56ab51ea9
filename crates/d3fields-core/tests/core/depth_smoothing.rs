//! Noise-aware depth smoothing against the simulator's exact depth: far
//! readings get closer to the truth by about the window's √n, near ones do
//! not change, planes stay exact, depth edges stay sharp.

use d3fields_core::depth_smoothing::DepthSmoothing;
use d3fields_core::room::{DepthNoise, Room, RoomParams};

/// Median |depth − exact| over the pixels both have, in bands of exact depth.
fn errors_by_depth(depth: &[f32], exact: &[f32], bands: &[(f32, f32)]) -> Vec<(f64, usize)> {
    bands
        .iter()
        .map(|&(lo, hi)| {
            let mut e: Vec<f64> = depth
                .iter()
                .zip(exact)
                .filter(|&(&d, &x)| d > 0.0 && x >= lo && x < hi)
                .map(|(&d, &x)| f64::from((d - x).abs()))
                .collect();
            e.sort_by(f64::total_cmp);
            (e.get(e.len() / 2).copied().unwrap_or(f64::NAN), e.len())
        })
        .collect()
}

/// The long room's far frame, noisy and exact (same camera, same seed).
fn far_frame() -> (Vec<f32>, Vec<f32>, usize, usize) {
    let room = Room::new(&RoomParams { channels: 2, ..RoomParams::long() }).unwrap();
    let cam = room.far_camera(320, 240).unwrap();
    let noisy = room.views(std::slice::from_ref(&cam), &DepthNoise::default(), 5).unwrap();
    let exact = room.views(std::slice::from_ref(&cam), &DepthNoise::none(), 5).unwrap();
    (noisy[0].depth_m().to_vec(), exact[0].depth_m().to_vec(), 320, 240)
}

#[test]
fn far_readings_get_closer_to_the_truth_and_near_ones_do_not_change() {
    let (noisy, exact, w, h) = far_frame();
    let params = DepthSmoothing::default();
    let smooth = params.smooth(&noisy, w, h).unwrap();
    let bands = [(1.0, 3.0), (6.0, 8.0), (9.5, 11.0)];
    let before = errors_by_depth(&noisy, &exact, &bands);
    let after = errors_by_depth(&smooth, &exact, &bands);
    eprintln!("median |error| by depth band {bands:?}: raw {before:?}, smoothed {after:?}");
    for ((b, a), band) in before.iter().zip(&after).zip(&bands) {
        assert!(b.1 > 500 && a.1 == b.1, "band {band:?}: {} / {} pixels", b.1, a.1);
    }
    // σ ≤ 4 mm below 2.8 m: no window, every reading as it was.
    for (k, (&s, &x)) in smooth.iter().zip(&exact).enumerate() {
        if x > 0.0 && x < 2.5 && params.radius_px(f64::from(noisy[k])) == 0 {
            assert_eq!(s.to_bits(), noisy[k].to_bits(), "pixel {k} at {x} m changed");
        }
    }
    // 6–8 m: 5 × 5 to 9 × 9 windows, mostly the grazing floor and walls;
    // 9.5–11 m: 13 × 13, mostly the far wall (σ/13 ≈ 4 mm, a median of
    // about 0.67σ/13 ≈ 3 mm). At least 3× and 5× better.
    assert!(after[1].0 < before[1].0 / 3.0, "6–8 m: {} -> {}", before[1].0, after[1].0);
    assert!(after[2].0 < before[2].0 / 5.0 && after[2].0 < 0.006, "9.5–11 m: {} -> {}", before[2].0, after[2].0);
}

#[test]
fn planes_are_kept_exactly_even_where_the_gate_keeps_a_few_rows() {
    // The exact far frame: floor, walls and ceiling are planes, the floor
    // at grazing incidence (depth ~0.1 m per row at 10 m, beyond the gate
    // for most of the window's rows).
    let (_, exact, w, h) = far_frame();
    let smooth = DepthSmoothing::default().smooth(&exact, w, h).unwrap();
    let mut worst = 0.0f64;
    let mut refitted = 0;
    for (k, (&s, &x)) in smooth.iter().zip(&exact).enumerate() {
        let (col, row) = (k % w, k / w);
        // Pixels whose window meets a crease (two planes) or the image border are not one plane.
        let window = DepthSmoothing::default().radius_px(f64::from(x));
        let near_crease = (row.saturating_sub(window)..=(row + window).min(h - 1)).any(|r| {
            (col.saturating_sub(window)..=(col + window).min(w - 1)).any(|c| {
                let q = |i: usize, j: usize| 1.0 / f64::from(exact[i * w + j]);
                // Second differences of the inverse depth vanish on a plane.
                r > 0 && r + 1 < h && c > 0 && c + 1 < w && {
                    let d2u = q(r, c - 1) - 2.0 * q(r, c) + q(r, c + 1);
                    let d2v = q(r - 1, c) - 2.0 * q(r, c) + q(r + 1, c);
                    d2u.abs() > 1e-6 || d2v.abs() > 1e-6
                }
            })
        });
        if x > 0.0 && !near_crease && window > 0 {
            worst = worst.max(f64::from((s - x).abs()) / f64::from(x));
            refitted += 1;
        }
    }
    eprintln!("worst relative change on planes {worst:.2e} over {refitted} refitted pixels");
    assert!(refitted > 10_000, "{refitted}");
    assert!(worst < 1e-5, "{worst}");
}

#[test]
fn depth_edges_stay_sharp_and_holes_stay_holes() {
    // Left half a wall at 5 m, right half at 10 m, with alternating ±2σ
    // noise; a hole in the middle of the far half.
    let (w, h) = (40, 30);
    let s = DepthSmoothing::default();
    let depth: Vec<f32> = (0..w * h)
        .map(|k| {
            let (col, row) = (k % w, k / w);
            let z = if col < w / 2 { 5.0 } else { 10.0 };
            let sign = if (col + row) % 2 == 0 { 1.0 } else { -1.0 };
            if col == 30 && row == 15 { 0.0 } else { (z + sign * 2.0 * s.sigma_m(z)) as f32 }
        })
        .collect();
    let out = s.smooth(&depth, w, h).unwrap();
    assert_eq!(out[15 * w + 30], 0.0);
    for row in 0..h {
        for col in [w / 2 - 1, w / 2] {
            let z = if col < w / 2 { 5.0 } else { 10.0 };
            let got = f64::from(out[row * w + col]);
            // Each side keeps its own surface: within one raw σ of it, far from the other (5 m away).
            assert!((got - z).abs() < s.sigma_m(z), "row {row} col {col}: {got}");
        }
    }
}

#[test]
fn bad_parameters_and_sizes_are_errors_naming_them() {
    let depth = vec![1.0f32; 12];
    for (p, name) in [
        (DepthSmoothing { target_sigma_m: 0.0, ..Default::default() }, "target_sigma_m"),
        (DepthSmoothing { sigma_per_m2: -1.0, ..Default::default() }, "sigma_per_m2"),
        (DepthSmoothing { gate_k: f64::NAN, ..Default::default() }, "gate_k"),
        (DepthSmoothing { max_radius_px: 1000, ..Default::default() }, "max_radius_px"),
    ] {
        match p.smooth(&depth, 4, 3) {
            Err(d3fields_core::Error::InvalidValue { argument, .. }) => assert_eq!(argument, name),
            other => panic!("{name}: {other:?}"),
        }
    }
    assert!(matches!(
        DepthSmoothing::default().smooth(&depth, 5, 3),
        Err(d3fields_core::Error::Shape { argument: "depth", .. })
    ));
    assert!(DepthSmoothing::default().smooth(&[], 0, 0).unwrap().is_empty());
}
