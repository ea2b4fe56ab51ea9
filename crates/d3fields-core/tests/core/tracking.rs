//! Keypoint sampling and tracking on the synthetic tabletop, against the
//! ground truth the scene knows (box motions).

use d3fields_core::keypoints::{KeypointParams, farthest_point_sampling, sample_keypoints};
use d3fields_core::synthetic::{Motion, RenderSpec, Tabletop, w1_cameras, w1_scene};
use d3fields_core::tracking::{Tracker, TrackerParams, TrackingMode};
use d3fields_core::{Camera, Field, FieldParams};
use nalgebra::Point3;

fn field_of(scene: &Tabletop, cams: &[Camera]) -> Field {
    let spec = RenderSpec { grid_rows: 24, grid_cols: 32, color: false };
    let views = cams.iter().map(|c| scene.render(c, &spec).unwrap()).collect();
    Field::new(views, FieldParams::default()).unwrap()
}

fn percentile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn keypoints_lie_on_the_instance_and_are_spread() {
    let scene = w1_scene(32, 3);
    let cams = w1_cameras(320, 240, 300.0).unwrap();
    let field = field_of(&scene, &cams);
    let b = scene.boxes[1];
    let bounds = (
        [b.min[0] as f32 - 0.03, b.min[1] as f32 - 0.03, b.min[2] as f32 - 0.02],
        [b.max[0] as f32 + 0.03, b.max[1] as f32 + 0.03, b.max[2] as f32 + 0.03],
    );
    let kp = sample_keypoints(&field, 2, bounds, &KeypointParams::default()).unwrap();
    assert_eq!(kp.points_in_world.len(), 100);
    assert_eq!(kp.descriptors.len(), 100 * 32);
    let g = field.geometry(&kp.points_in_world).unwrap();
    for (p, d) in kp.points_in_world.iter().zip(&g.d) {
        // |d| < 5 mm is a projective distance (along the optical axes), so the
        // Euclidean distance to box 2 may be somewhat larger; none is out on the table.
        assert!(d.abs() < 0.005, "keypoint {p:?} has d = {d}");
        let out: f32 =
            (0..3).map(|k| (b.min[k] as f32 - p[k]).max(p[k] - b.max[k] as f32).max(0.0).powi(2)).sum::<f32>().sqrt();
        assert!(out < 0.012, "keypoint {p:?} is {out} m outside box 2");
    }
    // Farthest-point sampling spreads them: the minimum pairwise distance is large.
    let min_pair = (0..100)
        .flat_map(|i| (0..i).map(move |j| (i, j)))
        .map(|(i, j)| {
            let (a, c) = (kp.points_in_world[i], kp.points_in_world[j]);
            (0..3).map(|k| (a[k] - c[k]).powi(2)).sum::<f32>().sqrt()
        })
        .fold(f32::INFINITY, f32::min);
    assert!(min_pair > 0.008, "closest pair {min_pair}");
    // Seeded: same seed, same keypoints; another seed, another first pick.
    let again = sample_keypoints(&field, 2, bounds, &KeypointParams::default()).unwrap();
    assert_eq!(again, kp);
    assert_ne!(
        farthest_point_sampling(&kp.points_in_world, 5, 1)[0],
        farthest_point_sampling(&kp.points_in_world, 5, 2)[0]
    );
}

fn track_box(params: TrackerParams, frames: usize) -> (f64, f64) {
    let mut scene = w1_scene(32, 5);
    let cams = w1_cameras(320, 240, 300.0).unwrap();
    let k = 1; // box index; instance label 2
    let b = scene.boxes[k];
    let bounds = (
        [b.min[0] as f32 - 0.03, b.min[1] as f32 - 0.03, b.min[2] as f32 - 0.02],
        [b.max[0] as f32 + 0.03, b.max[1] as f32 + 0.03, b.max[2] as f32 + 0.03],
    );
    let kp = sample_keypoints(&field_of(&scene, &cams), k + 1, bounds, &KeypointParams::default()).unwrap();
    let object_points: Vec<Point3<f64>> = kp
        .points_in_world
        .iter()
        .map(|p| scene.world_to_object(k, Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)))
        .collect();
    let mut tracker = Tracker::new(params);
    tracker.add(kp).unwrap();
    let mut errors = Vec::new();
    for t in 1..=frames {
        let s = t as f64 / frames as f64;
        scene.motions[k] = Motion { yaw: 20f64.to_radians() * s, translation: [0.06 * s, -0.03 * s, 0.0] };
        tracker.step(&field_of(&scene, &cams)).unwrap();
        errors = tracker.tracks()[0]
            .points_in_world
            .iter()
            .zip(&object_points)
            .map(|(p, o)| {
                let truth = scene.object_to_world(k, *o);
                ((p[0] as f64 - truth.x).powi(2) + (p[1] as f64 - truth.y).powi(2) + (p[2] as f64 - truth.z).powi(2))
                    .sqrt()
            })
            .collect();
    }
    (percentile(errors.clone(), 0.5), percentile(errors, 0.95))
}

#[test]
fn rigid_tracking_follows_a_moving_box() {
    let (median, p95) = track_box(TrackerParams::default(), 8);
    eprintln!("rigid tracking after 6 cm + 20°: median {:.2} mm, p95 {:.2} mm", median * 1e3, p95 * 1e3);
    assert!(median < 0.005 && p95 < 0.01, "median {median} p95 {p95}");
}

#[test]
fn non_rigid_tracking_follows_a_moving_box() {
    let mode = TrackingMode::NonRigid { rigidity_weight: 1e4, neighbours: 6, offset_lr: 0.001 };
    let (median, p95) = track_box(TrackerParams { mode, ..TrackerParams::default() }, 8);
    eprintln!("non-rigid tracking after 6 cm + 20°: median {:.2} mm, p95 {:.2} mm", median * 1e3, p95 * 1e3);
    assert!(median < 0.01 && p95 < 0.02, "median {median} p95 {p95}");
}

#[test]
fn farthest_point_sampling_never_repeats_an_index_even_for_coincident_or_nan_points() {
    // Three coincident points, two far ones, one NaN: all six are chosen once.
    let points = [[0.0; 3], [0.0; 3], [0.0; 3], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [f32::NAN, 0.0, 0.0]];
    for seed in 0..6 {
        let mut chosen = farthest_point_sampling(&points, 100, seed);
        assert_eq!(chosen.len(), points.len());
        // Unless drawn first, the NaN point comes last: it is farthest from nothing.
        if chosen[0] != 5 {
            assert_eq!(*chosen.last().unwrap(), 5, "seed {seed}: {chosen:?}");
        }
        chosen.sort_unstable();
        assert_eq!(chosen, vec![0, 1, 2, 3, 4, 5], "seed {seed}");
    }
}
