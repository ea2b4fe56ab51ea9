//! The few methods a lab implements for its arm ([`Robot`]), and the loop
//! that drives a [`Controller`] with one ([`Controller::run`]).

use super::decision::Decision;
use super::observation::{CameraView, Observation, Outcome, Report};
use super::push_controller::Controller;
use crate::error::Result;
use crate::rearrange::StopReason;

/// What a robot did with a decision.
#[derive(Debug, Clone)]
pub struct Execution {
    /// Executed, unreachable (nothing moved), or for a pick-and-place a
    /// missed grasp or a drop.
    pub outcome: Outcome,
    /// The views streamed while it ran, one frame every
    /// [`Controller::track_every_m`] of pusher travel (empty: none).
    pub during: Vec<Vec<CameraView>>,
}

/// A robot the controller can drive: its cameras, calibrated to its base
/// frame, and an arm that executes Cartesian pushes or pick-and-places with
/// its own motion planner. The simulator is one ([`crate::rearrange::SimRobot`]).
pub trait Robot {
    /// The views now, one per camera.
    fn observe(&mut self) -> Result<Vec<CameraView>>;
    /// Executes a [`Decision::Push`] or a [`Decision::PickPlace`] (never
    /// given [`Decision::Done`]).
    fn execute(&mut self, decision: &Decision) -> Result<Execution>;
}

impl Controller {
    /// Drives `robot` until the controller is done: observe, act, execute,
    /// report, repeat. Returns why it stopped.
    pub fn run(&mut self, robot: &mut impl Robot) -> Result<StopReason> {
        let mut observation = Observation { views: robot.observe()?, ..Observation::default() };
        loop {
            let decision = self.act(observation)?;
            let id = match decision {
                Decision::Done { reason } => return Ok(reason),
                Decision::Push { id, .. } | Decision::PickPlace { id, .. } => id,
            };
            let execution = robot.execute(&decision)?;
            observation = Observation {
                views: robot.observe()?,
                during: execution.during,
                last: Some(Report { decision: id, outcome: execution.outcome }),
            };
        }
    }
}
