//! What a controller answers: the next push or pick-and-place, or that it
//! is done.

use super::super::report::StopReason;
use crate::error::Error;

/// The controller's answer to "what should the robot do now?". Points are
/// in the robot base frame (REP 103: metres, x forward, z up).
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Push: lower the pusher's tip to `height_m` above the table at
    /// `start_m`, move it in a straight line to `end_m`, lift it.
    Push {
        /// This decision's id, for its [`super::Report`].
        id: u64,
        /// Where the tip comes down, `[x, y]`, metres.
        start_m: [f64; 2],
        /// Where it stops, `[x, y]`, metres.
        end_m: [f64; 2],
        /// The tip's height above the table during the push, metres.
        height_m: f64,
        /// The goal cost now (pixels², mean over keypoints).
        cost: f32,
        /// The cost the dynamics predict after the push.
        predicted_cost: f32,
        /// Planning wall time, seconds.
        planning_s: f64,
    },
    /// Pick-and-place: open the gripper to `opening_m`, come down onto
    /// `grasp_m` with the tool's `x` axis at `grasp_yaw_rad` (the fingers
    /// close across it), close, carry the object to `place_m` with the tool
    /// turned to `place_yaw_rad`, open, withdraw.
    PickPlace {
        /// This decision's id, for its [`super::Report`].
        id: u64,
        /// Where the TCP closes, `[x, y, z]`, metres.
        grasp_m: [f64; 3],
        /// The tool `x` axis' yaw at the grasp, radians.
        grasp_yaw_rad: f64,
        /// Where the TCP opens, `[x, y, z]`, metres.
        place_m: [f64; 3],
        /// The tool `x` axis' yaw at the place, radians.
        place_yaw_rad: f64,
        /// The opening to approach with: the object's width across the
        /// fingers (the extent of its keypoints) and 1 cm on each side, at
        /// most the gripper's stroke, metres.
        opening_m: f64,
        /// The goal cost now (pixels², mean over keypoints).
        cost: f32,
        /// The cost the plan predicts after the place.
        predicted_cost: f32,
        /// Planning wall time, seconds.
        planning_s: f64,
    },
    /// Nothing more to do, and why.
    Done {
        /// Why the controller stopped.
        reason: StopReason,
    },
}

impl Decision {
    /// The id a report of this decision names (`None` for [`Decision::Done`]).
    pub fn id(&self) -> Option<u64> {
        match self {
            Decision::Push { id, .. } | Decision::PickPlace { id, .. } => Some(*id),
            Decision::Done { .. } => None,
        }
    }
}

/// The error of planning before the first frame is taken in.
pub(super) fn not_observed() -> Error {
    Error::InvalidArgument {
        argument: "observation",
        reason: "nothing observed yet: call observe (or act) with the first views".into(),
    }
}

/// The error of planning while decision `id` awaits its report.
pub(super) fn awaiting_report(id: u64) -> Error {
    Error::InvalidArgument { argument: "last", reason: format!("decision {id} has no report yet") }
}
