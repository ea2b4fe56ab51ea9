//! What a rearrangement reports: per push ([`PushRecord`]), why it stopped
//! ([`StopReason`]) and the whole episode ([`EpisodeReport`]).

use sim_rapier::Rendering;

use super::task::Task;

/// What one push of the loop did.
#[derive(Debug, Clone, PartialEq)]
pub struct PushRecord {
    /// `[sx, sy, ex, ey]`, world, metres.
    pub push: [f32; 4],
    /// Goal cost before the push (pixels², mean over keypoints).
    pub cost_before: f32,
    /// The model's prediction of the cost after it (with penalties).
    pub predicted_cost: f32,
    /// Goal cost after it, from the tracked keypoints.
    pub cost_after: f32,
    /// Ground-truth mean keypoint error before the push, metres.
    pub error_before_m: f64,
    /// Ground-truth mean keypoint error after it, metres.
    pub error_after_m: f64,
    /// After it, the mean distance between the tracked keypoints and where
    /// the simulator's true poses put them (each keypoint fixed in its
    /// object's frame at the first frame), metres: large values mean the
    /// tracker lost the object, not that the plan was bad. Measured before
    /// any re-detection. 0 for debris, whose keypoints are sampled afresh on
    /// every frame.
    pub tracking_error_m: f64,
    /// How far the push moved the tracked keypoints: over objects, the
    /// largest mean displacement of an object's keypoints from before the
    /// push to after it (before any re-detection), metres. `None` for
    /// debris (its keypoints are sampled afresh on every frame) and
    /// pick-and-place. Below [`IDLE_PUSH_M`] the push is idle.
    pub moved_m: Option<f64>,
    /// After it, the goal cost's floor that perception leaves (pixels²;
    /// `goal_floor.rs`); 0 where there is none (debris, pick-and-place).
    pub cost_floor: f32,
    /// Whether a lost track was re-detected after this push.
    pub redetected: bool,
    /// Whether the arm could execute it (false: unreachable, nothing moved;
    /// an unreachable plan is normally replanned and not recorded).
    pub executed: bool,
    /// Planning wall time, seconds.
    pub planning_s: f64,
}

/// An executed push that moved the tracked keypoints less than this is idle
/// ([`PushRecord::moved_m`]), metres.
pub const IDLE_PUSH_M: f64 = 0.002;

/// Why the loop stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// The goal cost fell below the threshold.
    GoalReached,
    /// No push was predicted to improve the cost enough, or there was none
    /// to propose (the goal matches put every object within 5 mm and 2° of
    /// its goal pose, or too few of its keypoints matched the goal).
    NoImprovement,
    /// The push budget was spent.
    BudgetSpent,
    /// [`RearrangeParams::no_progress_pushes`](super::RearrangeParams::no_progress_pushes) executed pushes in a row did
    /// not lower the measured cost.
    NoProgress,
    /// The first frame showed no object of the goal's classes.
    NothingToRearrange,
}

impl StopReason {
    /// Every reason.
    pub const ALL: [StopReason; 5] = [
        StopReason::GoalReached,
        StopReason::NoImprovement,
        StopReason::BudgetSpent,
        StopReason::NoProgress,
        StopReason::NothingToRearrange,
    ];

    /// The reason of [`StopReason::name`] `name`, if there is one.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|r| r.name() == name)
    }

    /// A short name.
    pub fn name(self) -> &'static str {
        match self {
            StopReason::GoalReached => "goal_reached",
            StopReason::NoImprovement => "no_improvement",
            StopReason::BudgetSpent => "budget_spent",
            StopReason::NoProgress => "no_progress",
            StopReason::NothingToRearrange => "nothing_to_rearrange",
        }
    }
}

/// The outcome of one rearrangement.
#[derive(Debug, Clone)]
pub struct EpisodeReport {
    /// The task.
    pub task: Task,
    /// Its seed.
    pub seed: u64,
    /// `gnn` or `sim`.
    pub dynamics: &'static str,
    /// Ground-truth mean keypoint error at the start, metres (debris: the
    /// pieces' mean distance outside the goal region).
    pub initial_error_m: f64,
    /// … at the end, metres.
    pub final_error_m: f64,
    /// Per object, the final error, metres.
    pub final_error_per_object_m: Vec<f64>,
    /// Per object, the final `(position error m, |yaw error| rad)` on the
    /// table plane.
    pub final_planar_error: Vec<(f64, f64)>,
    /// How many times a lost track was re-detected (see
    /// [`RearrangeParams::redetect_below`](super::RearrangeParams::redetect_below)).
    pub redetections: usize,
    /// Plans rejected before the arm moved because the pusher would touch
    /// no object (`contact.rs`; [`super::RearrangeParams::min_contact_m`]).
    pub rejected_plans: usize,
    /// Planned pushes the arm could not reach (nothing moved; each was
    /// replanned without spending budget, and the waypoint it failed at
    /// avoided afterwards, see [`super::Avoidance`]).
    pub unreachable_attempts: usize,
    /// Whether `final_error_m ≤ success_m` (debris: whether
    /// `final_fraction_inside ≥ debris.success_fraction`).
    pub success: bool,
    /// Debris: the fraction of pieces in the goal region at the start
    /// (ground truth); `None` for objects.
    pub initial_fraction_inside: Option<f64>,
    /// … at the end.
    pub final_fraction_inside: Option<f64>,
    /// Goal cost at the start and the end (pixels²).
    pub initial_cost: f32,
    /// … at the end.
    pub final_cost: f32,
    /// The floor of the goal cost at the end, what perception alone leaves
    /// (pixels²; `goal_floor.rs`); 0 where there is none.
    pub final_cost_floor: f32,
    /// The pushes, in order.
    pub pushes: Vec<PushRecord>,
    /// Why it stopped.
    pub stop: StopReason,
    /// Wall-clock time of the whole episode, seconds.
    pub wall_s: f64,
    /// The reference camera's view at the start, at the end, and of each goal image.
    pub reference_before: Rendering,
    /// … at the end.
    pub reference_after: Rendering,
    /// … of each goal image (empty when goal views were given).
    pub goal_renderings: Vec<Rendering>,
    /// How far the goal the loop matched (Eq. 7) is from the true one, at
    /// the first frame (ground truth, for profiling; the push tasks only).
    pub goal_belief: Option<GoalBelief>,
}

/// The error of the goal the loop believes in, against the simulator's goal
/// poses: per keypoint, its matched goal point `(x, y)` against where the
/// true goal pose puts that keypoint; and per object, the planar rigid fit
/// of its keypoints onto their matched goal points (the motion the planner
/// aims for) against the true goal positions. Keypoints are weighted as in
/// the goal cost. The goal image shows another instance of the category, so
/// even exact descriptors leave the instances' shape difference in both.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalBelief {
    /// The weighted mean over matched keypoints of `|matched − true|`, metres.
    pub keypoint_weighted_mean_m: f64,
    /// The mean over the keypoints of `|fit(keypoint) − true|` with the
    /// weighted fit, averaged over the objects, metres.
    pub fit_mean_m: f64,
}

impl EpisodeReport {
    /// Pushes executed (unreachable ones not counted).
    pub fn pushes_executed(&self) -> usize {
        self.pushes.iter().filter(|p| p.executed).count()
    }
    /// Executed pushes that moved the tracked keypoints less than
    /// [`IDLE_PUSH_M`] (pushes with no measured motion are not counted).
    pub fn idle_pushes(&self) -> usize {
        self.pushes.iter().filter(|p| p.executed && p.moved_m.is_some_and(|m| m < IDLE_PUSH_M)).count()
    }
    /// Mean planning time per push, seconds.
    pub fn mean_planning_s(&self) -> f64 {
        if self.pushes.is_empty() {
            0.0
        } else {
            self.pushes.iter().map(|p| p.planning_s).sum::<f64>() / self.pushes.len() as f64
        }
    }
}
