//! What the controller records: one closed step of the loop
//! ([`ControllerStep`], a push or a pick-and-place and what it did) and
//! what one call of `observe` did with its observation ([`Observed`]).

/// What one call of [`super::Controller::observe`] did with its observation.
#[derive(Debug, Clone)]
pub struct Observed {
    /// Per view, the labels the loop read (object `j` is `j + 1`, the arm
    /// `n + 1`); empty when the views were not used (nothing was executed).
    pub labels: Vec<Vec<u16>>,
    /// The tracked keypoints (`N × 3`, base frame, metres) before any
    /// re-detection.
    pub tracked_in_world: Vec<f32>,
    /// The step the report closed, if it closed one (an unreachable push
    /// that is planned again closes none).
    pub step: Option<ControllerStep>,
}

/// One recorded step of the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerStep {
    /// `[sx, sy, ex, ey]`, base frame, metres.
    pub push: [f32; 4],
    /// Goal cost before it (pixels², mean over keypoints).
    pub cost_before: f32,
    /// The dynamics' prediction of the cost after it.
    pub predicted_cost: f32,
    /// Goal cost after it, from the tracked keypoints.
    pub cost_after: f32,
    /// How far it moved the tracked keypoints: the largest mean
    /// displacement of an object's keypoints, before any re-detection
    /// (0 when not executed), metres.
    pub moved_m: f64,
    /// After it, the floor of the goal cost that perception leaves
    /// (pixels²; `goal_floor.rs`).
    pub cost_floor: f32,
    /// Whether a lost track was re-detected after it.
    pub redetected: bool,
    /// Whether the arm executed it.
    pub executed: bool,
    /// Planning wall time, seconds.
    pub planning_s: f64,
}
