//! The simulator as one robot ([`SimRobot`]): its corner cameras give the
//! views (with the simulator's ids, or a simulated per-view segmenter's),
//! its Gen3 executes the controller's pushes (and streams views during them)
//! and pick-and-places.
//! It implements [`Robot`] here, beside the controller, because sim-rapier
//! sits below the crate that defines the controller.

use std::ops::ControlFlow;

use d3fields_core::record::Recorder;
use sim_rapier::{GraspOutcome, PickPlace, Push, PushParams, Rendering, Scene, SimError};

use super::controller::{CameraView, Controller, Decision, Execution, Outcome, Robot};
use super::log::log_frame;
use super::params::RearrangeParams;
use super::sim_views::sim_views;
use super::task::TaskSpec;
use super::truth::Truth;
use crate::error::{Error, Result};

/// The simulated scene as a robot.
pub struct SimRobot {
    scene: Scene,
    params: RearrangeParams,
    last_renderings: Vec<Rendering>,
    truth: Option<Truth>,
}

impl SimRobot {
    /// `scene` seen and moved with `params`' rendering, segmenter, push
    /// skill and pick-and-place skill; views are streamed every
    /// `params.track_every_m` of pusher travel.
    pub fn new(scene: Scene, params: RearrangeParams) -> Self {
        Self { scene, params, last_renderings: Vec::new(), truth: None }
    }

    /// The scene of `task` at its start, judged against the task's goal
    /// poses ([`Self::error_m`]).
    pub fn for_task(task: &TaskSpec, params: RearrangeParams) -> Result<Self> {
        let scene = Scene::new(&task.scene_spec())?;
        let truth = Truth::new(task, &scene)?;
        Ok(Self { truth: Some(truth), ..Self::new(scene, params) })
    }

    /// The ground-truth mean distance of the task objects' surface points
    /// to their goal poses, metres (judging only; an error for a robot made
    /// with [`Self::new`], which knows no task).
    pub fn error_m(&self) -> Result<f64> {
        match &self.truth {
            Some(truth) => truth.error_m(&self.scene),
            None => Err(Error::InvalidArgument {
                argument: "robot",
                reason: "made without a task (SimRobot::new): no goal to measure against".into(),
            }),
        }
    }

    /// The scene (ground truth, for whoever judges the episode).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The renderings behind the last [`Robot::observe`] (ground truth).
    pub fn last_renderings(&self) -> &[Rendering] {
        &self.last_renderings
    }
}

impl Robot for SimRobot {
    fn observe(&mut self) -> Result<Vec<CameraView>> {
        let (views, renderings) = sim_views(&self.scene, &self.params)?;
        self.last_renderings = renderings;
        Ok(views)
    }

    fn execute(&mut self, decision: &Decision) -> Result<Execution> {
        let (start_m, end_m, height_m) = match *decision {
            Decision::Push { start_m, end_m, height_m, .. } => (start_m, end_m, height_m),
            Decision::PickPlace { grasp_m, grasp_yaw_rad, place_m, place_yaw_rad, .. } => {
                // The simulated gripper opens fully: the decision's opening
                // is never narrower than what it approaches.
                let pick = PickPlace::new(grasp_m, grasp_yaw_rad, place_m, place_yaw_rad);
                let outcome = match self.scene.execute_pick_place(&pick, &self.params.pick_place.skill) {
                    Ok(report) => match report.outcome {
                        GraspOutcome::Placed { .. } => Outcome::Executed,
                        GraspOutcome::Missed => Outcome::GraspMissed,
                        GraspOutcome::Dropped { .. } => Outcome::Dropped,
                    },
                    Err(SimError::Unreachable { target_m, .. }) => Outcome::Unreachable { at_m: target_m },
                    Err(e) => return Err(e.into()),
                };
                return Ok(Execution { outcome, during: Vec::new() });
            }
            Decision::Done { .. } => {
                return Err(Error::InvalidArgument { argument: "decision", reason: "done: nothing to execute".into() });
            }
        };
        let push = Push::new(start_m, end_m);
        let skill = PushParams { tip_height_m: height_m, ..self.params.push.clone() };
        let (params, every_m) = (&self.params, self.params.track_every_m);
        let mut next_mark = every_m;
        let mut during = Vec::new();
        let mut failure: Option<Error> = None;
        let pushed = self.scene.execute_push_observed(&push, &skill, |scene, step| {
            if step.push_progress_m.is_some_and(|s| s >= next_mark) {
                next_mark += every_m;
                match sim_views(scene, params) {
                    Ok((views, _)) => during.push(views),
                    Err(e) => {
                        failure = Some(e);
                        return ControlFlow::Break(());
                    }
                }
            }
            ControlFlow::Continue(())
        });
        if let Some(e) = failure {
            return Err(e);
        }
        let outcome = match pushed {
            Ok(_) => Outcome::Executed,
            Err(SimError::Unreachable { target_m, .. }) => Outcome::Unreachable { at_m: target_m },
            Err(e) => return Err(e.into()),
        };
        Ok(Execution { outcome, during })
    }
}

/// Logs the frame `controller` last took in (its views and keypoints) with
/// `robot`'s arm joints, for the simulator's judges' recordings.
pub(super) fn log_controller_frame(
    recorder: &mut Option<&mut Recorder>,
    robot: &SimRobot,
    controller: &Controller,
) -> Result<()> {
    log_frame(recorder, robot.scene(), controller.last_views(), controller.keypoints_in_world().as_chunks::<3>().0)
}
