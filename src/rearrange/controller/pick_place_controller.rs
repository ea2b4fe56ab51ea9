//! The pick-and-place loop as a controller: the same views in, a
//! [`Decision::PickPlace`] out.
//!
//! 1. First frame: the objects (the views' ids, or a segmenter's associated
//!    across views), keypoints sampled on each, and the assignment of
//!    objects to goal instances: for every object and every goal instance of
//!    its class, the Eq. 7/8 cost of the object's keypoints against that
//!    instance alone; the minimum-cost assignment
//!    ([`d3fields_core::assignment`]) decides (objects of a class with no
//!    goal instance left stay where they are). Each object's goal cost is
//!    then Eq. 8 against its assigned instance.
//! 2. Every decision: among the objects of the first goal image that still
//!    has one (a task given as several images is done image by image), the
//!    object with the largest goal error above `done_rms_px`; its grasp and
//!    place pose ([`super::super::placement`]). An object whose grasp lies
//!    outside the workspace box by more than [`GRASP_SLACK_M`] (counted as
//!    an unreachable attempt), whose plan moves it less than `min_move_m`,
//!    or whose plan is predicted to gain less than `min_improvement`, is
//!    left this round. The opening to approach with is the object's width
//!    across the fingers and a clearance, at most the gripper's stroke.
//! 3. A report of `Unreachable` is answered once with the same grasp, the
//!    gripper turned half a turn; a second one leaves the object this round.
//! 4. After a place (or a drop, or a missed grasp), the moved object's
//!    keypoints are predicted by the rigid motion the plan made (a miss
//!    leaves them), then tracked into the new frame; a track that no longer
//!    sits on its object is re-detected and the assignment re-solved. The
//!    frames streamed during a pick-and-place are not needed: the prediction
//!    starts the tracker.
//! 5. Done when every object is done (`goal_reached`; `no_improvement` when
//!    one was left unplanned), or the budget is spent.

use std::time::Instant;

use d3fields_core::keypoints::{KeypointParams, Keypoints, sample_keypoints};
use d3fields_core::tracking::Tracker;

use super::super::goal::GoalView;
use super::super::goal_assignment::{GoalInstance, GoalPlan};
use super::super::params::{PickPlaceTaskParams, RearrangeParams};
use super::super::perception::{Perceived, Perception, on_instance_fraction};
use super::super::placement::{Grasp, Placement, SupportMap, grasp_from_keypoints, plan_placement};
use super::super::report::StopReason;
use super::super::step::moved_m;
use super::decision::{Decision, awaiting_report, not_observed};
use super::history::{ControllerStep, Observed};
use super::keypoint_sets::{concat, object_of_keypoints, tracked_points};
use super::observation::{CameraView, Ids, Observation, Outcome, match_report};
use super::workspace::WorkspaceBox;
use crate::error::{Error, Result};

/// A grasp may lie this far outside the workspace box's `x`–`y` rectangle,
/// metres: the box bounds the places, where the gripper must also carry the
/// object, and an object near its edge can have its grasp point just past
/// it. Beyond that the arm folds into the object.
pub const GRASP_SLACK_M: f64 = 0.03;

/// The clearance added to each side of an object's width across the fingers
/// for the opening to approach with, metres.
const OPENING_CLEARANCE_M: f64 = 0.01;

/// The support map covers the box and this much around it, metres.
const SUPPORT_MARGIN_M: f32 = 0.15;

/// The pick-and-place loop (see the module documentation).
pub(super) struct PlaceLoop {
    tracking: Option<PlaceTracking>,
    pending: Option<PlannedPlace>,
    /// After an unreachable first try: the same pick-and-place, turned.
    retry: Option<PlannedPlace>,
    next_id: u64,
    stopped: Option<StopReason>,
    history: Vec<ControllerStep>,
    redetections: usize,
    unreachable: usize,
    cost_now: f32,
}

/// What the loop keeps of the objects between calls.
struct PlaceTracking {
    perception: Perception,
    /// The last frame taken in (its depth and labels give the support map).
    obs: Perceived,
    keypoints: Vec<Keypoints>,
    /// The keypoints concatenated, flattened `N × 3`, base frame, metres.
    state: Vec<f32>,
    /// For each keypoint of `state`, its object's index.
    object_of: Vec<usize>,
    plan: GoalPlan,
    /// Objects left this round (done, or not plannable).
    skipped: Vec<bool>,
}

/// What the planner makes of one object.
enum Plan {
    /// Its pick-and-place.
    Place(PlannedPlace),
    /// Its grasp lies beyond the workspace box (an unreachable attempt).
    OutOfReach,
    /// Left this round: no grasp, no place, or a plan that would not move it
    /// or gain enough.
    Leave,
}

/// A planned pick-and-place awaiting its report.
#[derive(Clone)]
struct PlannedPlace {
    object: usize,
    grasp: Grasp,
    /// The gripper's turn on top of the grasp's yaw: 0, or π on the retry.
    turn_rad: f64,
    placement: Placement,
    /// The keypoints as the plan leaves them.
    placed: Vec<f32>,
    opening_m: f64,
    planning_s: f64,
}

impl PlaceLoop {
    pub(super) fn new() -> Self {
        Self {
            tracking: None,
            pending: None,
            retry: None,
            next_id: 0,
            stopped: None,
            history: Vec::new(),
            redetections: 0,
            unreachable: 0,
            cost_now: 0.0,
        }
    }

    /// Takes in an observation (see [`super::Controller::observe`]).
    pub(super) fn observe(
        &mut self,
        observation: Observation,
        goal: (&[GoalView], &[GoalInstance], &[u32]),
        ids: Ids,
        params: &RearrangeParams,
    ) -> Result<Observed> {
        let (goal_views, instances, _) = goal;
        let Some(tracking) = self.tracking.as_mut() else {
            if let Some(report) = observation.last {
                return Err(Error::InvalidArgument {
                    argument: "last",
                    reason: format!("a report for decision {}, but no decision was made yet", report.decision),
                });
            }
            return self.first(observation.views, goal, ids, params);
        };
        let pending_id = self.pending.as_ref().map(|_| self.next_id - 1);
        let Some(report) = match_report(pending_id, observation.last)? else {
            // A frame with nothing executed: the keypoints tracked into it.
            let state = tracking.state.clone();
            let (labels, tracked_in_world, _) = tracking.follow(observation.views, &state, params, None)?;
            return Ok(Observed { labels, tracked_in_world, step: None });
        };
        let Some(planned) = self.pending.take() else {
            return Err(Error::InvalidArgument { argument: "last", reason: "no decision awaits a report".into() });
        };
        let executed = match report.outcome {
            Outcome::Unreachable { .. } => {
                self.unreachable += 1;
                if planned.turn_rad == 0.0 {
                    self.retry = Some(PlannedPlace { turn_rad: std::f64::consts::PI, ..planned });
                } else {
                    tracking.skipped[planned.object] = true;
                }
                return Ok(Observed { labels: Vec::new(), tracked_in_world: tracking.state.clone(), step: None });
            }
            Outcome::Executed | Outcome::Dropped => true,
            Outcome::GraspMissed => false,
        };
        let before = tracking.state.clone();
        let predicted = if executed { planned.placed.clone() } else { tracking.state.clone() };
        // Both sets are the keypoints of the objects as they were, before a
        // re-detection gives them their objects anew.
        let object_of_before = tracking.object_of.clone();
        let (labels, tracked_in_world, lost) =
            tracking.follow(observation.views, &predicted, params, Some(self.history.len()))?;
        let moved_m = moved_m(&before, &tracked_in_world, &object_of_before);
        if lost {
            self.redetections += 1;
            tracking.plan = GoalPlan::solve(goal_views, instances, &tracking.keypoints, &tracking.perception, params)?;
        }
        let cost_after = tracking.plan.all.cost.cost(tracking.state.as_chunks::<3>().0)?;
        let (g, u) = (planned.grasp.tcp_m, planned.placement.action);
        let step = ControllerStep {
            push: [g[0] as f32, g[1] as f32, u[0], u[1]],
            cost_before: self.cost_now,
            predicted_cost: planned.placement.predicted_cost,
            cost_after,
            moved_m,
            cost_floor: 0.0,
            redetected: lost,
            executed,
            planning_s: planned.planning_s,
        };
        self.history.push(step.clone());
        self.cost_now = cost_after;
        Ok(Observed { labels, tracked_in_world, step: Some(step) })
    }

    fn first(
        &mut self,
        views: Vec<CameraView>,
        goal: (&[GoalView], &[GoalInstance], &[u32]),
        ids: Ids,
        params: &RearrangeParams,
    ) -> Result<Observed> {
        let (goal_views, instances, goal_classes) = goal;
        let (perception, obs) = Perception::first(views, ids, goal_classes, params.association, params.field)?;
        let labels = obs.labels.clone();
        if !perception.classes.iter().any(|c| goal_classes.contains(c)) {
            self.stopped = Some(StopReason::NothingToRearrange);
            return Ok(Observed { labels, tracked_in_world: Vec::new(), step: None });
        }
        let n = perception.len();
        let keypoints = (0..n).map(|j| sample(&obs, j, params, 0)).collect::<Result<Vec<_>>>()?;
        let state = concat(&keypoints);
        let plan = GoalPlan::solve(goal_views, instances, &keypoints, &perception, params)?;
        self.cost_now = plan.all.cost.cost(state.as_chunks::<3>().0)?;
        let object_of = object_of_keypoints(&keypoints);
        let tracked_in_world = state.clone();
        self.tracking =
            Some(PlaceTracking { perception, obs, keypoints, state, object_of, plan, skipped: vec![false; n] });
        Ok(Observed { labels, tracked_in_world, step: None })
    }

    /// Plans the next decision (see the module documentation).
    pub(super) fn decide(&mut self, params: &RearrangeParams, workspace: &WorkspaceBox) -> Result<Decision> {
        if let Some(reason) = self.stopped {
            return Ok(Decision::Done { reason });
        }
        let Some(tracking) = self.tracking.as_mut() else { return Err(not_observed()) };
        if self.pending.is_some() {
            return Err(awaiting_report(self.next_id - 1));
        }
        let planned = match self.retry.take() {
            Some(retry) => Some(retry),
            None => tracking.next_place(params, workspace, self.history.len(), &mut self.unreachable)?,
        };
        let Some(planned) = planned else {
            let reason = if self.history.len() >= params.pick_place.budget {
                StopReason::BudgetSpent
            } else if tracking.skipped.iter().any(|s| *s) {
                StopReason::NoImprovement
            } else {
                StopReason::GoalReached
            };
            self.stopped = Some(reason);
            return Ok(Decision::Done { reason });
        };
        let (g, u) = (planned.grasp, planned.placement.action);
        let place_m = [u[0] as f64, u[1] as f64, planned.placement.tcp_z_m];
        if !workspace.contains_xy([place_m[0], place_m[1]]) {
            return Err(Error::InvalidArgument {
                argument: "workspace",
                reason: format!("the planner left the box: place {place_m:?} (a bug; please report it)"),
            });
        }
        let id = self.next_id;
        self.next_id += 1;
        let yaw = g.yaw_rad + planned.turn_rad;
        let decision = Decision::PickPlace {
            id,
            grasp_m: g.tcp_m,
            grasp_yaw_rad: yaw,
            place_m,
            place_yaw_rad: yaw + u[2] as f64,
            opening_m: planned.opening_m,
            cost: self.cost_now,
            predicted_cost: planned.placement.predicted_cost,
            planning_s: planned.planning_s,
        };
        self.pending = Some(planned);
        Ok(decision)
    }

    pub(super) fn tracking_state(&self) -> &[f32] {
        self.tracking.as_ref().map_or(&[], |t| &t.state)
    }

    pub(super) fn object_of(&self) -> &[usize] {
        self.tracking.as_ref().map_or(&[], |t| &t.object_of)
    }

    pub(super) fn objects(&self) -> usize {
        self.tracking.as_ref().map_or(0, |t| t.perception.len())
    }

    pub(super) fn goal(&self) -> Option<&super::super::goal::Goal> {
        self.tracking.as_ref().map(|t| &t.plan.all)
    }

    pub(super) fn last_views(&self) -> &[d3fields_core::View] {
        self.tracking.as_ref().map_or(&[], |t| t.obs.field.views())
    }

    pub(super) fn cost(&self) -> f32 {
        self.cost_now
    }

    pub(super) fn history(&self) -> &[ControllerStep] {
        &self.history
    }

    pub(super) fn redetections(&self) -> usize {
        self.redetections
    }

    /// Tries that came back unreachable.
    pub(super) fn unreachable_attempts(&self) -> usize {
        self.unreachable
    }
}

impl PlaceTracking {
    /// The next object's pick-and-place, or `None` when every object is
    /// done or the budget of `steps_done` is spent; a grasp out of reach
    /// counts in `unreachable`.
    fn next_place(
        &mut self,
        params: &RearrangeParams,
        workspace: &WorkspaceBox,
        steps_done: usize,
        unreachable: &mut usize,
    ) -> Result<Option<PlannedPlace>> {
        let pp = &params.pick_place;
        let n = self.perception.len();
        if steps_done >= pp.budget {
            return Ok(None);
        }
        // Each object that cannot be planned is left, so this ends after at
        // most `n` tries.
        loop {
            let started = Instant::now();
            let errors = self.plan.per_object_rms_px(&self.state)?;
            // Goal images in order (the desk's second image after its
            // first), and within one, the object furthest from its goal.
            let open: Vec<usize> =
                (0..n).filter(|&j| !self.skipped[j] && errors[j].is_some_and(|e| e > pp.done_rms_px)).collect();
            let first_view = open.iter().filter_map(|&j| self.plan.view_of[j]).min();
            let next = open
                .into_iter()
                .filter(|&j| self.plan.view_of[j] == first_view)
                .max_by(|&a, &b| errors[a].partial_cmp(&errors[b]).unwrap_or(std::cmp::Ordering::Equal));
            let Some(j) = next else { return Ok(None) };
            match self.plan_object(j, params, workspace, steps_done)? {
                Plan::Place(mut planned) => {
                    planned.planning_s = started.elapsed().as_secs_f64();
                    return Ok(Some(planned));
                }
                Plan::OutOfReach => {
                    *unreachable += 1;
                    self.skipped[j] = true;
                }
                Plan::Leave => self.skipped[j] = true,
            }
        }
    }

    /// Object `j`'s pick-and-place (see [`Plan`]).
    fn plan_object(
        &self,
        j: usize,
        params: &RearrangeParams,
        workspace: &WorkspaceBox,
        steps_done: usize,
    ) -> Result<Plan> {
        let pp = &params.pick_place;
        let n = self.perception.len();
        let start = self.keypoints[..j].iter().map(|k| k.points_in_world.len()).sum::<usize>();
        let range = start..start + self.keypoints[j].points_in_world.len();
        let points = &self.keypoints[j].points_in_world;
        let Some(grasp) = grasp_from_keypoints(points, pp) else { return Ok(Plan::Leave) };
        let ([x0, y0, z0], [x1, y1, z1]) = (workspace.min_m, workspace.max_m);
        let (x0, x1, y0, y1) = (x0 - GRASP_SLACK_M, x1 + GRASP_SLACK_M, y0 - GRASP_SLACK_M, y1 + GRASP_SLACK_M);
        let g = grasp.tcp_m;
        if !((x0..=x1).contains(&g[0]) && (y0..=y1).contains(&g[1]) && (z0..=z1).contains(&g[2])) {
            return Ok(Plan::OutOfReach);
        }
        // The keypoints' extent overestimates the width (a segmenter's
        // noise spreads them): an object that seems wider than the stroke is
        // still tried, fully open, and the report says whether it held.
        let opening_m = (width_across(points, grasp.yaw_rad) + 2.0 * OPENING_CLEARANCE_M).min(pp.stroke_m);
        let bounds = pp.reach_xy_m.map(|[lo, hi]| [lo - SUPPORT_MARGIN_M, hi + SUPPORT_MARGIN_M]);
        let support = SupportMap::from_observation(&self.obs, j as u16 + 1, n as u16 + 1, bounds);
        let goal_j = self.plan.per_object[j].as_ref().unwrap_or(&self.plan.all);
        let seed = params.keypoints.seed ^ ((steps_done as u64 + 1) | (j as u64) << 32);
        let Some(placement) = plan_placement(&self.state, range.clone(), &grasp, goal_j, &support, pp, seed)? else {
            return Ok(Plan::Leave);
        };
        // A plan that moves no keypoint of the object by `min_move_m`, or
        // is predicted to do no better than leaving it, is not executed:
        // the object is done.
        let cost_j = goal_j.cost.cost(self.state.as_chunks::<3>().0)?;
        let u = placement.action;
        let placed = placement.predict(&self.state, range.clone());
        let tcp_moves_m = (u[0] as f64 - g[0]).hypot(u[1] as f64 - g[1]);
        let small = largest_planar_move_m(&self.state, &placed, range) < pp.min_move_m
            || (tcp_moves_m < pp.min_move_m && (u[2] as f64).abs() < pp.min_turn_rad);
        if small || placement.predicted_cost >= (1.0 - params.min_improvement) * cost_j {
            return Ok(Plan::Leave);
        }
        Ok(Plan::Place(PlannedPlace { object: j, grasp, turn_rad: 0.0, placement, placed, opening_m, planning_s: 0.0 }))
    }

    /// Tracks the keypoints, started at `predicted` (flattened `N × 3`), into
    /// the frame `views` (`steps_done` recorded before it; `None`: nothing
    /// executed, no re-detection). A track that no longer sits on its object
    /// is sampled afresh; an object the views no longer show (hidden, e.g.
    /// under the parked arm) keeps its tracked keypoints. Returns the labels
    /// read, the tracked keypoints before any re-detection and whether a
    /// track was re-detected (then the goal must be solved again).
    fn follow(
        &mut self,
        views: Vec<CameraView>,
        predicted: &[f32],
        params: &RearrangeParams,
        steps_done: Option<usize>,
    ) -> Result<(Vec<Vec<u16>>, Vec<f32>, bool)> {
        let mut at = 0;
        for k in self.keypoints.iter_mut() {
            let len = k.points_in_world.len();
            k.points_in_world = predicted[3 * at..3 * (at + len)].chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            at += len;
        }
        let predicted_tracks: Vec<Vec<[f32; 3]>> = self.keypoints.iter().map(|k| k.points_in_world.clone()).collect();
        let obs = self.perception.observe(views, &predicted_tracks)?;
        let mut tracker = Tracker::new(params.tracker);
        for k in &self.keypoints {
            tracker.add(k.clone())?;
        }
        tracker.step(&obs.field)?;
        let tracked = tracked_points(&tracker);
        let mut lost = false;
        for (i, track) in tracker.tracks().iter().enumerate() {
            self.keypoints[i].points_in_world = track.points_in_world.clone();
            let Some(done) = steps_done else { continue };
            let frac = on_instance_fraction(&obs.field, &track.points_in_world, i + 1)?;
            if frac < params.redetect_below
                && let Ok(fresh) = sample(&obs, i, params, 1000 * (done as u64 + 1))
            {
                self.keypoints[i] = fresh;
                lost = true;
            }
        }
        self.state = concat(&self.keypoints);
        if lost {
            self.object_of = object_of_keypoints(&self.keypoints);
        }
        let labels = obs.labels.clone();
        self.obs = obs;
        Ok((labels, tracked, lost))
    }
}

/// The settings' pick-and-place part with its place box the workspace's.
pub(super) fn placed_in(pp: &mut PickPlaceTaskParams, workspace: &WorkspaceBox) {
    pp.reach_xy_m = workspace.push_area_m();
}

/// Object `j`'s keypoints, sampled on its label in `obs`.
fn sample(obs: &Perceived, j: usize, params: &RearrangeParams, salt: u64) -> Result<Keypoints> {
    Ok(sample_keypoints(
        &obs.field,
        j + 1,
        params.keypoint_bounds_m,
        &KeypointParams { seed: params.keypoints.seed + j as u64 + salt, ..params.keypoints },
    )?)
}

/// The extent of `points` across the fingers of a gripper whose tool `x`
/// axis is at `yaw_rad` (the fingers close across it, along the tool `y`
/// axis `(−sin ψ, cos ψ)`), metres.
fn width_across(points: &[[f32; 3]], yaw_rad: f64) -> f64 {
    let (s, c) = yaw_rad.sin_cos();
    let along = points.iter().map(|p| -s * p[0] as f64 + c * p[1] as f64);
    let (lo, hi) = along.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if hi >= lo { hi - lo } else { 0.0 }
}

/// The largest distance on the table between keypoints `range` of `before`
/// and of `after` (both flattened `N × 3`), metres.
fn largest_planar_move_m(before: &[f32], after: &[f32], range: std::ops::Range<usize>) -> f64 {
    range
        .map(|k| f64::from(after[3 * k] - before[3 * k]).hypot(f64::from(after[3 * k + 1] - before[3 * k + 1])))
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_turn_in_place_moves_the_keypoints_far_from_the_turn_axis() {
        // Keypoints 1 and 5 cm from the z axis, turned by ψ about it: the far
        // one moves 2 · 5 cm · sin(ψ/2), the near one a fifth of that; a
        // lift does not count, nor do keypoints outside the range.
        let before = [0.01, 0.0, 0.0, 0.05, 0.0, 0.0, 1.0, 1.0, 1.0];
        let turned = |psi: f32| {
            let (s, c) = psi.sin_cos();
            [0.01 * c, 0.01 * s, 0.1, 0.05 * c, 0.05 * s, 0.1, 9.0, 9.0, 9.0]
        };
        let moved = |psi: f32| largest_planar_move_m(&before, &turned(psi), 0..2);
        assert!((moved(0.1) - 0.1 * (0.05f64).sin()).abs() < 1e-6, "{}", moved(0.1));
        assert!(moved(0.1) < 0.01 && moved(0.3) > 0.01);
        assert_eq!(largest_planar_move_m(&before, &before, 0..3), 0.0);
    }

    #[test]
    fn the_width_across_the_fingers_is_the_extent_along_the_tool_y_axis() {
        // A 10 × 4 cm rectangle's corners along x: gripped across (yaw 0,
        // fingers along y) it is 4 cm wide, turned a quarter (fingers along
        // x) 10 cm, and at 45° the corners' spread along (−sin, cos).
        let corners = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.04, 0.0], [0.1, 0.04, 0.0]];
        assert!((width_across(&corners, 0.0) - 0.04).abs() < 1e-7);
        assert!((width_across(&corners, std::f64::consts::FRAC_PI_2) - 0.1).abs() < 1e-7);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((width_across(&corners, std::f64::consts::FRAC_PI_4) - (0.1 * h + 0.04 * h)).abs() < 1e-7);
        assert_eq!(width_across(&[], 0.0), 0.0);
    }
}
