//! The debris task's loop: gather 100–300 pieces into a goal region drawn in
//! the goal image (the paper's debris collection).
//!
//! Debris has no pose to track: on every frame the field is built and 100
//! keypoints are sampled afresh on the debris instance's observed surface.
//! The cost is the region cost of [`GoalRegion`] in the reference camera —
//! the mean squared pixel distance of the keypoints' projections to the
//! region eroded by [`DebrisParams::margin_px`](super::DebrisParams::margin_px),
//! zero inside it — so no correspondence is needed. Pushes are planned
//! as for objects ([`plan_push`], the steps shared in [`super::step`]) from
//! [`debris_proposals`] (sweeps of the outlying keypoints toward the region's
//! centre), through the learned debris dynamics
//! ([`shipped_debris_model`](super::shipped_debris_model)). The arm carries a
//! paddle [`DEBRIS_PUSHER_WIDTH_M`](super::DEBRIS_PUSHER_WIDTH_M) (12 cm) wide
//! and `2 ·` [`DEBRIS_PUSHER_RADIUS_M`](super::DEBRIS_PUSHER_RADIUS_M) (2 cm)
//! thick instead of the object tasks' round rod, its face held across every
//! push; its bottom runs
//! [`DebrisParams::tip_height_m`](super::DebrisParams::tip_height_m) above the
//! table, below the pieces' tops; pushes start with the whole face clear of
//! every piece.
//!
//! Success, from the simulator's ground truth: at least
//! [`DebrisParams::success_fraction`](super::DebrisParams::success_fraction)
//! of the pieces' centres lie within the task's disc (for goal views the
//! caller gives, the disc of the region's area at its centroid on the table).
//! The reported error is the pieces' mean distance outside the disc, metres
//! (0 inside).

use d3fields_core::goal_region::GoalRegion;
use d3fields_core::keypoints::{KeypointParams, sample_keypoints};
use d3fields_core::record::Recorder;
use d3fields_mppi::{PropNet, PushDynamics, PusherShape, RigidProjection, RolloutParams};
use sim_rapier::{Push, PushParams, PushReport, Scene, SimError};

use super::avoidance::Avoidance;
use super::goal::{GoalView, goal_region, region_on_table};
use super::log::{log_frame, log_goal_points};
use super::model::debris_network;
use super::params::RearrangeParams;
use super::planner::{PlannedPush, PlannerParams, debris_proposals, plan_push};
use super::report::{EpisodeReport, StopReason};
use super::start::EpisodeStart;
use super::step::{AfterPush, LoopOutcome, TaskLoop, observe, run_pushes};
use super::task::TaskSpec;
use super::truth::DebrisTruth;
use crate::error::{Error, Result};

/// Runs the debris task (see the module documentation); called by
/// [`super::run_episode`].
pub(super) fn run_debris_episode(
    task: &TaskSpec,
    params: &RearrangeParams,
    goal_views: Option<Vec<GoalView>>,
    mut recorder: Option<&mut Recorder>,
) -> Result<EpisodeReport> {
    let spec = task.scene_spec();
    let caller_views = goal_views.is_some();
    let EpisodeStart { started, mut scene, reference, views, goal_renderings, reference_before } =
        EpisodeStart::new(task, &spec, params, goal_views)?;
    let net = debris_network(&params.dynamics)?;
    let pusher_radius_m = spec.pusher_radius_m as f32;
    // A paddle's centre line, across the push (0 for a round rod).
    let pusher_half_width_m = PusherShape::paddle_half_width(pusher_radius_m, spec.pusher_width_m as f32);
    let view =
        views.first().ok_or_else(|| Error::InvalidArgument { argument: "views", reason: "no goal view".into() })?;
    let region: GoalRegion = goal_region(view)?.with_margin_px(params.debris.margin_px)?;
    let (centre_xy, radius_m) = region_on_table(&region, 0.0).ok_or_else(|| Error::InvalidArgument {
        argument: "views",
        reason: "the goal region's rays miss the table".into(),
    })?;
    // Sweeps start at keypoints outside the eroded region the cost aims at.
    let radius_px = (region.area_px() as f64 / std::f64::consts::PI).sqrt();
    let aim_radius_m = radius_m * (1.0 - params.debris.margin_px as f64 / radius_px).max(0.2);
    let o = task
        .objects
        .first()
        .ok_or_else(|| Error::InvalidArgument { argument: "task", reason: "no debris object".into() })?;
    // A region the caller drew is judged as the disc of its area at its centroid.
    let truth = if caller_views {
        DebrisTruth { centre_xy, radius_m }
    } else {
        DebrisTruth { centre_xy: [o.goal.x_m, o.goal.y_m], radius_m: task.goal_radius_m }
    };
    let ring: Vec<[f32; 3]> = (0..72)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 72.0;
            [(centre_xy[0] + radius_m * a.cos()) as f32, (centre_xy[1] + radius_m * a.sin()) as f32, 0.0]
        })
        .collect();
    log_goal_points(&mut recorder, &scene, &ring)?;

    let state = debris_keypoints(&scene, params, 0, &mut recorder)?;
    let initial_cost = region.cost(state.as_chunks::<3>().0)?;
    let initial_error_m = truth.error_m(&scene)?;
    let initial_fraction = truth.fraction_inside(&scene)?;
    let mut debris = DebrisLoop {
        params,
        net,
        model_params: RolloutParams {
            step_length: 0.02,
            pusher_height: 0.0,
            rigid: RigidProjection::None,
            ..RolloutParams::default()
        },
        push_params: PushParams { tip_height_m: params.debris.tip_height_m, ..params.push.clone() },
        pusher_radius_m,
        pusher_half_width_m,
        region,
        centre_xy: [centre_xy[0] as f32, centre_xy[1] as f32],
        aim_radius_m: aim_radius_m as f32,
        truth,
        state,
    };
    let LoopOutcome { pushes, stop, final_cost, rejected_plans, avoid } =
        run_pushes(&mut debris, &mut scene, initial_cost, params, &mut recorder)?;

    let truth = &debris.truth;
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
        rejected_plans,
        unreachable_attempts: avoid.unreachable_xy.len(),
        success: final_fraction >= params.debris.success_fraction,
        initial_fraction_inside: Some(initial_fraction),
        final_fraction_inside: Some(final_fraction),
        initial_cost,
        final_cost,
        final_cost_floor: 0.0,
        pushes,
        stop,
        wall_s: started.elapsed().as_secs_f64(),
        reference_before,
        reference_after: scene.render(&reference, &params.render)?,
        goal_renderings,
        goal_belief: None,
    })
}

/// The debris task's part of the loop: keypoints sampled afresh on every
/// frame, the region cost, sweeps with the paddle.
struct DebrisLoop<'a> {
    params: &'a RearrangeParams,
    /// The learned debris dynamics' network.
    net: PropNet,
    model_params: RolloutParams,
    /// The arm's push skill, with the paddle's bottom just above the table.
    push_params: PushParams,
    pusher_radius_m: f32,
    /// Half the paddle's centre line, metres.
    pusher_half_width_m: f32,
    /// The region cost (eroded by the margin).
    region: GoalRegion,
    /// The region's centre on the table, world, metres.
    centre_xy: [f32; 2],
    /// The radius sweeps aim inside, metres.
    aim_radius_m: f32,
    truth: DebrisTruth,
    /// The keypoints on the debris now, flattened `N × 3`, world, metres.
    state: Vec<f32>,
}

impl TaskLoop for DebrisLoop<'_> {
    // Every keypoint is already inside the region.
    const NOTHING_TO_PROPOSE: StopReason = StopReason::GoalReached;
    const STOPS_WITHOUT_PROGRESS: bool = false;

    fn cost(&self) -> Result<f32> {
        Ok(self.region.cost(self.state.as_chunks::<3>().0)?)
    }

    fn error_m(&self, scene: &Scene) -> Result<f64> {
        self.truth.error_m(scene)
    }

    fn plan(&mut self, _: &Scene, attempt: PlannerParams, avoid: &Avoidance) -> Result<Option<PlannedPush>> {
        let n = self.state.len() / 3;
        let dynamics = PushDynamics::new(self.net.clone(), vec![0; n], self.model_params.clone())?;
        let planner = PlannerParams {
            max_push_m: self.params.debris.max_push_m,
            // The pusher comes down clear of every piece.
            clearance_m: attempt.clearance_m.max(self.pusher_radius_m + 0.01),
            pusher_half_width_m: self.pusher_half_width_m,
            ..attempt
        };
        let proposals = debris_proposals(
            &self.state,
            self.centre_xy,
            self.aim_radius_m,
            self.pusher_radius_m,
            self.params.debris.anchors,
            &planner,
        );
        if proposals.is_empty() {
            return Ok(None);
        }
        // Each piece is its own obstacle for the start's clearance.
        let pointwise: Vec<usize> = (0..n).collect();
        Ok(Some(plan_push(&dynamics, &self.region, &self.state, &pointwise, proposals, avoid, &planner)?))
    }

    fn execute(&mut self, scene: &mut Scene, push: &Push) -> Result<std::result::Result<PushReport, SimError>> {
        Ok(scene.execute_push(push, &self.push_params))
    }

    fn observe_after_push(
        &mut self,
        scene: &Scene,
        executed: bool,
        pushes_done: usize,
        recorder: &mut Option<&mut Recorder>,
    ) -> Result<AfterPush> {
        if executed {
            self.state = debris_keypoints(scene, self.params, pushes_done as u64 + 1, recorder)?;
        }
        Ok(AfterPush { tracking_error_m: 0.0, redetected: false })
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
