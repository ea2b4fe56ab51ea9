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
//! A plan whose pusher would touch no object ([`super::contact`]) is
//! rejected before the arm moves: it is tabu, the next plan searches wider
//! (as after a stall, without spending the patience; at most
//! `contact_replans` in a row) and it is counted apart from the pushes. The goal is
//! reached when the cost's RMS error is below `stop_rms_px`, or the cost is
//! within `floor_margin_px²` of the floor perception leaves
//! ([`super::goal_floor`]). Near it (`c − c_floor ≤ fine.within_px²`) the
//! object tasks plan finer pushes: `σ` scaled down ([`super::FinePushes`]).
//! The loop makes at most `3 · push_budget + patience` attempts.

use d3fields_core::record::Recorder;
use d3fields_core::{Field, View};
use sim_rapier::{Push, PushReport, Scene, SimError};

use super::avoidance::Avoidance;
use super::log::log_plan;
use super::object_count::object_count;
use super::params::RearrangeParams;
use super::planner::{PlannedPush, PlannerParams};
use super::report::{IDLE_PUSH_M, PushRecord, StopReason};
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
    /// Plans rejected for touching nothing.
    pub(super) rejected_plans: usize,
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
    // The debris region's cost has no floor, and its sweeps are long by
    // design: no fine pushes.
    let mut state = LoopState::new(initial_cost, 0.0).without_fine_pushes();
    let stop = loop {
        let plan = match state.next(
            params,
            pushes.len(),
            T::NOTHING_TO_PROPOSE,
            |planner, avoid| room.plan(scene, planner, avoid),
            // Debris sweeps are not checked for contact: they aim at pieces
            // outside the region, re-sampled on every frame (issue 39
            // leaves debris for later).
            |_| f32::INFINITY,
        )? {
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
        let pushed = Pushed { executed, redetected: after.redetected, cost_after, floor_after: 0.0, moved_m: None };
        let stalled = state.after_push(u, pushed, T::STOPS_WITHOUT_PROGRESS, params);
        pushes.push(PushRecord {
            push: u,
            cost_before,
            predicted_cost: plan.predicted_cost,
            cost_after,
            error_before_m,
            error_after_m: room.error_m(scene)?,
            tracking_error_m: after.tracking_error_m,
            moved_m: None,
            cost_floor: 0.0,
            redetected: after.redetected,
            executed,
            planning_s: plan.planning_s,
        });
        if let Some(stop) = stalled {
            break stop;
        }
    };
    let final_cost = state.cost_now();
    Ok(LoopOutcome { pushes, stop, final_cost, rejected_plans: state.rejected_plans(), avoid: state.avoid })
}

/// How far a push moved the keypoints from `before` to `after` (both `N × 3`,
/// flattened; keypoint `j` on object `object_of[j]`): over objects, the
/// largest mean displacement of an object's keypoints, metres (0 with no
/// keypoints).
pub(super) fn moved_m(before: &[f32], after: &[f32], object_of: &[usize]) -> f64 {
    let objects = object_count(object_of);
    let mut sums = vec![(0.0f64, 0usize); objects];
    for ((a, b), &o) in before.chunks_exact(3).zip(after.chunks_exact(3)).zip(object_of) {
        let d = a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum::<f64>().sqrt();
        sums[o].0 += d;
        sums[o].1 += 1;
    }
    sums.iter().filter(|(_, n)| *n > 0).map(|(s, n)| s / *n as f64).fold(0.0, f64::max)
}

/// What re-observing after a recorded push measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Pushed {
    /// Whether the arm executed it.
    pub(super) executed: bool,
    /// Whether the keypoints were re-detected (fresh ones).
    pub(super) redetected: bool,
    /// The goal cost after it (pixels²).
    pub(super) cost_after: f32,
    /// The floor of the goal cost after it (pixels²; 0 where there is none).
    pub(super) floor_after: f32,
    /// How far it moved the tracked keypoints ([`moved_m`]), metres, where
    /// the loop tracks them.
    pub(super) moved_m: Option<f64>,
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
/// places the arm failed to reach, the plans rejected for touching nothing,
/// and the goal cost and its floor now.
#[derive(Debug, Clone)]
pub(super) struct LoopState {
    attempt: usize,
    stalls: usize,
    unreachable: usize,
    rejected: usize,
    rejected_in_a_row: usize,
    progress: MeasuredProgress,
    /// The tabu pushes and the places the arm failed to reach.
    pub(super) avoid: Avoidance,
    cost_now: f32,
    floor_now: f32,
    fine_pushes: bool,
}

impl LoopState {
    /// Before the first push, at a goal cost of `initial_cost` over a floor
    /// of `initial_floor` ([`super::goal_floor`]; 0 where there is none).
    pub(super) fn new(initial_cost: f32, initial_floor: f32) -> Self {
        Self {
            attempt: 0,
            stalls: 0,
            unreachable: 0,
            rejected: 0,
            rejected_in_a_row: 0,
            progress: MeasuredProgress::new(initial_cost),
            avoid: Avoidance::new(),
            cost_now: initial_cost,
            floor_now: initial_floor,
            fine_pushes: true,
        }
    }

    /// This state planning every push with the full search, whatever
    /// [`RearrangeParams::fine`] says.
    pub(super) fn without_fine_pushes(self) -> Self {
        Self { fine_pushes: false, ..self }
    }

    /// The goal cost now (pixels², mean over keypoints).
    pub(super) fn cost_now(&self) -> f32 {
        self.cost_now
    }

    /// The floor of the goal cost now (pixels²; [`super::goal_floor`]).
    pub(super) fn floor_now(&self) -> f32 {
        self.floor_now
    }

    /// How many plans were rejected for touching nothing.
    pub(super) fn rejected_plans(&self) -> usize {
        self.rejected
    }

    /// Plans until a push is worth executing or the loop stops, after
    /// `pushes_done` recorded pushes: the budget (`3 · push_budget +
    /// patience` attempts, `push_budget` pushes), the goal, nothing to
    /// propose (`nothing`), or too many stalls. `plan` plans one attempt
    /// with that attempt's planner, avoiding what the loop avoids;
    /// `contact_m` gives a push's deepest contact with the objects, and a
    /// plan below [`RearrangeParams::min_contact_m`] is rejected (tabu, the
    /// next search wider, counted in [`Self::rejected_plans`]; more than
    /// [`RearrangeParams::contact_replans`] in a row stop).
    pub(super) fn next(
        &mut self,
        params: &RearrangeParams,
        pushes_done: usize,
        nothing: StopReason,
        mut plan: impl FnMut(PlannerParams, &Avoidance) -> Result<Option<PlannedPush>>,
        contact_m: impl Fn([f32; 4]) -> f32,
    ) -> Result<Next> {
        loop {
            if self.attempt >= 3 * params.push_budget + params.patience || pushes_done >= params.push_budget {
                return Ok(Next::Stop(StopReason::BudgetSpent));
            }
            if params.goal_reached(self.cost_now, self.floor_now) {
                return Ok(Next::Stop(StopReason::GoalReached));
            }
            let near = self.fine_pushes && params.fine.applies(self.cost_now, self.floor_now);
            let sigma_scale = if near { params.fine.sigma_scale } else { 1.0 };
            let planner = attempt_planner(params, self.attempt, self.stalls + self.rejected_in_a_row, sigma_scale);
            self.attempt += 1;
            let Some(planned) = plan(planner, &self.avoid)? else {
                return Ok(Next::Stop(nothing));
            };
            let stalls_before = self.stalls;
            let touches = |u| params.min_contact_m < 0.0 || contact_m(u) >= params.min_contact_m;
            match judge_plan(planned.predicted_cost, self.cost_now, &mut self.stalls, params) {
                PlanVerdict::Execute if !touches(planned.push) => {
                    self.rejected += 1;
                    self.rejected_in_a_row += 1;
                    self.avoid.tabu.push(planned.push);
                    self.stalls = stalls_before;
                    if self.rejected_in_a_row > params.contact_replans {
                        return Ok(Next::Stop(StopReason::NoImprovement));
                    }
                }
                PlanVerdict::Execute => {
                    self.rejected_in_a_row = 0;
                    return Ok(Next::Push(planned));
                }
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

    /// Push `u` was recorded and re-observed (`after`): updates the tabu
    /// pushes and the progress, and says whether the loop stops for
    /// [`StopReason::NoProgress`] (only when `stops_without_progress`).
    pub(super) fn after_push(
        &mut self,
        u: [f32; 4],
        after: Pushed,
        stops_without_progress: bool,
        params: &RearrangeParams,
    ) -> Option<StopReason> {
        let Pushed { executed, redetected, cost_after, floor_after, moved_m } = after;
        if redetected {
            self.avoid.tabu.clear();
        }
        if is_tabu(executed, self.cost_now, cost_after, moved_m) {
            self.avoid.tabu.push(u);
        }
        self.cost_now = cost_after;
        self.floor_now = floor_after;
        let stalled = stops_without_progress
            && executed
            && self.progress.stalled(cost_after, redetected, params)
            && !params.goal_reached(cost_after, floor_after);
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
/// stalls)`) before giving up, times `sigma_scale` (near the goal,
/// [`super::FinePushes`]'s; 1 elsewhere).
fn attempt_planner(params: &RearrangeParams, k: usize, stalls: usize, sigma_scale: f32) -> PlannerParams {
    PlannerParams {
        seed: params.planner.seed.wrapping_add(k as u64),
        sigma_m: params.planner.sigma_m * (1.0 + stalls as f32) * sigma_scale,
        ..params.planner.clone()
    }
}

/// Whether a push showed the model wrong where it was planned — it was not
/// executed, changed the cost by less than 1 %, or moved the keypoints less
/// than [`IDLE_PUSH_M`] (an idle push) — so later plans avoid it.
fn is_tabu(executed: bool, cost_before: f32, cost_after: f32, moved_m: Option<f64>) -> bool {
    !executed || (cost_after - cost_before).abs() < 0.01 * cost_before || moved_m.is_some_and(|m| m < IDLE_PUSH_M)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pushed(executed: bool, redetected: bool, cost_after: f32) -> Pushed {
        Pushed { executed, redetected, cost_after, floor_after: 0.0, moved_m: None }
    }

    fn planned(push: [f32; 4], predicted_cost: f32) -> PlannedPush {
        PlannedPush { push, predicted_cost, current_cost: 0.0, considered: Vec::new(), planning_s: 0.0 }
    }

    #[test]
    fn unreachable_pushes_are_replanned_within_the_budget_and_remembered_where_they_failed() {
        let mut state = LoopState::new(100.0, 0.0);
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
        assert_eq!(state.after_push(u, pushed(false, false, 100.0), true, &params), None);
        assert_eq!(state.avoid.tabu.len(), 3);
        // A re-detection clears the tabu pushes; a push that lowered the
        // cost by more than 1 % is not tabu.
        assert_eq!(state.after_push(u, pushed(true, true, 50.0), true, &params), None);
        assert!(state.avoid.tabu.is_empty());
        assert_eq!(state.cost_now(), 50.0);
        // A push that lowered the cost but moved the keypoints 1 mm (an idle
        // push) is tabu; 3 mm is not.
        let idle = Pushed { moved_m: Some(0.001), ..pushed(true, false, 40.0) };
        assert_eq!(state.after_push(u, idle, true, &params), None);
        assert_eq!(state.avoid.tabu.len(), 1);
        let moving = Pushed { moved_m: Some(0.003), ..pushed(true, false, 30.0) };
        assert_eq!(state.after_push(u, moving, true, &params), None);
        assert_eq!(state.avoid.tabu.len(), 1);
    }

    /// The attempts: a plan promising too little is re-planned with a wider
    /// σ and its own seed, `patience` times, then the loop gives up; the
    /// goal stops it before planning.
    #[test]
    fn next_replans_stalls_wider_then_gives_up_and_stops_at_the_goal() {
        let params = RearrangeParams::default();
        let mut state = LoopState::new(1000.0, 0.0);
        let mut seen = Vec::new();
        let next = state
            .next(
                &params,
                0,
                StopReason::NoImprovement,
                |planner, _| {
                    seen.push((planner.seed, planner.sigma_m));
                    Ok(Some(planned([0.0; 4], 999.5)))
                },
                |_| f32::INFINITY,
            )
            .unwrap();
        assert!(matches!(next, Next::Stop(StopReason::NoImprovement)));
        assert_eq!(seen.len(), params.patience + 1);
        for (k, (seed, sigma)) in seen.iter().enumerate() {
            assert_eq!(*seed, params.planner.seed + k as u64);
            assert!((sigma - params.planner.sigma_m * (1 + k) as f32).abs() < 1e-6);
        }
        let next = state
            .next(&params, 0, StopReason::NoImprovement, |_, _| Ok(Some(planned([1.0; 4], 10.0))), |_| f32::INFINITY)
            .unwrap();
        assert!(matches!(next, Next::Push(p) if p.push == [1.0; 4]));
        let mut done = LoopState::new(0.0, 0.0);
        let next = done.next(&params, 0, StopReason::NoImprovement, |_, _| Ok(None), |_| f32::INFINITY).unwrap();
        assert!(matches!(next, Next::Stop(StopReason::GoalReached)));
        let next = state
            .next(&params, params.push_budget, StopReason::NoImprovement, |_, _| Ok(None), |_| f32::INFINITY)
            .unwrap();
        assert!(matches!(next, Next::Stop(StopReason::BudgetSpent)));
    }

    /// Near the goal (what is left above the floor within `fine.within_px`)
    /// the planner's σ is scaled down; far from it, or in a loop without
    /// fine pushes (debris), the full search.
    #[test]
    fn pushes_near_the_goal_are_planned_finer() {
        let params = RearrangeParams::default();
        let f = params.fine;
        let within = f.within_px * f.within_px;
        let planner_at = |state: LoopState| {
            let mut state = state;
            let mut seen = None;
            state
                .next(
                    &params,
                    0,
                    StopReason::NoImprovement,
                    |planner, _| {
                        seen = Some(planner.sigma_m);
                        Ok(Some(planned([0.0; 4], 0.0)))
                    },
                    |_| f32::INFINITY,
                )
                .unwrap();
            seen.unwrap()
        };
        let s = params.planner.sigma_m;
        // Above the goal's margin, but within the fine band, of a floor of 400 px².
        let near = LoopState::new(400.0 + within - 1.0, 400.0);
        assert!(!params.goal_reached(400.0 + within - 1.0, 400.0));
        assert_eq!(planner_at(near.clone()), s * f.sigma_scale);
        assert_eq!(planner_at(near.without_fine_pushes()), s);
        assert_eq!(planner_at(LoopState::new(400.0 + within + 1.0, 400.0)), s);
        assert!(f.sigma_scale < 1.0);
    }

    /// A plan that touches nothing is rejected before the arm moves: it is
    /// tabu, counted, and the next plan is wider, as after a stall, but the
    /// patience is not spent; `contact_replans + 1` in a row give up. The goal is reached below `stop_rms_px²` or within
    /// `floor_margin_px²` of the floor.
    #[test]
    fn plans_touching_nothing_are_rejected_and_the_goal_is_measured_from_the_floor() {
        let params = RearrangeParams::default();
        let mut state = LoopState::new(1000.0, 0.0);
        let (mut sigmas, mut k) = (Vec::new(), 0.0f32);
        // The first two plans reach 1 mm into an object (below the 3 mm
        // margin), the third 5 mm.
        let next = state
            .next(
                &params,
                0,
                StopReason::NoImprovement,
                |planner, _| {
                    sigmas.push(planner.sigma_m);
                    k += 1.0;
                    Ok(Some(planned([k, 0.0, 0.0, 0.0], 500.0)))
                },
                |u| if u[0] < 3.0 { 0.001 } else { 0.005 },
            )
            .unwrap();
        assert!(matches!(next, Next::Push(p) if p.push[0] == 3.0));
        assert_eq!(state.rejected_plans(), 2);
        assert_eq!(state.avoid.tabu, vec![[1.0, 0.0, 0.0, 0.0], [2.0, 0.0, 0.0, 0.0]]);
        let s = params.planner.sigma_m;
        assert!(sigmas.iter().zip([s, 2.0 * s, 3.0 * s]).all(|(a, b)| (a - b).abs() < 1e-7), "{sigmas:?}");
        // Every plan touching nothing: contact_replans + 1 rejections give up.
        let mut never = LoopState::new(1000.0, 0.0);
        let next = never
            .next(&params, 0, StopReason::NoImprovement, |_, _| Ok(Some(planned([0.0; 4], 500.0))), |_| f32::NAN)
            .unwrap();
        assert!(matches!(next, Next::Stop(StopReason::NoImprovement)));
        assert_eq!(never.rejected_plans(), params.contact_replans + 1);
        // `patience` stalls, then rejections: the patience is not spent by
        // them, and the plan after is executed (searched 1 + patience + 2
        // times wider).
        let mut patient = LoopState::new(1000.0, 0.0);
        let (mut calls, mut sigmas) = (0usize, Vec::new());
        let next = patient
            .next(
                &params,
                0,
                StopReason::NoImprovement,
                |planner, _| {
                    calls += 1;
                    sigmas.push(planner.sigma_m);
                    let predicted = if calls <= params.patience { 999.5 } else { 500.0 };
                    Ok(Some(planned([calls as f32, 0.0, 0.0, 0.0], predicted)))
                },
                |u| if u[0] <= (params.patience + 2) as f32 { 0.0 } else { 0.005 },
            )
            .unwrap();
        assert!(matches!(next, Next::Push(p) if p.push[0] == (params.patience + 3) as f32));
        assert_eq!(patient.rejected_plans(), 2);
        let widest = params.planner.sigma_m * (params.patience + 3) as f32;
        assert!((sigmas.last().unwrap() - widest).abs() < 1e-7, "{sigmas:?}");
        // A negative margin turns the check off.
        let off = RearrangeParams { min_contact_m: -1.0, ..RearrangeParams::default() };
        let mut unchecked = LoopState::new(1000.0, 0.0);
        let next = unchecked
            .next(&off, 0, StopReason::NoImprovement, |_, _| Ok(Some(planned([0.0; 4], 500.0))), |_| f32::NAN)
            .unwrap();
        assert!(matches!(next, Next::Push(_)));
        // A cost of 280 px² is 17 px RMS, far from an absolute 8 px, but
        // within 6² of a floor of 250: the goal is reached; 290 is not.
        assert!(!params.goal_reached(280.0, 0.0) && params.goal_reached(280.0, 250.0));
        assert!(!params.goal_reached(290.0, 250.0));
        assert!(params.goal_reached(64.0, 0.0) && !params.goal_reached(64.5, 0.0));
        let mut near = LoopState::new(280.0, 250.0);
        let next = near.next(&params, 0, StopReason::NoImprovement, |_, _| Ok(None), |_| 1.0).unwrap();
        assert!(matches!(next, Next::Stop(StopReason::GoalReached)));
    }

    #[test]
    fn the_motion_of_a_push_is_the_largest_mean_motion_of_an_object() {
        // Object 0 does not move; object 1's two keypoints move 3 mm and 1 mm.
        let before = [0.0f32, 0.0, 0.0, 0.1, 0.0, 0.0, 0.2, 0.0, 0.0, 0.3, 0.0, 0.0];
        let after = [0.0f32, 0.0, 0.0, 0.1, 0.0, 0.0, 0.2, 0.003, 0.0, 0.3, 0.0, 0.001];
        assert!((moved_m(&before, &after, &[0, 0, 1, 1]) - 0.002).abs() < 1e-6);
        assert_eq!(moved_m(&before, &before, &[0, 0, 1, 1]), 0.0);
        assert_eq!(moved_m(&[], &[], &[]), 0.0);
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
