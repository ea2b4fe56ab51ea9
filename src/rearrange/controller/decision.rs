//! What a controller answers: the next push, or that it is done.

use super::super::report::StopReason;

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
            Decision::Push { id, .. } => Some(*id),
            Decision::Done { .. } => None,
        }
    }
}
