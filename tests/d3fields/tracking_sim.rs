//! Tracking a shoe through a scripted 10 cm, 30° motion over 20 rendered
//! frames, against the simulator's ground truth.

use d3fields_core::keypoints::{KeypointParams, sample_keypoints};
use d3fields_core::tracking::{Tracker, TrackerParams};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use sim_rapier::{Category, ObjectSpec, Scene, SceneSpec};

use super::common::{field_of, median_p95, render_params, rig};

/// World-frame bounds around an object: its oriented box grown by `margin_m`.
pub fn object_bounds(scene: &Scene, id: u16, margin_m: f64) -> ([f32; 3], [f32; 3]) {
    let pose = scene.pose_in_world(id).unwrap();
    let h = scene.object(id).unwrap().bodies[0].geometry.half_extents_m;
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            for sz in [-1.0, 1.0] {
                let p = pose * Point3::new(sx * h.x, sy * h.y, sz * h.z);
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a] - margin_m);
                    hi[a] = hi[a].max(p[a] + margin_m);
                }
            }
        }
    }
    (lo.map(|v| v as f32), hi.map(|v| v as f32))
}

/// Per-frame (median, p95) keypoint errors, metres.
fn track_shoe(noise_sigma_m: f64) -> Vec<(f64, f64)> {
    let mut scene =
        Scene::new(&SceneSpec::with_objects(11, vec![ObjectSpec::at(Category::Shoe, -0.05, -0.03, 0.4)])).unwrap();
    let rig = rig();
    let id = 1;
    let field = field_of(&scene, &rig, &render_params(noise_sigma_m, 0));
    let kp =
        sample_keypoints(&field, id as usize, object_bounds(&scene, id, 0.03), &KeypointParams::default()).unwrap();
    let start = scene.pose_in_world(id).unwrap();
    let in_object: Vec<Point3<f64>> = kp
        .points_in_world
        .iter()
        .map(|p| start.inverse() * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .collect();
    let mut tracker = Tracker::new(TrackerParams::default());
    tracker.add(kp).unwrap();
    let frames = 20;
    let mut per_frame = Vec::new();
    for t in 1..=frames {
        let s = t as f64 / frames as f64;
        // 10 cm along +x and 30° about the vertical through the shoe's centre.
        let motion = Translation3::new(0.10 * s, 0.0, 0.0)
            * Translation3::from(start.translation.vector)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians() * s)
            * Translation3::from(-start.translation.vector);
        let target: Isometry3<f64> = Isometry3::from_parts(motion.translation, motion.rotation) * start;
        scene.set_pose_in_world(id, &target).unwrap();
        tracker.step(&field_of(&scene, &rig, &render_params(noise_sigma_m, t as u64))).unwrap();
        let truth = scene.keypoints_in_world(id, &in_object).unwrap();
        let errors = tracker.tracks()[0]
            .points_in_world
            .iter()
            .zip(&truth)
            .map(|(p, q)| {
                ((p[0] as f64 - q.x).powi(2) + (p[1] as f64 - q.y).powi(2) + (p[2] as f64 - q.z).powi(2)).sqrt()
            })
            .collect();
        per_frame.push(median_p95(errors));
    }
    let moved = scene.pose_in_world(id).unwrap().translation.vector - start.translation.vector;
    assert!(moved.norm() > 0.09, "the shoe moved only {:.3} m", moved.norm());
    per_frame
}

fn check(noise_sigma_m: f64) {
    let per_frame = track_shoe(noise_sigma_m);
    let worst_median = per_frame.iter().map(|e| e.0).fold(0.0, f64::max);
    let worst_p95 = per_frame.iter().map(|e| e.1).fold(0.0, f64::max);
    eprintln!(
        "shoe tracking (depth noise {:.0} mm): worst frame median {:.2} mm, worst frame p95 {:.2} mm; final {:.2} / {:.2} mm",
        noise_sigma_m * 1e3,
        worst_median * 1e3,
        worst_p95 * 1e3,
        per_frame[per_frame.len() - 1].0 * 1e3,
        per_frame[per_frame.len() - 1].1 * 1e3
    );
    assert!(worst_median <= 0.005, "median error reached {worst_median} m");
    assert!(worst_p95 <= 0.01, "p95 error reached {worst_p95} m");
}

#[test]
fn shoe_tracking_stays_within_5_mm_median_and_1_cm_p95() {
    check(0.0);
}

#[test]
fn shoe_tracking_with_2_mm_depth_noise() {
    check(0.002);
}
