//! The rearrangement loop as a controller fed by views from any source: a
//! lab's rig or the simulator, which is one robot among others.
//!
//! The rooms: what the controller is given (`observation.rs`), what it
//! answers (`decision.rs`), the box the arm reaches (`workspace.rs`), the
//! loop itself (`push_controller.rs`) and the robot a lab implements
//! (`robot.rs`).

mod decision;
mod observation;
mod push_controller;
mod robot;
mod workspace;

pub use decision::Decision;
pub use observation::{CameraView, Ids, Observation, Outcome, Report};
pub(super) use push_controller::on_instance_fraction;
pub use push_controller::{Controller, ControllerGoal, ControllerSettings, ControllerStep, Observed, Oracle};
pub use robot::{Execution, Robot};
pub use workspace::WorkspaceBox;
