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
/// `initial_cost`, the simulator in hand (the debris task; the object tasks
/// run the same [`LoopState`] through [`super::Controller`]).
pub(super) fn run_pushes<T: TaskLoop>(
    room: &mut T,
    scene: &mut Scene,
    initial_cost: f32,
    params: &RearrangeParams,
    recorder: &mut Option<&mut Recorder>,
) -> Result<LoopOutcome> {
    let mut pushes = Vec::new();
    let mut state = LoopState::new(initial_cost);
    let stop = loop {
        let plan = match state
            .next(params, pushes.len(), T::NOTHING_TO_PROPOSE, |planner, avoid| room.plan(scene, planner, avoid))?
        {
            Next::Push(plan) => plan,
            Next::Stop(stop) => break stop,
        };
        log_plan(recorder, scene, &plan)?;
        let u = plan.push;
        let error_before_m = room.error_m(scene)?;
        let pushed = room.execute(scene, &Push::new([u[0] as f64, u[1] as f64], [u[2] as f64, u[3] as f64]))?;
        let executed = match pushed {
            Ok(_) => true,
            Err(SimError::Unreachable { target_m, .. }) => {
                if state.unreachable(u, [target_m[0] as f32, target_m[1] as f32], params.push_budget) {
                    continue;
                }
                false
            }
            Err(e) => return Err(e.into()),
        };
        let after = room.observe_after_push(scene, executed, pushes.len(), recorder)?;
        let cost_before = state.cost_now();
        let cost_after = room.cost()?;
        let stalled = state.after_push(u, executed, after.redetected, cost_after, T::STOPS_WITHOUT_PROGRESS, params);
        pushes.push(PushRecord {
            push: u,
            cost_before,
            predicted_cost: plan.predicted_cost,
            cost_after,
            error_before_m,
            error_after_m: room.error_m(scene)?,
            tracking_error_m: after.tracking_error_m,
            redetected: after.redetected,
            executed,
            planning_s: plan.planning_s,
        });
        if let Some(stop) = stalled {
            break stop;
        }
    };
    let final_cost = state.cost_now();
    Ok(LoopOutcome { pushes, stop, final_cost, avoid: state.avoid })
}

/// What the loop does next.
pub(super) enum Next {
    /// Execute this push.
    Push(PlannedPush),
    /// Stop, for this reason.
    Stop(StopReason),
}

/// The loop's memory between pushes, with no simulator in it (see the
/// module documentation): the attempt count, the stalls in a row, the
/// unreachable replans, the measured progress, the tabu pushes and the
/// places the arm failed to reach, and the goal cost now.
#[derive(Debug, Clone)]
pub(super) struct LoopState {
    attempt: usize,
    stalls: usize,
    unreachable: usize,
    progress: MeasuredProgress,
    /// The tabu pushes and the places the arm failed to reach.
    pub(super) avoid: Avoidance,
    cost_now: f32,
}

impl LoopState {
    /// Before the first push, at a goal cost of `initial_cost`.
    pub(super) fn new(initial_cost: f32) -> Self {
        Self {
            attempt: 0,
            stalls: 0,
            unreachable: 0,
            progress: MeasuredProgress::new(initial_cost),
            avoid: Avoidance::new(),
            cost_now: initial_cost,
        }
    }

    /// The goal cost now (pixels², mean over keypoints).
    pub(super) fn cost_now(&self) -> f32 {
        self.cost_now
    }

    /// Plans until a push is worth executing or the loop stops, after
    /// `pushes_done` recorded pushes: the budget (`3 · push_budget +
    /// patience` attempts, `push_budget` pushes), the goal, nothing to
    /// propose (`nothing`), or too many stalls. `plan` plans one attempt
    /// with that attempt's planner, avoiding what the loop avoids.
    pub(super) fn next(
        &mut self,
        params: &RearrangeParams,
        pushes_done: usize,
        nothing: StopReason,
        mut plan: impl FnMut(PlannerParams, &Avoidance) -> Result<Option<PlannedPush>>,
    ) -> Result<Next> {
        loop {
            if self.attempt >= 3 * params.push_budget + params.patience || pushes_done >= params.push_budget {
                return Ok(Next::Stop(StopReason::BudgetSpent));
            }
            if params.goal_reached(self.cost_now) {
                return Ok(Next::Stop(StopReason::GoalReached));
            }
            let planner = attempt_planner(params, self.attempt, self.stalls);
            self.attempt += 1;
            let Some(planned) = plan(planner, &self.avoid)? else {
                return Ok(Next::Stop(nothing));
            };
            match judge_plan(planned.predicted_cost, self.cost_now, &mut self.stalls, params) {
                PlanVerdict::Execute => return Ok(Next::Push(planned)),
                PlanVerdict::Retry => continue,
                PlanVerdict::GiveUp => return Ok(Next::Stop(StopReason::NoImprovement)),
            }
        }
    }

    /// The arm could not reach push `u` (it failed at `at_xy_m`; nothing
    /// moved): `true` to plan again without it and without spending budget
    /// (at most `budget` times), `false` to record it as not executed
    /// ([`Self::after_push`]). The place goes to the avoided ones.
    pub(super) fn unreachable(&mut self, u: [f32; 4], at_xy_m: [f32; 2], budget: usize) -> bool {
        self.avoid.unreachable_xy.push(at_xy_m);
        if self.unreachable < budget {
            self.unreachable += 1;
            self.avoid.tabu.push(u);
            true
        } else {
            false
        }
    }

    /// Push `u` was recorded (`executed` or not), the keypoints re-observed
    /// (`redetected`: fresh ones) and the goal cost is now `cost_after`:
    /// updates the tabu pushes and the progress, and says whether the loop
    /// stops for [`StopReason::NoProgress`] (only when `stops_without_progress`).
    pub(super) fn after_push(
        &mut self,
        u: [f32; 4],
        executed: bool,
        redetected: bool,
        cost_after: f32,
        stops_without_progress: bool,
        params: &RearrangeParams,
    ) -> Option<StopReason> {
        if redetected {
            self.avoid.tabu.clear();
        }
        if is_tabu(executed, self.cost_now, cost_after) {
            self.avoid.tabu.push(u);
        }
        self.cost_now = cost_after;
        let stalled = stops_without_progress
            && executed
            && self.progress.stalled(cost_after, redetected, params)
            && !params.goal_reached(cost_after);
        stalled.then_some(StopReason::NoProgress)
    }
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
#[derive(Debug, Clone)]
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

    fn planned(push: [f32; 4], predicted_cost: f32) -> PlannedPush {
        PlannedPush { push, predicted_cost, current_cost: 0.0, considered: Vec::new(), planning_s: 0.0 }
    }

    #[test]
    fn unreachable_pushes_are_replanned_within_the_budget_and_remembered_where_they_failed() {
        let mut state = LoopState::new(100.0);
        let u = [0.0, 0.0, 0.1, 0.0];
        // Two replans allowed: the first two failures plan again (and the
        // push is tabu), the third is recorded as not executed; every
        // failure's place is kept.
        assert!(state.unreachable(u, [0.5, 0.1], 2));
        assert!(state.unreachable(u, [0.6, 0.2], 2));
        assert!(!state.unreachable(u, [0.7, 0.3], 2));
        assert_eq!(state.avoid.unreachable_xy, vec![[0.5, 0.1], [0.6, 0.2], [0.7, 0.3]]);
        assert_eq!(state.avoid.tabu.len(), 2);
        assert!(state.avoid.presumed_unreachable([0.51, 0.1]) && !state.avoid.presumed_unreachable([0.0, 0.0]));
        // A push recorded as not executed is tabu too, and never stalls.
        let params = RearrangeParams::default();
        assert_eq!(state.after_push(u, false, false, 100.0, true, &params), None);
        assert_eq!(state.avoid.tabu.len(), 3);
        // A re-detection clears the tabu pushes; a push that lowered the
        // cost by more than 1 % is not tabu.
        assert_eq!(state.after_push(u, true, true, 50.0, true, &params), None);
        assert!(state.avoid.tabu.is_empty());
        assert_eq!(state.cost_now(), 50.0);
    }

    /// The attempts: a plan promising too little is re-planned with a wider
    /// σ and its own seed, `patience` times, then the loop gives up; the
    /// goal stops it before planning.
    #[test]
    fn next_replans_stalls_wider_then_gives_up_and_stops_at_the_goal() {
        let params = RearrangeParams::default();
        let mut state = LoopState::new(1000.0);
        let mut seen = Vec::new();
        let next = state
            .next(&params, 0, StopReason::NoImprovement, |planner, _| {
                seen.push((planner.seed, planner.sigma_m));
                Ok(Some(planned([0.0; 4], 999.5)))
            })
            .unwrap();
        assert!(matches!(next, Next::Stop(StopReason::NoImprovement)));
        assert_eq!(seen.len(), params.patience + 1);
        for (k, (seed, sigma)) in seen.iter().enumerate() {
            assert_eq!(*seed, params.planner.seed + k as u64);
            assert!((sigma - params.planner.sigma_m * (1 + k) as f32).abs() < 1e-6);
        }
        let next = state.next(&params, 0, StopReason::NoImprovement, |_, _| Ok(Some(planned([1.0; 4], 10.0)))).unwrap();
        assert!(matches!(next, Next::Push(p) if p.push == [1.0; 4]));
        let mut done = LoopState::new(0.0);
        let next = done.next(&params, 0, StopReason::NoImprovement, |_, _| Ok(None)).unwrap();
        assert!(matches!(next, Next::Stop(StopReason::GoalReached)));
        let next = state.next(&params, params.push_budget, StopReason::NoImprovement, |_, _| Ok(None)).unwrap();
        assert!(matches!(next, Next::Stop(StopReason::BudgetSpent)));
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
