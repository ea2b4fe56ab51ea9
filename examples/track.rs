//! Tracks the keypoints of a shoe and a mug through a scripted sequence of
//! pushes in the simulator, frame by frame, and compares them with the
//! simulator's ground truth.
//!
//! Each push of the script is executed in 2 cm segments with a rendered frame
//! after each, so the tracker sees the motion at a robot-loop rate. Prints the
//! per-frame median/p95 error per instance and the tracking rate, and writes
//! `out/track/frame_XX.png` (corner camera 0 with tracked keypoints drawn).
//!
//! `cargo run --release --example track [-- OUT_DIR]`.

use std::path::PathBuf;
use std::time::Instant;

use d3fields_core::keypoints::{KeypointParams, sample_keypoints};
use d3fields_core::tracking::{Tracker, TrackerParams};
use d3fields_core::{Field, FieldParams};
use nalgebra::Point3;
use sim_rapier::{Category, ObjectSpec, Push, PushParams, RenderParams, Rendering, Scene, SceneSpec};

fn field_of(scene: &Scene, params: &RenderParams) -> Result<(Field, Vec<Rendering>), Box<dyn std::error::Error>> {
    let renderings = scene.render_rig(params)?;
    let views = scene
        .camera_rig()
        .cameras()
        .iter()
        .zip(&renderings)
        .map(|(c, r)| r.to_view(&c.camera, scene.num_labels()))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((Field::new(views, FieldParams::default())?, renderings))
}

fn bounds(scene: &Scene, id: u16) -> Result<([f32; 3], [f32; 3]), Box<dyn std::error::Error>> {
    let pose = scene.pose_in_world(id)?;
    let h = scene.object(id)?.bodies[0].geometry.half_extents_m;
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for c in 0..8 {
        let s = |bit: usize| if c >> bit & 1 == 1 { 1.0 } else { -1.0 };
        let p = pose * Point3::new(s(0) * h.x, s(1) * h.y, s(2) * h.z);
        for a in 0..3 {
            lo[a] = lo[a].min(p[a] as f32 - 0.03);
            hi[a] = hi[a].max(p[a] as f32 + 0.03);
        }
    }
    Ok((lo, hi))
}

fn percentiles(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    (v[v.len() / 2], v[((v.len() - 1) as f64 * 0.95).round() as usize])
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args().nth(1).map_or_else(|| PathBuf::from("out/track"), PathBuf::from);
    std::fs::create_dir_all(&dir)?;
    let mut scene = Scene::new(&SceneSpec::with_objects(
        3,
        vec![ObjectSpec::at(Category::Shoe, -0.08, -0.06, 0.0), ObjectSpec::at(Category::Mug, 0.0, 0.16, 0.0)],
    ))?;
    let params = RenderParams::default();
    let (field, _) = field_of(&scene, &params)?;

    let start_poses: Vec<_> =
        scene.objects().iter().map(|o| scene.pose_in_world(o.instance_id)).collect::<Result<_, _>>()?;
    let mut tracker = Tracker::new(TrackerParams::default());
    let mut truth_in_object = Vec::new();
    for object in scene.objects() {
        let id = object.instance_id;
        let kp = sample_keypoints(&field, id as usize, bounds(&scene, id)?, &KeypointParams::default())?;
        let pose = scene.pose_in_world(id)?;
        truth_in_object.push((
            id,
            kp.points_in_world
                .iter()
                .map(|p| pose.inverse() * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
                .collect::<Vec<_>>(),
        ));
        tracker.add(kp)?;
    }
    println!(
        "tracking {} instances x 100 keypoints; 4 views 480x640, descriptors 48x64x64 (synthetic)",
        tracker.tracks().len()
    );

    // The script: push the shoe along +y, then along +x, each in 2 cm segments.
    let script: [([f64; 2], [f64; 2]); 2] = [([-0.08, -0.16], [-0.08, -0.02]), ([-0.20, 0.0], [-0.08, 0.0])];
    let segment_m = 0.02;
    let mut frame = 0;
    let (mut t_track, mut n_track) = (0.0, 0);
    for (start, end) in script {
        let length = (end[0] - start[0]).hypot(end[1] - start[1]);
        let segments = (length / segment_m).ceil() as usize;
        for k in 0..segments {
            let at = |s: f64| [start[0] + (end[0] - start[0]) * s, start[1] + (end[1] - start[1]) * s];
            let push = Push::new(at(k as f64 / segments as f64), at((k + 1) as f64 / segments as f64));
            // Segments continue the same line: approach each from its start.
            if let Err(e) = scene.execute_push(&push, &PushParams::default()) {
                println!("segment {:?} -> {:?} skipped: {e}", push.start, push.end);
                continue;
            }
            frame += 1;
            let (field, renderings) = field_of(&scene, &params)?;
            let t = Instant::now();
            tracker.step(&field)?;
            t_track += t.elapsed().as_secs_f64();
            n_track += 1;
            let mut line = format!("frame {frame:2}:");
            for ((id, object_points), track) in truth_in_object.iter().zip(tracker.tracks()) {
                let truth = scene.keypoints_in_world(*id, object_points)?;
                let errors = track
                    .points_in_world
                    .iter()
                    .zip(&truth)
                    .map(|(p, q)| {
                        ((p[0] as f64 - q.x).powi(2) + (p[1] as f64 - q.y).powi(2) + (p[2] as f64 - q.z).powi(2)).sqrt()
                    })
                    .collect();
                let (median, p95) = percentiles(errors);
                let start = start_poses[*id as usize - 1];
                let now = scene.pose_in_world(*id)?;
                let moved = (now.translation.vector - start.translation.vector).norm();
                let turned = (start.rotation.inverse() * now.rotation).angle().to_degrees();
                line += &format!(
                    "  {} moved {:4.1} cm {:4.1}°: median {:.1} mm p95 {:.1} mm",
                    scene.object(*id)?.category.name(),
                    moved * 100.0,
                    turned,
                    median * 1e3,
                    p95 * 1e3
                );
            }
            println!("{line}");
            draw_keypoints(&renderings[0], &scene, &tracker, &dir.join(format!("frame_{frame:02}.png")))?;
        }
    }
    println!(
        "tracking: {n_track} frames, {:.1} ms per frame ({:.1} frames/s) for {} instances",
        t_track / n_track.max(1) as f64 * 1e3,
        n_track as f64 / t_track.max(1e-9),
        tracker.tracks().len()
    );
    println!("wrote {}", dir.display());
    Ok(())
}

/// Corner camera 0's RGB with every tracked keypoint as a 3×3 white square.
fn draw_keypoints(
    rendering: &Rendering,
    scene: &Scene,
    tracker: &Tracker,
    path: &std::path::Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let camera = &scene.camera_rig().cameras()[0].camera;
    let mut image = rendering.clone();
    for track in tracker.tracks() {
        for p in &track.points_in_world {
            let (u, v, z) = camera.project(Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            if z <= 0.0 {
                continue;
            }
            for dv in -1i64..=1 {
                for du in -1i64..=1 {
                    let (x, y) = (u.round() as i64 + du, v.round() as i64 + dv);
                    if x >= 0 && y >= 0 && (x as usize) < image.width && (y as usize) < image.height {
                        let k = (y as usize * image.width + x as usize) * 3;
                        image.rgb[k..k + 3].copy_from_slice(&[1.0, 1.0, 1.0]);
                    }
                }
            }
        }
    }
    image.save_rgb_png(path)?;
    Ok(())
}
