//! The rearrangement loop as a controller fed by views from any source: a
//! lab's rig or the simulator, which is one robot among others.
//!
//! The rooms: what the controller is given (`observation.rs`), what it
//! answers (`decision.rs`), what it records (`history.rs`), its keypoint
//! sets (`keypoint_sets.rs`), the box the arm reaches (`workspace.rs`), the
//! push loop itself (`push_controller.rs`), the pick-and-place loop
//! (`pick_place_controller.rs`) and the robot a lab implements
//! (`robot.rs`).

mod decision;
mod history;
mod keypoint_sets;
mod observation;
mod pick_place_controller;
mod push_controller;
mod robot;
mod workspace;

pub use decision::Decision;
pub use history::{ControllerStep, Observed};
pub use observation::{CameraView, Ids, Observation, Outcome, Report};
pub use pick_place_controller::GRASP_SLACK_M;
pub use push_controller::{Controller, ControllerGoal, ControllerSettings, Oracle};
pub use robot::{Execution, Robot};
pub use workspace::WorkspaceBox;
