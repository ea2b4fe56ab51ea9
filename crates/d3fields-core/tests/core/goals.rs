//! Goal-image correspondence (Eq. 7) and the reference-camera cost (Eq. 8).

use d3fields_core::correspondence::{CorrespondenceParams, GoalImage, goal_correspondence};
use d3fields_core::goal_cost::{GoalCost, GoalTerm};
use d3fields_core::keypoints::{KeypointParams, sample_keypoints};
use d3fields_core::synthetic::{Motion, RenderSpec, w1_cameras, w1_scene};
use d3fields_core::{Camera, DescriptorMap, Field, FieldParams, InstanceMasks, Intrinsics};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn top_down_camera() -> Camera {
    let k = Intrinsics::new(300.0, 300.0, 159.5, 119.5, 320, 240).unwrap();
    Camera::look_at(k, Point3::new(0.0, 0.0, 0.6), Point3::new(0.0, 0.0, -0.15), Vector3::y()).unwrap()
}

#[test]
fn correspondence_finds_the_moved_instance_in_the_goal_image() {
    let mut scene = w1_scene(32, 9);
    let spec = RenderSpec { grid_rows: 24, grid_cols: 32, color: false };
    let cams = w1_cameras(320, 240, 300.0).unwrap();
    let field =
        Field::new(cams.iter().map(|c| scene.render(c, &spec).unwrap()).collect(), FieldParams::default()).unwrap();
    let k = 1;
    let b = scene.boxes[k];
    let bounds = (
        [b.min[0] as f32 - 0.03, b.min[1] as f32 - 0.03, b.min[2] as f32 - 0.02],
        [b.max[0] as f32 + 0.03, b.max[1] as f32 + 0.03, b.max[2] as f32 + 0.03],
    );
    let kp = sample_keypoints(&field, k + 1, bounds, &KeypointParams::default()).unwrap();
    let object: Vec<Point3<f64>> = kp
        .points_in_world
        .iter()
        .map(|p| scene.world_to_object(k, Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)))
        .collect();

    // The goal: the same box moved and turned, seen from above.
    scene.motions[k] = Motion { yaw: 30f64.to_radians(), translation: [-0.08, 0.05, 0.0] };
    let reference = top_down_camera();
    let goal_view = scene.render(&reference, &spec).unwrap();
    let InstanceMasks::Labels { labels, .. } = goal_view.masks() else { unreachable!() };
    let goal = GoalImage::new(goal_view.descriptors().clone(), 320, 240, Some(labels.clone())).unwrap();
    let corr =
        goal_correspondence(&goal, &kp.descriptors, &CorrespondenceParams { instance: Some(2), ..Default::default() })
            .unwrap();
    let mut errors: Vec<f32> = object
        .iter()
        .zip(&corr.points_px)
        .map(|(o, g)| {
            let (u, v, _) = reference.project(scene.object_to_world(k, *o));
            ((u as f32 - g[0]).powi(2) + (v as f32 - g[1]).powi(2)).sqrt()
        })
        .collect();
    errors.sort_by(|a, b| a.total_cmp(b));
    let median = errors[errors.len() / 2];
    let patch = goal.cell_width_px();
    eprintln!("goal correspondence: median error {median:.1} px = {:.2} patch widths", median / patch);
    assert!(median <= 1.5 * patch, "median {median} px > 1.5 patches ({patch} px)");
    assert!(corr.confidence.iter().all(|c| (0.0..=1.0).contains(c)));
    // Without the instance mask the search covers the whole image; a label nobody carries is an error.
    assert!(
        goal_correspondence(&goal, &kp.descriptors, &CorrespondenceParams { instance: Some(9), ..Default::default() })
            .is_err()
    );
    assert!(goal_correspondence(&goal, &kp.descriptors[..5], &CorrespondenceParams::default()).is_err());
}

#[test]
fn softmax_of_an_exact_match_is_the_cell_centre() {
    // One-hot descriptors: keypoint j matches exactly cell j and nothing else.
    let (h, w) = (3, 4);
    let c = h * w;
    let data: Vec<f32> = (0..h * w).flat_map(|k| (0..c).map(move |ch| if ch == k { 1.0 } else { 0.0 })).collect();
    let goal = GoalImage::new(DescriptorMap::new(h, w, c, data.clone()).unwrap(), 40, 30, None).unwrap();
    let corr = goal_correspondence(&goal, &data, &CorrespondenceParams { scale: 50.0, instance: None }).unwrap();
    for k in 0..h * w {
        let centre = goal.cell_center_px(k / w, k % w);
        assert!((corr.points_px[k][0] - centre[0]).abs() < 1e-3 && (corr.points_px[k][1] - centre[1]).abs() < 1e-3);
        assert!(corr.confidence[k] > 0.99 && corr.spread_px[k] < 0.1);
    }
}

fn random_cost(seed: u64) -> (GoalCost, Vec<[f32; 3]>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = 12;
    let points: Vec<[f32; 3]> = (0..n)
        .map(|_| [rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2), rng.random_range(-0.15..0.0)])
        .collect();
    let terms = (0..2)
        .map(|t| {
            let idx: Vec<usize> = (0..n).filter(|i| i % 2 == t || i % 3 == 0).collect();
            GoalTerm {
                camera: if t == 0 { top_down_camera() } else { w1_cameras(320, 240, 300.0).unwrap().remove(1) },
                goal_px: idx.iter().map(|_| [rng.random_range(0.0..320.0), rng.random_range(0.0..240.0)]).collect(),
                weights: idx.iter().map(|_| rng.random_range(0.1..1.0)).collect(),
                keypoint_indices: idx,
            }
        })
        .collect();
    (GoalCost::new(n, terms).unwrap(), points)
}

#[test]
fn cost_gradient_matches_finite_differences_and_batches_agree() {
    let (cost, points) = random_cost(4);
    let mut grad = vec![[0.0; 3]; points.len()];
    let c0 = cost.cost_and_gradient(&points, &mut grad).unwrap();
    assert!(c0 > 0.0);
    for j in 0..points.len() {
        for a in 0..3 {
            let h = 2e-3f32;
            let (mut p, mut m) = (points.clone(), points.clone());
            p[j][a] += h;
            m[j][a] -= h;
            let fd = (cost.cost(&p).unwrap() as f64 - cost.cost(&m).unwrap() as f64) / (2.0 * h as f64);
            let rel = (grad[j][a] as f64 - fd).abs() / (1.0 + fd.abs());
            assert!(rel < 2e-2, "point {j} axis {a}: analytic {} fd {fd}", grad[j][a]);
        }
    }
    // A batch of shifted copies equals the costs one by one.
    let sets: Vec<[f32; 3]> =
        (0..5).flat_map(|b| points.iter().map(move |p| [p[0] + 0.01 * b as f32, p[1], p[2]])).collect();
    let mut batch = vec![0.0; 5];
    cost.cost_batch(&sets, &mut batch).unwrap();
    for b in 0..5 {
        assert_eq!(batch[b], cost.cost(&sets[b * 12..(b + 1) * 12]).unwrap());
    }
    assert!(cost.cost_batch(&sets[1..], &mut batch).is_err());
    assert!(cost.cost(&points[1..]).is_err());
}

#[test]
fn cost_is_zero_at_the_goal_and_terms_are_validated() {
    let cam = top_down_camera();
    let points = [[0.05f32, -0.02, -0.1], [-0.1, 0.1, -0.15]];
    let goal_px: Vec<[f32; 2]> = points
        .iter()
        .map(|p| {
            let (u, v, _) = cam.project(Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            [u as f32, v as f32]
        })
        .collect();
    let cost = GoalCost::new(
        2,
        vec![GoalTerm {
            camera: cam.clone(),
            keypoint_indices: vec![0, 1],
            goal_px: goal_px.clone(),
            weights: vec![1.0, 1.0],
        }],
    )
    .unwrap();
    assert!(cost.cost(&points).unwrap() < 1e-6);
    assert!(
        GoalCost::new(
            1,
            vec![GoalTerm {
                camera: cam.clone(),
                keypoint_indices: vec![0, 1],
                goal_px: goal_px.clone(),
                weights: vec![1.0, 1.0]
            }]
        )
        .is_err()
    );
    assert!(
        GoalCost::new(
            2,
            vec![GoalTerm {
                camera: cam.clone(),
                keypoint_indices: vec![0, 1],
                goal_px: goal_px.clone(),
                weights: vec![1.0]
            }]
        )
        .is_err()
    );
    assert!(
        GoalCost::new(
            2,
            vec![GoalTerm { camera: cam, keypoint_indices: vec![0, 1], goal_px, weights: vec![f32::NAN, 1.0] }]
        )
        .is_err()
    );
}
