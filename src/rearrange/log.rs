//! Recording an episode (when the caller gives a [`Recorder`]): the views,
//! keypoints and arm joints of each frame, the goal points, and the pushes
//! each plan considered. Every entry is stamped with the simulated time.

use d3fields_core::View;
use d3fields_core::record::{PushMark, Recorder};
use sim_rapier::Scene;

use super::planner::PlannedPush;
use crate::error::Result;

/// Colour of the goal points (pink).
const GOAL_RGB: [u8; 3] = [255, 60, 200];

/// The scene's simulated time, nanoseconds.
pub(super) fn time_ns(scene: &Scene) -> u64 {
    (scene.steps() as f64 * scene.dt_s() * 1e9) as u64
}

/// Logs one frame: the corner `views`, the `keypoints` (world, metres) and
/// the arm's joint positions.
pub(super) fn log_frame(
    recorder: &mut Option<&mut Recorder>,
    scene: &Scene,
    views: &[View],
    keypoints: &[[f32; 3]],
) -> Result<()> {
    if let Some(rec) = recorder.as_deref_mut() {
        let t = time_ns(scene);
        rec.log_views(t, views)?;
        rec.log_keypoints(t, keypoints, 0.004, [40, 220, 90])?;
        let q = scene.robot_joint_positions()?;
        let names: Vec<String> = (1..=q.len()).map(|i| format!("joint_{i}")).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        rec.log_joint_states(t, &names, &q)?;
    }
    Ok(())
}

/// Logs where the goal is: the keypoints' goal positions, or the outline of
/// the goal region (world, metres).
pub(super) fn log_goal_points(recorder: &mut Option<&mut Recorder>, scene: &Scene, points: &[[f32; 3]]) -> Result<()> {
    if let Some(rec) = recorder.as_deref_mut() {
        rec.log_point_cloud(time_ns(scene), points, &vec![GOAL_RGB; points.len()])?;
    }
    Ok(())
}

/// Logs the pushes a plan considered (the first 64) and the chosen one.
pub(super) fn log_plan(recorder: &mut Option<&mut Recorder>, scene: &Scene, plan: &PlannedPush) -> Result<()> {
    if let Some(rec) = recorder.as_deref_mut() {
        let as_push = |u: &[f32; 4]| PushMark {
            start_in_world: [u[0] as f64, u[1] as f64, 0.01],
            end_in_world: [u[2] as f64, u[3] as f64, 0.01],
        };
        let mut logged: Vec<PushMark> = plan.considered.iter().take(64).map(as_push).collect();
        logged.push(as_push(&plan.push));
        rec.log_pushes(time_ns(scene), &logged)?;
    }
    Ok(())
}
