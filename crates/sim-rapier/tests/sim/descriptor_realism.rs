use nalgebra::{Point3, Vector3};
use sim_rapier::{
    Category, DescriptorRealism, ObjectSpec, PckProtocol, RenderParams, Rendering, Scene, SceneSpec, SimError,
    centred_intrinsics, measure_pck, measure_pck_with, render_pair, rendered_descriptors, score_pair,
};

fn params_with(realism: DescriptorRealism) -> RenderParams {
    // 96 × 96 pixels, 32 × 32 cells of 3 × 3 pixels: each cell's 3 × 3
    // samples are its pixels, so the sample pattern is mirror-symmetric.
    RenderParams { grid_rows: 32, grid_cols: 32, descriptor_realism: realism, ..RenderParams::default() }
}

/// A box at the origin (yaw 0) seen from a camera on its left–right
/// symmetry plane `y = 0`: image column `x` mirrors to `W − 1 − x`.
fn box_on_its_symmetry_plane() -> (Scene, d3fields_core::Camera) {
    let scene = Scene::new(&SceneSpec::with_objects(5, vec![ObjectSpec::at(Category::Box, 0.0, 0.0, 0.0)])).unwrap();
    let k = centred_intrinsics(110.0, 96, 96).unwrap();
    let camera =
        d3fields_core::Camera::look_at(k, Point3::new(0.16, 0.0, 0.12), Point3::new(0.0, 0.0, 0.025), Vector3::z())
            .unwrap();
    (scene, camera)
}

/// The largest difference between the descriptors of mirrored cells that
/// lie wholly on the object, and how many such pairs there are.
fn mirror_asymmetry(r: &Rendering) -> (f32, usize) {
    let (cols, c) = (r.grid_cols, r.channels);
    let on_object =
        |i: usize, j: usize| (0..3).all(|a| (0..3).all(|b| r.labels[(3 * i + a) * r.width + 3 * j + b] == 1));
    let (mut worst, mut pairs) = (0.0f32, 0);
    for i in 0..r.grid_rows {
        for j in 0..cols / 2 {
            let m = cols - 1 - j;
            if !(on_object(i, j) && on_object(i, m)) {
                continue;
            }
            pairs += 1;
            let (a, b) = (&r.descriptors[(i * cols + j) * c..][..c], &r.descriptors[(i * cols + m) * c..][..c]);
            worst = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(worst, f32::max);
        }
    }
    (worst, pairs)
}

#[test]
fn a_half_symmetric_mix_makes_mirrored_points_indistinguishable() {
    let (scene, camera) = box_on_its_symmetry_plane();
    let mix = |s| DescriptorRealism { symmetry_mix: s, ..DescriptorRealism::exact() };
    let exact = scene.render(&camera, &params_with(mix(0.0))).unwrap();
    let half = scene.render(&camera, &params_with(mix(0.5))).unwrap();
    let partial = scene.render(&camera, &params_with(mix(0.3))).unwrap();
    let (exact_gap, pairs) = mirror_asymmetry(&exact);
    assert!(pairs >= 40, "only {pairs} mirrored cell pairs on the box");
    // The exact descriptors tell left from right; s = ½ makes f̃(u) = f̃(Mu);
    // s = 0.3 keeps a (smaller) difference.
    assert!(exact_gap > 0.05, "exact descriptors nearly symmetric already: {exact_gap}");
    // Settling leaves the box ~20 µm and ~3·10⁻⁵ rad off the plane, hence
    // not exactly zero (0.5 % of the exact gap was seen).
    let half_gap = mirror_asymmetry(&half).0;
    assert!(half_gap < 0.02 * exact_gap, "s = ½ left an asymmetry of {half_gap} (exact {exact_gap})");
    let partial_gap = mirror_asymmetry(&partial).0;
    assert!(partial_gap > 0.2 * exact_gap && partial_gap < 0.8 * exact_gap, "s = 0.3: {partial_gap} vs {exact_gap}");
}

#[test]
fn view_noise_changes_per_frame_and_instance_deviation_does_not() {
    let (mut scene, camera) = box_on_its_symmetry_plane();
    let warp = params_with(DescriptorRealism { instance_deviation: 0.3, ..DescriptorRealism::exact() });
    let view = params_with(DescriptorRealism { view_noise: 0.5, ..DescriptorRealism::exact() });
    let exact = scene.render(&camera, &params_with(DescriptorRealism::exact())).unwrap();
    let (warp_0, view_0) = (scene.render(&camera, &warp).unwrap(), scene.render(&camera, &view).unwrap());
    // Seeded: the same frame renders identically.
    assert_eq!(warp_0, scene.render(&camera, &warp).unwrap());
    assert_eq!(view_0, scene.render(&camera, &view).unwrap());
    scene.step_n(3).unwrap();
    let (warp_1, view_1) = (scene.render(&camera, &warp).unwrap(), scene.render(&camera, &view).unwrap());
    let max_diff = |a: &Rendering, b: &Rendering| {
        a.descriptors.iter().zip(&b.descriptors).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max)
    };
    assert!(max_diff(&warp_0, &exact) > 0.05, "the instance warp changed nothing");
    assert!(max_diff(&view_0, &exact) > 0.05, "the view noise changed nothing");
    // The box rests: the instance's warp is the same in the next frame, the view noise is not.
    assert!(max_diff(&warp_0, &warp_1) < 1e-3, "warp moved by {}", max_diff(&warp_0, &warp_1));
    assert!(max_diff(&view_0, &view_1) > 0.05, "view noise did not change between frames");
    // Another model seed draws another warp.
    let reseeded = params_with(DescriptorRealism { seed: 9, ..warp.descriptor_realism });
    assert!(max_diff(&warp_1, &scene.render(&camera, &reseeded).unwrap()) > 0.05);
}

#[test]
fn channel_noise_and_a_wide_footprint_leave_cells_that_saw_nothing_empty() {
    let (scene, camera) = box_on_its_symmetry_plane();
    let noisy =
        params_with(DescriptorRealism { channel_noise: 0.5, patch_footprint_cells: 2.0, ..DescriptorRealism::exact() });
    let r = scene.render(&camera, &noisy).unwrap();
    let exact = scene.render(&camera, &params_with(DescriptorRealism::exact())).unwrap();
    let c = r.channels;
    let (mut empty, mut changed) = (0, 0);
    for cell in 0..r.grid_rows * r.grid_cols {
        let (i, j) = (cell / r.grid_cols, cell % r.grid_cols);
        let d = &r.descriptors[cell * c..][..c];
        // A cell whose 2-cell-wide window (rows i−1..=i+1 here) saw no surface.
        let window_missed = (3 * i.saturating_sub(1)..(3 * (i + 2)).min(r.height))
            .all(|y| (3 * j.saturating_sub(1)..(3 * (j + 2)).min(r.width)).all(|x| r.depth_m[y * r.width + x] == 0.0));
        if window_missed {
            empty += 1;
            assert!(d.iter().all(|v| *v == 0.0), "cell {cell} saw nothing but has a descriptor");
        } else if d.iter().zip(&exact.descriptors[cell * c..][..c]).any(|(a, b)| (a - b).abs() > 1e-3) {
            changed += 1;
        }
    }
    assert!(empty > 20, "the view should look past the table's far edge ({empty} empty cells)");
    assert!(changed > 500, "only {changed} cells changed");
}

#[test]
fn bad_knobs_and_unknown_level_names_are_errors_that_name_them() {
    type SetKnob = fn(&mut DescriptorRealism, f64);
    let knobs: [(&str, SetKnob); 5] = [
        ("instance_deviation", |r, v| r.instance_deviation = v),
        ("symmetry_mix", |r, v| r.symmetry_mix = v),
        ("view_noise", |r, v| r.view_noise = v),
        ("patch_footprint_cells", |r, v| r.patch_footprint_cells = v),
        ("channel_noise", |r, v| r.channel_noise = v),
    ];
    let (scene, camera) = box_on_its_symmetry_plane();
    for (name, set) in knobs {
        for bad in [-0.1, f64::NAN, f64::INFINITY, 20.0] {
            let mut realism = DescriptorRealism::exact();
            set(&mut realism, bad);
            let err = realism.validate().unwrap_err();
            assert!(matches!(&err, SimError::InvalidArgument { argument, .. } if argument.ends_with(name)), "{err}");
            let render_err = scene.render(&camera, &params_with(realism)).unwrap_err();
            assert!(render_err.to_string().contains(name), "{render_err}");
        }
    }
    for bad in ["dinov2", "", "-1", "nan", "1e9"] {
        let err = DescriptorRealism::named(bad).unwrap_err().to_string();
        assert!(err.contains("exact") && err.contains("dinov2-like") && err.contains("harsh") || err.contains("level"));
    }
    let err = DescriptorRealism::named("dinov2").unwrap_err().to_string();
    assert!(err.contains("exact, dinov2-like, harsh"), "{err}");
    assert!(RenderParams::default().descriptor_realism.is_exact());
}

#[test]
fn the_protocol_scores_exact_descriptors_near_perfect() {
    // Exact descriptors of two instances agree at the same canonical point,
    // so the nearest neighbour is the right cell up to the cell size: a
    // check of the PCK machinery itself (projection, visibility, bbox).
    let protocol = PckProtocol { pairs_per_category: 2, ..PckProtocol::default() };
    let report = measure_pck(&protocol, &RenderParams::default()).unwrap();
    for c in &report.categories {
        assert!(c.counts.points > 100, "{:?}: only {} points", c.category, c.counts.points);
        let [p05, p10, _] = c.counts.pck_percent();
        assert!(p10 >= 95.0 && p05 >= 80.0, "{:?}: PCK@0.05 {p05:.1}, @0.1 {p10:.1}", c.category);
    }
}

/// The exact descriptors averaged over 4 × 4 cells (a 12 × 16 grid, as a
/// DINOv2 patch grid is coarser than the renderer's).
fn pooled(map: &d3fields_core::DescriptorMap, k: usize) -> d3fields_core::DescriptorMap {
    let (rows, cols, c) = (map.rows() / k, map.cols() / k, map.channels());
    let mut out = vec![0.0f32; rows * cols * c];
    for i in 0..rows * k {
        for j in 0..cols * k {
            for ch in 0..c {
                out[((i / k) * cols + j / k) * c + ch] += map.get(i, j, ch) / (k * k) as f32;
            }
        }
    }
    d3fields_core::DescriptorMap::new(rows, cols, c, out).unwrap()
}

#[test]
fn descriptors_on_a_coarser_grid_are_scored_at_their_own_cells() {
    // A model's map on its own, coarser grid is scored at its own cells:
    // the exact descriptors pooled 4 × 4 still match (PCK@0.15 high), but
    // predictions are cell centres 4× further apart, so PCK@0.05 drops.
    let protocol = PckProtocol { pairs_per_category: 2, ..PckProtocol::default() };
    let params = RenderParams::default();
    let fine = measure_pck(&protocol, &params).unwrap();
    assert_eq!(measure_pck_with(&protocol, &params, rendered_descriptors).unwrap(), fine);
    let coarse = measure_pck_with(&protocol, &params, |v| Ok(pooled(&rendered_descriptors(v)?, 4))).unwrap();
    let ([f05, _, _], [c05, _, c15]) = (fine.mean_pck_percent(), coarse.mean_pck_percent());
    assert!(c15 >= 80.0 && c05 < f05 - 10.0, "coarse {c05:.1} / {c15:.1} against fine {f05:.1}");
    for (f, c) in fine.categories.iter().zip(&coarse.categories) {
        assert!(c.counts.points * 8 < f.counts.points, "{:?}: a point per coarse cell", c.category);
    }
    // A grid finer than the image, or channels that differ, are errors.
    let pair = render_pair(&protocol, Category::Mug, 0, &params).unwrap();
    let src = rendered_descriptors(&pair.source).unwrap();
    let too_fine = d3fields_core::DescriptorMap::new(200, 10, 1, vec![1.0; 2000]).unwrap();
    assert!(matches!(score_pair(&pair, &too_fine, &src), Err(SimError::InvalidArgument { .. })));
    let one = d3fields_core::DescriptorMap::new(4, 4, 1, vec![1.0; 16]).unwrap();
    let err = score_pair(&pair, &src, &one).unwrap_err().to_string();
    assert!(err.contains("channels"), "{err}");
}

#[test]
fn dinov2_like_pck_at_0_1_stays_within_5_points_of_55() {
    // The level is calibrated by `examples/descriptor_pck.rs` on 48 pairs per
    // category (docs/descriptor_realism.md). Here: the first 6 of those pairs
    // per category (24 pairs, ~5 000 points; seconds in a debug build). The
    // per-pair PCK@0.1 spreads with a standard error of 2–6 points per
    // category at 6 pairs, so the mean over the four categories has a
    // standard error of about 2 points: an unchanged model lands within ±5
    // of 55 (measured 54.2), while a change that moves the calibrated
    // PCK@0.1 by 5 points or more (about 0.08 of a level) fails.
    let protocol = PckProtocol { pairs_per_category: 6, ..PckProtocol::default() };
    let params =
        RenderParams { descriptor_realism: DescriptorRealism::named("dinov2-like").unwrap(), ..Default::default() };
    let report = measure_pck(&protocol, &params).unwrap();
    let [p05, p10, p15] = report.mean_pck_percent();
    eprintln!("dinov2-like on 6 pairs per category: PCK@0.05/0.1/0.15 {p05:.1} / {p10:.1} / {p15:.1} %");
    assert!((p10 - 55.0).abs() <= 5.0, "dinov2-like PCK@0.1 {p10:.1} % (target 55 ± 5)");
    assert!(p05 < p10 && p10 < p15, "PCK must grow with the threshold: {p05:.1}, {p10:.1}, {p15:.1}");
}
