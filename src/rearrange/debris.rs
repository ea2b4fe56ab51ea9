//! The debris task's loop: gather 100–300 pieces into a goal region drawn in
//! the goal image (the paper's debris collection).
//!
//! Debris has no pose to track: on every frame the field is built and 100
//! keypoints are sampled afresh on the debris instance's observed surface.
//! The cost is the region cost of [`GoalRegion`] in the reference camera —
//! the mean squared pixel distance of the keypoints' projections to the
//! region eroded by [`RearrangeParams::debris_margin_px`], zero inside it —
//! so no correspondence is needed. Pushes are planned
//! as for objects ([`plan_push`]) from [`debris_proposals`] (sweeps of the
//! outlying keypoints toward the region's centre), through the learned debris
//! dynamics ([`shipped_debris_model`]). The arm carries a paddle
//! [`DEBRIS_PUSHER_WIDTH_M`](super::DEBRIS_PUSHER_WIDTH_M) (12 cm) wide and
//! `2 ·` [`DEBRIS_PUSHER_RADIUS_M`](super::DEBRIS_PUSHER_RADIUS_M) (2 cm)
//! thick instead of the object tasks' round rod, its face held across every
//! push; its bottom runs [`RearrangeParams::debris_tip_height_m`] above the
//! table, below the pieces' tops; pushes start with the whole face clear of
//! every piece.
//!
//! Success, from the simulator's ground truth: at least
//! [`RearrangeParams::debris_success_fraction`] of the pieces' centres lie
//! within the task's disc (for goal views the caller gives, the disc of the
//! region's area at its centroid on the table). The reported error is the
//! pieces' mean distance outside the disc, metres (0 inside).

use std::time::Instant;

use d3fields_core::goal_region::GoalRegion;
use d3fields_core::keypoints::{KeypointParams, sample_keypoints};
use d3fields_core::record::Recorder;
use d3fields_mppi::{PropNet, PushDynamics, PusherShape, RigidProjection, RolloutParams, checkpoint};
use sim_rapier::{Push, PushParams, Scene};

use super::avoidance::Avoidance;
use super::episode::{
    DynamicsChoice, EpisodeReport, PlanVerdict, PushRecord, RearrangeParams, StopReason, attempt_planner, executed,
    goal_views_or_rendered, is_tabu, judge_plan, log_frame, log_plan, observe, time_ns,
};
use super::error::{RearrangeError, Result};
use super::goal::{GoalView, goal_region, reference_camera, region_on_table};
use super::planner::{PlannerParams, debris_proposals, plan_push};
use super::task::TaskSpec;

/// The trained debris dynamics shipped with the crate
/// (`crates/d3fields-mppi/assets/debris_dynamics.safetensors`, made by
/// `cargo run --release --example train_dynamics -- --debris`).
pub const SHIPPED_DEBRIS_MODEL: &[u8] = include_bytes!("../../crates/d3fields-mppi/assets/debris_dynamics.safetensors");

/// The shipped debris model, loaded.
pub fn shipped_debris_model() -> Result<PropNet> {
    Ok(checkpoint::from_safetensors(SHIPPED_DEBRIS_MODEL)?)
}

/// Ground truth of the debris task: the disc the pieces should end in.
struct DebrisTruth {
    centre_xy: [f64; 2],
    radius_m: f64,
}

impl DebrisTruth {
    fn distances_m(&self, scene: &Scene) -> Result<Vec<f64>> {
        Ok(scene
            .body_poses_in_world(1)?
            .iter()
            .map(|p| {
                ((p.translation.x - self.centre_xy[0]).hypot(p.translation.y - self.centre_xy[1]) - self.radius_m)
                    .max(0.0)
            })
            .collect())
    }
    /// The pieces' mean distance outside the disc, metres.
    fn error_m(&self, scene: &Scene) -> Result<f64> {
        let d = self.distances_m(scene)?;
        Ok(d.iter().sum::<f64>() / d.len().max(1) as f64)
    }
    /// The fraction of pieces whose centre is in the disc.
    fn fraction_inside(&self, scene: &Scene) -> Result<f64> {
        let d = self.distances_m(scene)?;
        Ok(d.iter().filter(|&&x| x == 0.0).count() as f64 / d.len().max(1) as f64)
    }
}

/// Keypoints on the debris seen now (flattened `N × 3`).
fn debris_keypoints(
    scene: &Scene,
    params: &RearrangeParams,
    frame: u64,
    recorder: &mut Option<&mut Recorder>,
) -> Result<Vec<f32>> {
    let (field, views) = observe(scene, params)?;
    let kp = sample_keypoints(
        &field,
        1,
        params.keypoint_bounds_m,
        &KeypointParams { seed: params.keypoints.seed + 1000 * frame, ..params.keypoints },
    )?;
    log_frame(recorder, scene, &views, &kp.points_in_world)?;
    Ok(kp.points_in_world.iter().flatten().copied().collect())
}

/// Runs the debris task (see the module documentation); called by
/// [`super::run_episode`].
pub(super) fn run_debris_episode(
    task: &TaskSpec,
    params: &RearrangeParams,
    goal_views: Option<Vec<GoalView>>,
    mut recorder: Option<&mut Recorder>,
) -> Result<EpisodeReport> {
    let started = Instant::now();
    let net = match &params.dynamics {
        DynamicsChoice::Learned => shipped_debris_model()?,
        DynamicsChoice::Network(net) => (**net).clone(),
        DynamicsChoice::Simulator => {
            return Err(RearrangeError::InvalidArgument {
                argument: "dynamics",
                reason: "the simulator oracle does not copy debris scenes (one rollout of a 300-piece push takes 1–8 s); use the learned model".into(),
            })
        }
    };
    let spec = task.scene_spec();
    let pusher_radius_m = spec.pusher_radius_m as f32;
    // A paddle's centre line, across the push (0 for a round rod).
    let pusher_half_width_m = PusherShape::paddle_half_width(pusher_radius_m, spec.pusher_width_m as f32);
    let mut scene = Scene::new(&spec)?;
    let reference = reference_camera()?;
    let caller_views = goal_views.is_some();
    let (views, goal_renderings) = goal_views_or_rendered(task, goal_views, &reference, params)?;
    let view = views
        .first()
        .ok_or_else(|| RearrangeError::InvalidArgument { argument: "views", reason: "no goal view".into() })?;
    let region: GoalRegion = goal_region(view)?.with_margin_px(params.debris_margin_px)?;
    let (centre_xy, radius_m) = region_on_table(&region, 0.0).ok_or_else(|| RearrangeError::InvalidArgument {
        argument: "views",
        reason: "the goal region's rays miss the table".into(),
    })?;
    // Sweeps start at keypoints outside the eroded region the cost aims at.
    let radius_px = (region.area_px() as f64 / std::f64::consts::PI).sqrt();
    let aim_radius_m = radius_m * (1.0 - params.debris_margin_px as f64 / radius_px).max(0.2);
    let o = task
        .objects
        .first()
        .ok_or_else(|| RearrangeError::InvalidArgument { argument: "task", reason: "no debris object".into() })?;
    // A region the caller drew is judged as the disc of its area at its centroid.
    let truth = if caller_views {
        DebrisTruth { centre_xy, radius_m }
    } else {
        DebrisTruth { centre_xy: [o.goal.x_m, o.goal.y_m], radius_m: task.goal_radius_m }
    };
    if let Some(rec) = recorder.as_deref_mut() {
        let ring: Vec<[f32; 3]> = (0..72)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 72.0;
                [(centre_xy[0] + radius_m * a.cos()) as f32, (centre_xy[1] + radius_m * a.sin()) as f32, 0.0]
            })
            .collect();
        rec.log_point_cloud(time_ns(&scene), &ring, &vec![[255, 60, 200]; ring.len()])?;
    }

    let push_params = PushParams { tip_height_m: params.debris_tip_height_m, ..params.push.clone() };
    let model_params = RolloutParams {
        step_length: 0.02,
        pusher_height: 0.0,
        rigid: RigidProjection::None,
        ..RolloutParams::default()
    };
    let reference_before = scene.render(&reference, &params.render)?;
    let mut state = debris_keypoints(&scene, params, 0, &mut recorder)?;
    let initial_cost = region.cost(state.as_chunks::<3>().0)?;
    let initial_error_m = truth.error_m(&scene)?;
    let initial_fraction = truth.fraction_inside(&scene)?;
    let mut cost_now = initial_cost;
    let mut pushes = Vec::new();
    let mut stop = StopReason::BudgetSpent;
    let (mut stalls, mut unreachable) = (0, 0);
    let mut avoid = Avoidance::new();
    for k in 0..3 * params.push_budget + params.patience {
        if pushes.len() >= params.push_budget {
            break;
        }
        if params.goal_reached(cost_now) {
            stop = StopReason::GoalReached;
            break;
        }
        let n = state.len() / 3;
        let dynamics = PushDynamics::new(net.clone(), vec![0; n], model_params.clone())?;
        let attempt = attempt_planner(params, k, stalls);
        let planner = PlannerParams {
            max_push_m: params.debris_max_push_m,
            // The pusher comes down clear of every piece.
            clearance_m: attempt.clearance_m.max(pusher_radius_m + 0.01),
            pusher_half_width_m,
            ..attempt
        };
        let proposals = debris_proposals(
            &state,
            [centre_xy[0] as f32, centre_xy[1] as f32],
            aim_radius_m as f32,
            pusher_radius_m,
            params.debris_anchors,
            &planner,
        );
        if proposals.is_empty() {
            // Every keypoint is already inside the region.
            stop = StopReason::GoalReached;
            break;
        }
        // Each piece is its own obstacle for the start's clearance.
        let pointwise: Vec<usize> = (0..n).collect();
        let plan = plan_push(&dynamics, &region, &state, &pointwise, proposals, &avoid, &planner)?;
        match judge_plan(plan.predicted_cost, cost_now, &mut stalls, params) {
            PlanVerdict::Execute => {}
            PlanVerdict::Retry => continue,
            PlanVerdict::GiveUp => {
                stop = StopReason::NoImprovement;
                break;
            }
        }
        log_plan(&mut recorder, &scene, &plan)?;
        let u = plan.push;
        let error_before_m = truth.error_m(&scene)?;
        let pushed =
            scene.execute_push(&Push::new([u[0] as f64, u[1] as f64], [u[2] as f64, u[3] as f64]), &push_params);
        let Some(executed) = executed(pushed, &mut unreachable, params.push_budget, &mut avoid)? else {
            avoid.tabu.push(u);
            continue;
        };
        if executed {
            state = debris_keypoints(&scene, params, pushes.len() as u64 + 1, &mut recorder)?;
        }
        let cost_after = region.cost(state.as_chunks::<3>().0)?;
        if is_tabu(executed, cost_now, cost_after) {
            avoid.tabu.push(u);
        }
        pushes.push(PushRecord {
            push: u,
            cost_before: cost_now,
            predicted_cost: plan.predicted_cost,
            cost_after,
            error_before_m,
            error_after_m: truth.error_m(&scene)?,
            tracking_error_m: 0.0,
            redetected: false,
            executed,
            planning_s: plan.planning_s,
        });
        cost_now = cost_after;
    }
    let final_error_m = truth.error_m(&scene)?;
    let final_fraction = truth.fraction_inside(&scene)?;
    let centroid = scene.pose_in_world(1)?.translation;
    Ok(EpisodeReport {
        task: task.task,
        seed: task.seed,
        dynamics: params.dynamics.name(),
        initial_error_m,
        final_error_m,
        final_error_per_object_m: vec![final_error_m],
        final_planar_error: vec![((centroid.x - truth.centre_xy[0]).hypot(centroid.y - truth.centre_xy[1]), 0.0)],
        redetections: 0,
        unreachable_attempts: avoid.unreachable_xy.len(),
        success: final_fraction >= params.debris_success_fraction,
        initial_fraction_inside: Some(initial_fraction),
        final_fraction_inside: Some(final_fraction),
        initial_cost,
        final_cost: cost_now,
        pushes,
        stop,
        wall_s: started.elapsed().as_secs_f64(),
        reference_before,
        reference_after: scene.render(&reference, &params.render)?,
        goal_renderings,
    })
}
