//! Builds a seeded tabletop with a shoe and a mug, renders the four corner
//! views to PNG (RGB, colour-mapped depth, labels), pushes the shoe, renders
//! again and prints the shoe's displacement and the time spent in physics
//! and rendering.
//!
//! `cargo run --release --example sim_push [-- OUT_DIR]` (default
//! `target/sim_push`).

use std::path::PathBuf;
use std::time::Instant;

use sim_rapier::{Category, ObjectSpec, Push, PushParams, RenderParams, Scene, SceneSpec};

fn render_all(scene: &Scene, params: &RenderParams, dir: &std::path::Path, tag: &str) -> sim_rapier::Result<f64> {
    let started = Instant::now();
    let renderings = scene.render_rig(params)?;
    let elapsed = started.elapsed().as_secs_f64();
    for (camera, r) in scene.camera_rig().cameras().iter().zip(&renderings) {
        r.save_rgb_png(&dir.join(format!("{tag}_{}_rgb.png", camera.name)))?;
        r.save_depth_png(&dir.join(format!("{tag}_{}_depth.png", camera.name)), 0.5, 1.4)?;
        r.save_labels_png(&dir.join(format!("{tag}_{}_labels.png", camera.name)))?;
    }
    Ok(elapsed)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args().nth(1).map_or_else(|| PathBuf::from("target/sim_push"), PathBuf::from);
    std::fs::create_dir_all(&dir)?;

    let started = Instant::now();
    let spec = SceneSpec::with_objects(
        42,
        vec![ObjectSpec::at(Category::Shoe, -0.05, -0.05, 0.0), ObjectSpec::at(Category::Mug, -0.02, 0.22, 1.0)],
    );
    let mut scene = Scene::new(&spec)?;
    let build_s = started.elapsed().as_secs_f64();
    let shoe = scene.objects().iter().find(|o| o.category == Category::Shoe).map(|o| o.instance_id).ok_or("no shoe")?;
    println!(
        "scene: seed {}, {} objects, shoe scale {:.3}, built and settled ({} steps) in {build_s:.3} s",
        spec.seed,
        scene.objects().len(),
        scene.object(shoe)?.variation.scale,
        scene.steps()
    );

    let params = RenderParams::default();
    let render_before_s = render_all(&scene, &params, &dir, "before")?;
    let before = scene.pose_in_world(shoe)?;

    let push = Push::new([-0.05, -0.17], [-0.05, 0.04]);
    let report = scene.execute_push(&push, &PushParams::default())?;
    let after = scene.pose_in_world(shoe)?;
    let render_after_s = render_all(&scene, &params, &dir, "after")?;

    let d = after.translation.vector - before.translation.vector;
    let yaw = (before.rotation.inverse() * after.rotation).euler_angles().2;
    println!("push {:?} → {:?} at {} m/s", push.start, push.end, PushParams::default().speed_m_s);
    println!(
        "shoe displacement: ({:+.4}, {:+.4}, {:+.4}) m, |d| = {:.4} m, yaw change {:+.3} rad",
        d.x,
        d.y,
        d.z,
        d.norm(),
        yaw
    );
    println!(
        "push: {} steps = {:.2} s simulated; max tracking error during the push {:.2} mm",
        report.steps,
        report.sim_duration_s,
        report.max_push_tracking_error_m * 1e3
    );
    println!("time: physics {:.3} s (push), IK planning {:.2} ms", report.physics_wall_s, report.planning_wall_s * 1e3);
    println!(
        "time: rendering 4 × {}×{} views: {render_before_s:.3} s before, {render_after_s:.3} s after",
        scene.camera_rig().cameras()[0].camera.intrinsics().height,
        scene.camera_rig().cameras()[0].camera.intrinsics().width
    );
    println!("total {:.3} s; PNGs in {}", started.elapsed().as_secs_f64(), dir.display());
    Ok(())
}
