//! The goal region's distance transform and cost.

use d3fields_core::goal_region::{GoalRegion, squared_distance_transform};
use d3fields_core::{Camera, Intrinsics};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn top_down(width: usize, height: usize) -> Camera {
    let k =
        Intrinsics::new(200.0, 200.0, (width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0, width, height).unwrap();
    Camera::look_at(k, Point3::new(0.0, 0.0, 1.0), Point3::new(0.0, 0.0, 0.0), Vector3::y()).unwrap()
}

/// The slow definition: the minimum over every region pixel.
fn brute_force(inside: &[bool], width: usize) -> Vec<f32> {
    let region: Vec<(i64, i64)> =
        inside.iter().enumerate().filter(|(_, b)| **b).map(|(i, _)| ((i % width) as i64, (i / width) as i64)).collect();
    (0..inside.len())
        .map(|i| {
            let (u, v) = ((i % width) as i64, (i / width) as i64);
            region.iter().map(|&(a, b)| ((u - a).pow(2) + (v - b).pow(2)) as f32).fold(f32::INFINITY, f32::min)
        })
        .collect()
}

#[test]
fn distance_transform_equals_the_brute_force_minimum() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for (width, height, density) in [(17, 11, 0.02), (40, 30, 0.005), (9, 23, 0.3), (31, 7, 0.0)] {
        let mut inside: Vec<bool> = (0..width * height).map(|_| rng.random_bool(density)).collect();
        if density == 0.0 {
            inside[3] = true; // one pixel
        }
        assert_eq!(squared_distance_transform(&inside, width, height), brute_force(&inside, width), "{width}×{height}");
    }
    assert!(squared_distance_transform(&[false; 6], 3, 2).iter().all(|d| d.is_infinite()));
}

#[test]
fn cost_of_points_on_a_ring_around_a_disc_is_the_squared_gap() {
    let cam = top_down(201, 201);
    // A disc of 0.1 m at 1 m from the camera with f = 200: 20 px radius.
    let region = GoalRegion::disc(cam, [0.0, 0.0], 0.1, 0.0).unwrap();
    let expected_area = std::f64::consts::PI * 20.0 * 20.0;
    assert!((region.area_px() as f64 - expected_area).abs() < 0.03 * expected_area, "area {}", region.area_px());
    let c = region.centroid_px();
    assert!((c[0] - 100.0).abs() < 0.1 && (c[1] - 100.0).abs() < 0.1, "centroid {c:?}");
    // Points at 0.2 m from the centre (40 px): 20 px outside the disc, in every direction.
    let ring: Vec<[f32; 3]> = (0..16)
        .map(|k| {
            let a = k as f32 * std::f32::consts::TAU / 16.0;
            [0.2 * a.cos(), 0.2 * a.sin(), 0.0]
        })
        .collect();
    let cost = region.cost(&ring).unwrap();
    assert!((cost.sqrt() - 20.0).abs() < 1.0, "rms distance {} px, expected 20", cost.sqrt());
    assert_eq!(region.fraction_inside(&ring), 0.0);
    // Inside: zero cost, all inside.
    let centre = [[0.0, 0.0, 0.0], [0.05, -0.03, 0.0]];
    assert_eq!(region.cost(&centre).unwrap(), 0.0);
    assert_eq!(region.fraction_inside(&centre), 1.0);
    // Half in, half out.
    let mixed = [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]];
    assert_eq!(region.fraction_inside(&mixed), 0.5);
    assert!((region.cost(&mixed).unwrap() - 0.5 * 20f32.powi(2)).abs() < 0.5 * 41.0);
}

#[test]
fn the_margin_erodes_the_region() {
    let cam = top_down(201, 201);
    let region = GoalRegion::disc(cam, [0.0, 0.0], 0.1, 0.0).unwrap(); // 20 px radius
    // The signed distance is minus the depth inside, plus the gap outside.
    assert!((region.signed_distance_at([100.0, 100.0]) + 20.0).abs() < 1.0);
    assert!((region.signed_distance_at([110.0, 100.0]) + 10.0).abs() < 1.0);
    assert!((region.signed_distance_at([130.0, 100.0]) - 10.0).abs() < 1.0);
    // With m = 25 px the centre costs (25 − 20)², a point 10 px outside (10 + 25)².
    let eroded = region.clone().with_margin_px(25.0).unwrap();
    let centre = eroded.cost(&[[0.0, 0.0, 0.0]]).unwrap();
    assert!((centre.sqrt() - 5.0).abs() < 1.0, "{centre}");
    let out = eroded.cost(&[[0.15, 0.0, 0.0]]).unwrap();
    assert!((out.sqrt() - 35.0).abs() < 1.0, "{out}");
    // m = 0 is the plain distance.
    assert!((region.cost(&[[0.15, 0.0, 0.0]]).unwrap().sqrt() - 10.0).abs() < 1.0);
    assert!(region.with_margin_px(-1.0).unwrap_err().to_string().contains("margin_px"));
}

#[test]
fn distance_grows_past_the_image_border() {
    let cam = top_down(101, 101);
    let region = GoalRegion::disc(cam, [0.0, 0.0], 0.05, 0.0).unwrap();
    let at_border = region.distance_at([100.0, 50.0]);
    let beyond = region.distance_at([130.0, 50.0]);
    assert!((beyond - at_border - 30.0).abs() < 1e-3, "{at_border} → {beyond}");
    // Behind the camera (off its axis): finite and large.
    let behind = region.cost(&[[0.05, 0.0, 2.0]]).unwrap();
    assert!(behind.is_finite() && behind > 1e4, "{behind}");
}

#[test]
fn bad_regions_and_points_are_errors_that_name_the_argument() {
    let cam = top_down(10, 8);
    let e = GoalRegion::new(cam.clone(), vec![true; 79]).unwrap_err().to_string();
    assert!(e.contains("inside") && e.contains("[8, 10]"), "{e}");
    let e = GoalRegion::new(cam.clone(), vec![false; 80]).unwrap_err().to_string();
    assert!(e.contains("inside") && e.contains("no pixel"), "{e}");
    assert!(GoalRegion::disc(cam.clone(), [0.0, 0.0], -1.0, 0.0).unwrap_err().to_string().contains("radius_m"));
    let region = GoalRegion::new(cam, vec![true; 80]).unwrap();
    assert!(region.cost(&[]).unwrap_err().to_string().contains("keypoints_in_world"));
    assert!(region.cost(&[[f32::NAN, 0.0, 0.0]]).unwrap_err().to_string().contains("point 0"));
}
