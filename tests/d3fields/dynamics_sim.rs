//! The shipped dynamics model (`crates/d3fields-mppi/assets/push_dynamics.safetensors`,
//! written by `cargo run --release --example train_dynamics`) on held-out
//! simulator pushes: it must beat the no-motion baseline.

use std::ops::ControlFlow;
use std::path::Path;

use d3fields_mppi::{BatchDynamics, PushDynamics, RolloutParams, checkpoint};
use sim_rapier::{Category, ObjectSpec, Push, PushParams, Scene, SceneSpec, SimError};

/// Start, end, keypoints before and after a push.
type CentrePush = ([f32; 2], [f32; 2], Vec<f32>, Vec<f32>);

/// A 10 cm push along +x through the object's centre, starting 1.5 cm before
/// the rear of its surface; returns (start, end, keypoints before, after), or
/// `None` when the arm cannot reach it.
fn push_through_centre(seed: u64, category: Category) -> Option<CentrePush> {
    let spec = SceneSpec::with_objects(seed, vec![ObjectSpec::new(category)]);
    let mut scene = Scene::new(&spec).unwrap();
    let geometry = scene.objects()[0].bodies[0].geometry.clone();
    let points = geometry.surface_points(100, seed);
    let flat = |scene: &Scene| -> Vec<f32> {
        scene
            .keypoints_in_world(1, &points)
            .unwrap()
            .iter()
            .flat_map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect()
    };
    let before = flat(&scene);
    let centre = scene.pose_in_world(1).unwrap().translation.vector;
    let dense = scene.keypoints_in_world(1, &geometry.surface_points(400, seed ^ 1)).unwrap();
    let rear = dense.iter().filter(|p| (p.y - centre.y).abs() < 0.01).map(|p| p.x).fold(f64::INFINITY, f64::min);
    let push = Push::new([rear - 0.025, centre.y], [rear + 0.075, centre.y]);
    let params = PushParams { vertical_speed_m_s: 0.3, return_to: None, ..PushParams::default() };
    let mut after = None;
    let result = scene.execute_push_observed(&push, &params, |scene, step| {
        if step.push_progress_m.is_some_and(|s| s + 5e-4 >= 0.1) {
            after = Some(flat(scene));
            return ControlFlow::Break(());
        }
        ControlFlow::Continue(())
    });
    match result {
        Err(SimError::Unreachable { .. }) => return None,
        other => {
            other.unwrap();
        }
    }
    let to32 = |p: [f64; 2]| [p[0] as f32, p[1] as f32];
    Some((to32(push.start), to32(push.end), before, after.unwrap()))
}

fn mean_error(a: &[f32], b: &[f32]) -> f64 {
    let e: f64 = a
        .chunks_exact(3)
        .zip(b.chunks_exact(3))
        .map(|(p, q)| f64::from((0..3).map(|i| (p[i] - q[i]).powi(2)).sum::<f32>().sqrt()))
        .sum();
    e / (a.len() / 3) as f64
}

#[test]
fn shipped_model_beats_no_motion_on_held_out_pushes() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/d3fields-mppi/assets/push_dynamics.safetensors");
    let net = checkpoint::load(&path).unwrap();
    // Seeds far from the training (1000..) and evaluation (900000..) ranges;
    // the first reachable push per category.
    for (first_seed, category) in
        [(7_000_000, Category::Box), (7_100_000, Category::TBlock), (7_200_000, Category::Shoe)]
    {
        let (start, end, before, after) =
            (first_seed..first_seed + 10).find_map(|seed| push_through_centre(seed, category)).unwrap();
        let dynamics = PushDynamics::new(net.clone(), vec![0; before.len() / 3], RolloutParams::default()).unwrap();
        let mut ws = dynamics.workspace(1);
        let mut predicted = before.clone();
        dynamics.apply(&mut ws, &mut predicted, &d3fields_mppi::PushAction { start, end }).unwrap();
        let (learned, still) = (mean_error(&predicted, &after), mean_error(&before, &after));
        println!("{}: learned {:.1} mm, no motion {:.1} mm", category.name(), learned * 1e3, still * 1e3);
        assert!(still > 0.03, "the push should move the {} (moved {still} m)", category.name());
        assert!(learned < still, "{}: learned {learned} m vs no motion {still} m", category.name());
    }
}
