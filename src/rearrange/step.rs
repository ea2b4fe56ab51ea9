//! The rearrangement loop's steps, shared by the object tasks
//! ([`super::episode`]) and the debris task ([`super::debris`]): observe the
//! scene, plan a push, judge the plan, execute it, re-observe, and stop on
//! the goal, on predictions that promise too little, on measured costs that
//! do not fall, or on the budget.
//!
//! Each attempt `k` plans with its own seed; a plan predicted to lower the
//! cost by less than `min_improvement` is a stall, re-planned with `σ`
//! widened to `σ · (1 + stalls)` until `patience` stalls in a row give up.
//! A push the arm cannot reach moves nothing and is re-planned without
//! spending budget (at most `push_budget` times); a push that was not
//! executed or changed the cost by less than 1 % is tabu for later plans.
//! The loop makes at most `3 · push_budget + patience` attempts.

use d3fields_core::record::Recorder;
use d3fields_core::{Field, View};
use sim_rapier::{Push, PushReport, Scene, SimError};

use super::avoidance::Avoidance;
use super::log::log_plan;
use super::params::RearrangeParams;
use super::planner::{PlannedPush, PlannerParams};
use super::report::{PushRecord, StopReason};
use crate::error::Result;

/// What a task's loop supplies to the shared steps ([`run_pushes`]): its
/// keypoints, cost, planner, arm skill and ground truth.
pub(super) trait TaskLoop {
    /// Why the loop stops when [`Self::plan`] has nothing to propose.
    const NOTHING_TO_PROPOSE: StopReason;
    /// Whether the loop stops after [`RearrangeParams::no_progress_pushes`]
    /// executed pushes in a row that did not lower the measured cost.
    const STOPS_WITHOUT_PROGRESS: bool;

    /// The goal cost of the current keypoints (pixels², mean over keypoints).
    fn cost(&self) -> Result<f32>;
    /// The ground-truth error now, metres.
    fn error_m(&self, scene: &Scene) -> Result<f64>;
    /// Plans one push with `planner` (that of this attempt, see
    /// [`attempt_planner`]) avoiding `avoid`; `None` when there is nothing to
    /// propose.
    fn plan(&mut self, scene: &Scene, planner: PlannerParams, avoid: &Avoidance) -> Result<Option<PlannedPush>>;
    /// Executes `push` with the arm. The outer error stops the episode; the
    /// simulator's own result is judged by [`executed`].
    fn execute(&mut self, scene: &mut Scene, push: &Push) -> Result<std::result::Result<PushReport, SimError>>;
    /// Re-observes the scene after a push (`executed`: whether the arm ran
    /// it; `pushes_done` pushes were recorded before it) and updates the
    /// keypoints and cost.
    fn observe_after_push(
        &mut self,
        scene: &Scene,
        executed: bool,
        pushes_done: usize,
        recorder: &mut Option<&mut Recorder>,
    ) -> Result<AfterPush>;
}

/// What re-observing after a push found.
pub(super) struct AfterPush {
    /// See [`PushRecord::tracking_error_m`].
    pub(super) tracking_error_m: f64,
    /// Whether a lost track was re-detected: the cost is then that of new
    /// keypoints, and the tabu pushes (judged with the lost ones) are dropped.
    pub(super) redetected: bool,
}

/// What the loop did.
pub(super) struct LoopOutcome {
    /// The pushes, in order.
    pub(super) pushes: Vec<PushRecord>,
    /// Why it stopped.
    pub(super) stop: StopReason,
    /// The goal cost at the end.
    pub(super) final_cost: f32,
    /// The tabu pushes and the places the arm failed to reach.
    pub(super) avoid: Avoidance,
}

/// Runs the loop (see the module documentation) from a goal cost of
/// `initial_cost`.
pub(super) fn run_pushes<T: TaskLoop>(
    room: &mut T,
    scene: &mut Scene,
    initial_cost: f32,
    params: &RearrangeParams,
    recorder: &mut Option<&mut Recorder>,
) -> Result<LoopOutcome> {
    let mut pushes = Vec::new();
    let mut stop = StopReason::BudgetSpent;
    let mut cost_now = initial_cost;
    let (mut stalls, mut unreachable) = (0, 0);
    let mut progress = MeasuredProgress::new(initial_cost);
    let mut avoid = Avoidance::new();
    for k in 0..3 * params.push_budget + params.patience {
        if pushes.len() >= params.push_budget {
            break;
        }
        if params.goal_reached(cost_now) {
            stop = StopReason::GoalReached;
            break;
        }
        let Some(plan) = room.plan(scene, attempt_planner(params, k, stalls), &avoid)? else {
            stop = T::NOTHING_TO_PROPOSE;
            break;
        };
        match judge_plan(plan.predicted_cost, cost_now, &mut stalls, params) {
            PlanVerdict::Execute => {}
            PlanVerdict::Retry => continue,
            PlanVerdict::GiveUp => {
                stop = StopReason::NoImprovement;
                break;
            }
        }
        log_plan(recorder, scene, &plan)?;
        let u = plan.push;
        let error_before_m = room.error_m(scene)?;
        let pushed = room.execute(scene, &Push::new([u[0] as f64, u[1] as f64], [u[2] as f64, u[3] as f64]))?;
        let Some(executed) = executed(pushed, &mut unreachable, params.push_budget, &mut avoid)? else {
            avoid.tabu.push(u);
            continue;
        };
        let after = room.observe_after_push(scene, executed, pushes.len(), recorder)?;
        if after.redetected {
            avoid.tabu.clear();
        }
        let cost_after = room.cost()?;
        if is_tabu(executed, cost_now, cost_after) {
            avoid.tabu.push(u);
        }
        pushes.push(PushRecord {
            push: u,
            cost_before: cost_now,
            predicted_cost: plan.predicted_cost,
            cost_after,
            error_before_m,
            error_after_m: room.error_m(scene)?,
            tracking_error_m: after.tracking_error_m,
            redetected: after.redetected,
            executed,
            planning_s: plan.planning_s,
        });
        cost_now = cost_after;
        if T::STOPS_WITHOUT_PROGRESS
            && executed
            && progress.stalled(cost_after, after.redetected, params)
            && !params.goal_reached(cost_now)
        {
            stop = StopReason::NoProgress;
            break;
        }
    }
    Ok(LoopOutcome { pushes, stop, final_cost: cost_now, avoid })
}

/// Renders the corner rig and builds the field.
pub(super) fn observe(scene: &Scene, params: &RearrangeParams) -> Result<(Field, Vec<View>)> {
    let renderings = scene.render_rig(&params.render)?;
    let views = scene
        .camera_rig()
        .cameras()
        .iter()
        .zip(&renderings)
        .map(|(c, r)| r.to_view(&c.camera, scene.num_labels()))
        .collect::<d3fields_core::Result<Vec<_>>>()?;
    Ok((Field::new(views.clone(), params.field)?, views))
}

/// Whether an attempted push was executed: `Some(true)`; `None` when the arm
/// could not reach it and nothing moved — plan again without it, and without
/// spending budget — up to `budget` times, then `Some(false)` (recorded as
/// not executed). The waypoint it failed at goes to `avoid`.
fn executed(
    pushed: std::result::Result<PushReport, SimError>,
    unreachable: &mut usize,
    budget: usize,
    avoid: &mut Avoidance,
) -> Result<Option<bool>> {
    match pushed {
        Ok(_) => Ok(Some(true)),
        Err(SimError::Unreachable { target_m, .. }) => {
            avoid.unreachable_xy.push([target_m[0] as f32, target_m[1] as f32]);
            if *unreachable < budget {
                *unreachable += 1;
                Ok(None)
            } else {
                Ok(Some(false))
            }
        }
        Err(e) => Err(e.into()),
    }
}

/// What the loop does with a planned push.
enum PlanVerdict {
    /// Execute it.
    Execute,
    /// Plan again (wider, see [`attempt_planner`]).
    Retry,
    /// Stop: [`StopReason::NoImprovement`].
    GiveUp,
}

/// Judges a plan predicted to reach `predicted` from `cost_now`: one that
/// promises less than [`RearrangeParams::min_improvement`] is a stall, and
/// more than [`RearrangeParams::patience`] stalls in a row give up; any
/// other plan is executed and resets `stalls`.
fn judge_plan(predicted: f32, cost_now: f32, stalls: &mut usize, params: &RearrangeParams) -> PlanVerdict {
    if predicted > cost_now * (1.0 - params.min_improvement) {
        *stalls += 1;
        return if *stalls > params.patience { PlanVerdict::GiveUp } else { PlanVerdict::Retry };
    }
    *stalls = 0;
    PlanVerdict::Execute
}

/// The measured goal cost of the executed pushes: the lowest so far, and
/// how many pushes in a row have not lowered it by
/// [`RearrangeParams::min_improvement`].
struct MeasuredProgress {
    best: f32,
    since_best: usize,
}

impl MeasuredProgress {
    /// Starting from the cost before the first push.
    fn new(initial_cost: f32) -> Self {
        Self { best: initial_cost, since_best: 0 }
    }

    /// Records the cost after an executed push and says whether
    /// [`RearrangeParams::no_progress_pushes`] pushes in a row have now
    /// failed to lower it. After a re-detection the cost is that of new
    /// keypoints and goal matches, so the count starts again from it.
    fn stalled(&mut self, cost_after: f32, redetected: bool, params: &RearrangeParams) -> bool {
        if redetected || cost_after < self.best * (1.0 - params.min_improvement) {
            self.best = cost_after;
            self.since_best = 0;
        } else {
            self.since_best += 1;
        }
        params.no_progress_pushes > 0 && self.since_best >= params.no_progress_pushes
    }
}

/// The planner of attempt `k` after `stalls` stalls in a row: its own seed,
/// and after a plan that promised too little, a wider search (`σ · (1 +
/// stalls)`) before giving up.
fn attempt_planner(params: &RearrangeParams, k: usize, stalls: usize) -> PlannerParams {
    PlannerParams {
        seed: params.planner.seed.wrapping_add(k as u64),
        sigma_m: params.planner.sigma_m * (1.0 + stalls as f32),
        ..params.planner.clone()
    }
}

/// Whether a push showed the model wrong where it was planned — it was not
/// executed, or changed the cost by less than 1 % — so later plans avoid it.
fn is_tabu(executed: bool, cost_before: f32, cost_after: f32) -> bool {
    !executed || (cost_after - cost_before).abs() < 0.01 * cost_before
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unreachable_at(x: f64, y: f64) -> std::result::Result<PushReport, SimError> {
        Err(SimError::Unreachable { target_m: [x, y, 0.12], error_m: 0.05, pointing_error_rad: 0.0 })
    }

    #[test]
    fn executed_replans_unreachable_pushes_within_the_budget_and_records_where_they_failed() {
        let mut avoid = Avoidance::new();
        let mut unreachable = 0;
        // Two replans allowed: the first two failures plan again (None), the
        // third is recorded as not executed; every failure's waypoint is kept.
        assert_eq!(executed(unreachable_at(0.5, 0.1), &mut unreachable, 2, &mut avoid).unwrap(), None);
        assert_eq!(executed(unreachable_at(0.6, 0.2), &mut unreachable, 2, &mut avoid).unwrap(), None);
        assert_eq!(executed(unreachable_at(0.7, 0.3), &mut unreachable, 2, &mut avoid).unwrap(), Some(false));
        assert_eq!(unreachable, 2);
        assert_eq!(avoid.unreachable_xy, vec![[0.5, 0.1], [0.6, 0.2], [0.7, 0.3]]);
        assert!(avoid.presumed_unreachable([0.51, 0.1]) && !avoid.presumed_unreachable([0.0, 0.0]));
        // A push that ran is executed and changes nothing.
        let ran = PushReport {
            planned_tip_path_in_world: Vec::new(),
            tip_path_in_world: Vec::new(),
            max_push_tracking_error_m: 0.0,
            steps: 1,
            sim_duration_s: 0.0,
            planning_wall_s: 0.0,
            physics_wall_s: 0.0,
        };
        assert_eq!(executed(Ok(ran), &mut unreachable, 2, &mut avoid).unwrap(), Some(true));
        assert_eq!(avoid.unreachable_xy.len(), 3);
        // Any other simulator error is an error.
        let diverged = Err(SimError::Diverged("test".into()));
        assert!(executed(diverged, &mut unreachable, 2, &mut avoid).is_err());
    }

    /// Three executed pushes in a row that do not lower the lowest measured
    /// cost by 1 % stop the loop; a push that does, or a re-detection,
    /// starts the count again; 0 never stops.
    #[test]
    fn measured_progress_stalls_after_pushes_that_do_not_lower_the_cost() {
        let params = RearrangeParams::default();
        assert_eq!((params.no_progress_pushes, params.min_improvement), (3, 0.01));
        let mut p = MeasuredProgress::new(1000.0);
        // 1000 → 500 improves; 496 is within 1 % of 500, 600 worse, 497 within 1 %.
        let stalled: Vec<bool> = [500.0, 496.0, 600.0, 497.0].iter().map(|&c| p.stalled(c, false, &params)).collect();
        assert_eq!(stalled, [false, false, false, true]);
        let mut p = MeasuredProgress::new(1000.0);
        // 400 is a new best and resets the count; so does a re-detection at a higher cost.
        let stalled: Vec<bool> = [1000.0, 995.0, 400.0, 400.0, 401.0, 900.0, 899.0, 898.0, 897.0]
            .iter()
            .zip([false, false, false, false, false, true, false, false, false])
            .map(|(&c, redetected)| p.stalled(c, redetected, &params))
            .collect();
        assert_eq!(stalled, [false, false, false, false, false, false, false, false, true]);
        let off = RearrangeParams { no_progress_pushes: 0, ..RearrangeParams::default() };
        let mut p = MeasuredProgress::new(1.0);
        assert!((0..20).all(|_| !p.stalled(2.0, false, &off)));
    }
}
