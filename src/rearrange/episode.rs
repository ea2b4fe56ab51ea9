//! The rearrangement loop of the object tasks (paper Sec. 3.4, Fig. 2c) in
//! the simulator: the [`Controller`] driving the [`SimRobot`], judged with
//! the simulator's ground truth.
//!
//! 1. Render the 4 corner views, build the field, sample keypoints on every
//!    task object (first frame) and track them on every later frame.
//! 2. Match the keypoints' descriptors to the goal image(s) (Eq. 7) and build
//!    the reference-camera cost (Eq. 8).
//! 3. Plan one push ([`plan_push`]) through the chosen dynamics.
//! 4. Execute it with the Gen3 arm in rapier, re-observe, and repeat until the
//!    goal cost's RMS pixel error falls below `stop_rms_px`, no push is
//!    predicted to improve the cost by `min_improvement` in `patience + 1`
//!    successive plans (each with wider noise), `no_progress_pushes` executed
//!    pushes in a row have not lowered the measured cost by it, or
//!    `push_budget` pushes are spent (the steps shared with the debris task
//!    are in [`super::step`]).
//!
//! Success is measured with the simulator's ground truth: the mean distance
//! between each object's canonical surface points (100 per object) at its
//! current pose and at its goal pose, in 3D, ≤ `success_m` (2 cm).

use d3fields_core::record::Recorder;

use super::controller::{
    Controller, ControllerGoal, ControllerSettings, Decision, Observation, Report, Robot, WorkspaceBox,
};
use super::goal::GoalView;
use super::keypoint_truth::KeypointTruth;
use super::log::{log_goal_points, log_plan};
use super::oracle::SimDynamics;
use super::params::RearrangeParams;
use super::report::{EpisodeReport, PushRecord};
use super::sim_robot::{SimRobot, log_controller_frame};
use super::sim_views::{ids_of, task_classes};
use super::start::EpisodeStart;
use super::task::{Skill, TaskSpec};
use super::truth::{Truth, mean};
use crate::error::Result;

/// Runs one rearrangement of the object task `task` (see the module
/// documentation); called by [`super::run_episode`].
pub(super) fn run_object_episode(
    task: &TaskSpec,
    params: &RearrangeParams,
    goal_views: Option<Vec<GoalView>>,
    mut recorder: Option<&mut Recorder>,
) -> Result<EpisodeReport> {
    let EpisodeStart { started, scene, reference, views, goal_renderings, reference_before } =
        EpisodeStart::new(task, &task.scene_spec(), params, goal_views)?;
    let truth = Truth::new(task, &scene)?;
    let ids = ids_of(params);
    let workspace = WorkspaceBox::simulator(params)?;
    let settings = ControllerSettings { params: params.clone(), ids, workspace, skill: Skill::Push };
    let mut controller = Controller::new(ControllerGoal { views, classes: task_classes(task) }, settings)?;
    let mut robot = SimRobot::new(scene, params.clone());

    // First frame: keypoints per object, and which simulator object each
    // loop object is (for judging and for the oracle only).
    let first = Observation { views: robot.observe()?, ..Observation::default() };
    let observed = controller.observe(first)?;
    let keypoints = (controller.keypoints_in_world(), controller.object_of_keypoints());
    let scene = robot.scene();
    let mut kp_truth =
        KeypointTruth::new(ids, &observed.labels, robot.last_renderings(), scene, controller.objects(), keypoints)?;
    log_goal_points(&mut recorder, robot.scene(), &controller.goal_points_in_world())?;
    log_controller_frame(&mut recorder, &robot, &controller)?;
    let initial_cost = controller.cost();
    let initial_error_m = truth.error_m(robot.scene())?;
    let goal_belief = controller.goal().and_then(|goal| {
        truth.goal_belief(goal, controller.keypoints_in_world(), &kp_truth.in_object, &kp_truth.sim_of)
    });

    let mut pushes = Vec::new();
    let stop = loop {
        let decision = {
            let scene = robot.scene();
            let oracle = |object_of: &[usize]| -> Result<SimDynamics> {
                let poses = (0..task.objects.len())
                    .map(|i| Ok(((i + 1) as u16, scene.pose_in_world((i + 1) as u16)?)))
                    .collect::<Result<Vec<_>>>()?;
                Ok(SimDynamics::new(task.scene_spec(), poses, kp_truth.sim_objects(object_of), params.push.clone()))
            };
            controller.decide(Some(&oracle))?
        };
        let id = match decision {
            Decision::Done { reason } => break reason,
            Decision::Push { id, .. } | Decision::PickPlace { id, .. } => id,
        };
        if let Some(plan) = controller.last_plan() {
            log_plan(&mut recorder, robot.scene(), plan)?;
        }
        let error_before_m = truth.error_m(robot.scene())?;
        let execution = robot.execute(&decision)?;
        let observation = Observation {
            views: robot.observe()?,
            during: execution.during,
            last: Some(Report { decision: id, outcome: execution.outcome }),
        };
        let observed = controller.observe(observation)?;
        let Some(step) = observed.step else { continue };
        let tracking_error_m = kp_truth.tracking_error_m(robot.scene(), &observed.tracked_in_world)?;
        if step.redetected {
            let keypoints = (controller.keypoints_in_world(), controller.object_of_keypoints());
            kp_truth.resampled(robot.scene(), keypoints)?;
        }
        if step.executed {
            log_controller_frame(&mut recorder, &robot, &controller)?;
        }
        pushes.push(PushRecord {
            push: step.push,
            cost_before: step.cost_before,
            predicted_cost: step.predicted_cost,
            cost_after: step.cost_after,
            error_before_m,
            error_after_m: truth.error_m(robot.scene())?,
            tracking_error_m,
            moved_m: Some(step.moved_m),
            cost_floor: step.cost_floor,
            redetected: step.redetected,
            executed: step.executed,
            planning_s: step.planning_s,
        });
    };

    let scene = robot.scene();
    let per_object = truth.errors_m(scene)?;
    let final_planar_error = truth.planar_errors(scene)?;
    let final_error_m = mean(&per_object);
    Ok(EpisodeReport {
        task: task.task,
        seed: task.seed,
        dynamics: params.dynamics.name(),
        initial_error_m,
        final_error_m,
        final_error_per_object_m: per_object,
        final_planar_error,
        redetections: controller.redetections(),
        rejected_plans: controller.rejected_plans(),
        unreachable_attempts: controller.unreachable_attempts(),
        success: final_error_m <= params.success_m,
        initial_fraction_inside: None,
        final_fraction_inside: None,
        initial_cost,
        final_cost: controller.cost(),
        final_cost_floor: controller.cost_floor(),
        pushes,
        stop,
        wall_s: started.elapsed().as_secs_f64(),
        reference_before,
        reference_after: scene.render(&reference, &params.render)?,
        goal_renderings,
        goal_belief,
    })
}
