//! The main job: zero-shot rearrangement from a goal image in the simulator.
//!
//! Builds a seeded task (default `push_single`, seed 0), renders its goal
//! image from another instance of the object at the goal pose, and runs the
//! loop of `d3fields::rearrange::run_episode`: field → keypoints →
//! correspondence to the goal image → MPPI over pushes through the learned
//! dynamics (or the simulator oracle) → Gen3 push → re-observe and track.
//! Prints the goal cost and the ground-truth error after every push and
//! writes, under `--out` (default `out/`):
//!
//! - `rearrange.mcap`: views, keypoints, goal points, pushes, joint states
//!   (open in Foxglove); skipped with `--no-record`;
//! - `rearrange.png`: the reference camera before | after | the goal image;
//! - `metrics.json`: the numbers printed.
//!
//! `cargo run --release --example rearrange [-- --task push_single|push_multi|debris|compositional|shoe_row|mug_pads
//! --seed N --dynamics gnn|sim --ids sim|segmenter --budget N --samples N --iterations N --track-every-m M --out DIR
//! --record PATH --no-record --descriptors exact|dinov2-like|harsh|LEVEL --robust-goal --rigid-goal --correspondence-scale S]`
//!
//! `--descriptors` renders the views and goal image under the descriptor
//! error model (`rearrange_bench`'s levels, default exact). `metrics.json`
//! also says how far the goal the loop matched is from the true one at the
//! first frame (`goal_belief_*`, ground truth for profiling). `--robust-goal`
//! weights each object's goal matches by their agreement with its rigid
//! motion (`RearrangeParams::robust_goal`); `--rigid-goal` moves them
//! onto its fitted rigid motion (`RobustGoal::rigid_targets`; with
//! `--robust-goal`, after the weighting). `--correspondence-scale`
//! sets Eq. 7's softmax sharpness (`CorrespondenceParams::scale`).
//!
//! `--ids segmenter` gives the loop instance ids as a per-view segmenter
//! would (renumbered per view and frame, small masks dropped); it then
//! associates them across views and keeps them across frames itself.
//! `--budget` counts pushes, or pick-and-places for `shoe_row` and `mug_pads`.

use std::error::Error;
use std::path::PathBuf;

use d3fields::core::record::Recorder;
use d3fields::rearrange::{
    BenchDescriptors, DynamicsChoice, EpisodeReport, RearrangeParams, RobustGoal, Task, TaskSpec, run_episode,
};
use d3fields::sim::{Rendering, SegmenterIds};

struct Args {
    task: Task,
    seed: u64,
    dynamics: DynamicsChoice,
    budget: Option<usize>,
    samples: Option<usize>,
    iterations: Option<usize>,
    track_every_m: Option<f64>,
    out: PathBuf,
    record: Option<PathBuf>,
    segmenter: bool,
    descriptors: BenchDescriptors,
    robust_goal: bool,
    correspondence_scale: Option<f32>,
    rigid_goal: bool,
}

fn parse() -> Result<Args, Box<dyn Error>> {
    let mut a = Args {
        task: Task::PushSingle,
        seed: 0,
        dynamics: DynamicsChoice::Learned,
        budget: None,
        samples: None,
        iterations: None,
        track_every_m: None,
        out: PathBuf::from("out"),
        record: None,
        segmenter: false,
        descriptors: BenchDescriptors::default(),
        robust_goal: false,
        correspondence_scale: None,
        rigid_goal: false,
    };
    let mut record = Some(None);
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        if flag == "--robust-goal" {
            a.robust_goal = true;
            continue;
        }
        if flag == "--rigid-goal" {
            a.rigid_goal = true;
            continue;
        }
        if flag == "--no-record" {
            record = None;
            continue;
        }
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--task" => a.task = value.parse()?,
            "--seed" => a.seed = value.parse()?,
            "--dynamics" => a.dynamics = value.parse()?,
            "--budget" => a.budget = Some(value.parse()?),
            "--samples" => a.samples = Some(value.parse()?),
            "--iterations" => a.iterations = Some(value.parse()?),
            "--track-every-m" => a.track_every_m = Some(value.parse()?),
            "--descriptors" => a.descriptors = BenchDescriptors::named(&value)?,
            "--correspondence-scale" => a.correspondence_scale = Some(value.parse()?),
            "--out" => a.out = PathBuf::from(value),
            "--ids" => {
                a.segmenter = match value.as_str() {
                    "sim" => false,
                    "segmenter" => true,
                    other => return Err(format!("--ids: expected sim or segmenter, got `{other}`").into()),
                }
            }
            "--record" => record = Some(Some(PathBuf::from(value))),
            other => return Err(format!("unknown flag {other}").into()),
        }
    }
    a.record = record.map(|r| r.unwrap_or_else(|| a.out.join("rearrange.mcap")));
    Ok(a)
}

/// `images` side by side (all of the same height).
fn side_by_side(images: &[&Rendering]) -> Rendering {
    let height = images.iter().map(|r| r.height).max().unwrap_or(0);
    let width: usize = images.iter().map(|r| r.width).sum();
    let mut rgb = vec![1.0; width * height * 3];
    let mut x0 = 0;
    for r in images {
        for y in 0..r.height.min(height) {
            let src = &r.rgb[y * r.width * 3..(y + 1) * r.width * 3];
            rgb[(y * width + x0) * 3..(y * width + x0 + r.width) * 3].copy_from_slice(src);
        }
        x0 += r.width;
    }
    Rendering {
        width,
        height,
        depth_m: Vec::new(),
        labels: Vec::new(),
        rgb,
        descriptors: Vec::new(),
        grid_rows: 0,
        grid_cols: 0,
        channels: 0,
    }
}

fn metrics(report: &EpisodeReport) -> serde_json::Value {
    serde_json::json!({
        "task": report.task.name(),
        "seed": report.seed,
        "dynamics": report.dynamics,
        "success": report.success,
        "initial_error_m": report.initial_error_m,
        "final_error_m": report.final_error_m,
        "final_error_per_object_m": report.final_error_per_object_m,
        "final_planar_error_m_rad": report.final_planar_error,
        "initial_fraction_inside": report.initial_fraction_inside,
        "final_fraction_inside": report.final_fraction_inside,
        "initial_cost_px2": report.initial_cost,
        "final_cost_px2": report.final_cost,
        "final_cost_floor_px2": report.final_cost_floor,
        "goal_belief_keypoint_weighted_mean_m": report.goal_belief.map(|g| g.keypoint_weighted_mean_m),
        "goal_belief_fit_mean_m": report.goal_belief.map(|g| g.fit_mean_m),
        "pushes_executed": report.pushes_executed(),
        "idle_pushes": report.idle_pushes(),
        "rejected_plans": report.rejected_plans,
        "redetections": report.redetections,
        "unreachable_attempts": report.unreachable_attempts,
        "stop": report.stop.name(),
        "mean_planning_s": report.mean_planning_s(),
        "wall_s": report.wall_s,
        "pushes": report.pushes.iter().map(|p| serde_json::json!({
            "push_m": p.push,
            "cost_before_px2": p.cost_before,
            "predicted_cost_px2": p.predicted_cost,
            "cost_after_px2": p.cost_after,
            "error_before_m": p.error_before_m,
            "error_after_m": p.error_after_m,
            "tracking_error_m": p.tracking_error_m,
            "moved_m": p.moved_m,
            "cost_floor_px2": p.cost_floor,
            "redetected": p.redetected,
            "executed": p.executed,
            "planning_s": p.planning_s,
        })).collect::<Vec<_>>(),
    })
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rearrange: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), Box<dyn Error>> {
    let args = parse()?;
    std::fs::create_dir_all(&args.out)?;
    let task = TaskSpec::new(args.task, args.seed)?;
    let mut params = RearrangeParams::default().with_dynamics(args.dynamics);
    if args.segmenter {
        params.segmenter = Some(SegmenterIds { seed: args.seed, ..SegmenterIds::default() });
    }
    if let Some(b) = args.budget {
        params.push_budget = b;
        params.pick_place.budget = b;
    }
    if let Some(k) = args.samples {
        params.planner.samples = k;
    }
    if let Some(i) = args.iterations {
        params.planner.iterations = i;
    }
    if let Some(t) = args.track_every_m {
        params.track_every_m = t;
    }
    params.render.descriptor_realism = *args.descriptors.realism();
    if let Some(s) = args.correspondence_scale {
        params.correspondence.scale = s;
    }
    if args.robust_goal || args.rigid_goal {
        let passes = if args.robust_goal { RobustGoal::default().iterations } else { 0 };
        params.robust_goal =
            Some(RobustGoal { iterations: passes, rigid_targets: args.rigid_goal, ..RobustGoal::default() });
    }
    for o in &task.objects {
        println!(
            "{} {}: start ({:+.3}, {:+.3}, {:+.0}°) → goal ({:+.3}, {:+.3}, {:+.0}°)",
            task.task,
            o.category.name(),
            o.start.x_m,
            o.start.y_m,
            o.start.yaw_rad.to_degrees(),
            o.goal.x_m,
            o.goal.y_m,
            o.goal.yaw_rad.to_degrees()
        );
    }
    let mut recorder = args.record.as_ref().map(Recorder::create).transpose()?;
    let report = run_episode(&task, &params, None, recorder.as_mut())?;
    if let Some(r) = recorder {
        r.finish()?;
    }
    println!(
        "start: goal cost {:.0} px² (rms {:.1} px), ground-truth error {:.1} mm",
        report.initial_cost,
        report.initial_cost.sqrt(),
        report.initial_error_m * 1e3
    );
    for (k, p) in report.pushes.iter().enumerate() {
        println!(
            "push {:2}: ({:+.3}, {:+.3}) → ({:+.3}, {:+.3}) {} cost {:.0} → {:.0} px² (predicted {:.0}, floor {:.0}), moved {} mm, error {:.1} → {:.1} mm (tracking {:.1} mm{}), planned in {:.2} s",
            k + 1,
            p.push[0],
            p.push[1],
            p.push[2],
            p.push[3],
            if p.executed { "" } else { "UNREACHABLE" },
            p.cost_before,
            p.cost_after,
            p.predicted_cost,
            p.cost_floor,
            p.moved_m.map_or("-".to_string(), |m| format!("{:.1}", m * 1e3)),
            p.error_before_m * 1e3,
            p.error_after_m * 1e3,
            p.tracking_error_m * 1e3,
            if p.redetected { ", re-detected" } else { "" },
            p.planning_s
        );
    }
    println!(
        "{} {} seed {} ({} dynamics): {} after {} pushes ({}, {} idle, {} plans rejected for no contact, {} re-detections, {} unreachable attempts); error {:.1} → {:.1} mm; {:.1} s",
        task.task,
        if report.success { "SUCCESS" } else { "FAILURE" },
        task.seed,
        report.dynamics,
        if report.success { "reached" } else { "not reached" },
        report.pushes_executed(),
        report.stop.name(),
        report.idle_pushes(),
        report.rejected_plans,
        report.redetections,
        report.unreachable_attempts,
        report.initial_error_m * 1e3,
        report.final_error_m * 1e3,
        report.wall_s
    );
    if let (Some(a), Some(b)) = (report.initial_fraction_inside, report.final_fraction_inside) {
        println!(
            "  debris: {} pieces, {:.0} % → {:.0} % inside the goal region (radius {:.0} mm; success at ≥ {:.0} %); centroid {:.1} mm from its centre",
            task.debris_count,
            100.0 * a,
            100.0 * b,
            task.goal_radius_m * 1e3,
            100.0 * params.debris.success_fraction,
            report.final_planar_error.first().map_or(f64::NAN, |e| e.0 * 1e3)
        );
    } else {
        for (o, (d, yaw)) in task.objects.iter().zip(&report.final_planar_error) {
            println!("  {}: {:.1} mm and {:.1}° from its goal pose", o.category.name(), d * 1e3, yaw.to_degrees());
        }
    }
    let mut images = vec![&report.reference_before, &report.reference_after];
    images.extend(report.goal_renderings.iter());
    side_by_side(&images).save_rgb_png(&args.out.join("rearrange.png"))?;
    std::fs::write(args.out.join("metrics.json"), serde_json::to_string_pretty(&metrics(&report))?)?;
    println!(
        "wrote {}/rearrange.png, metrics.json{}",
        args.out.display(),
        args.record.map_or(String::new(), |p| format!(", {}", p.display()))
    );
    Ok(())
}
