//! The pick-and-place tasks in the simulator: the [`Controller`] with the
//! pick-and-place skill (`controller/pick_place_controller.rs`, the loop)
//! driving the [`SimRobot`], judged with the simulator's ground truth.
//!
//! Success: every object's mean ground-truth keypoint error ≤ `success_m`
//! against its assigned goal (the best assignment of interchangeable
//! objects to their slots), and objects whose goal rests on a pad upright
//! within `upright_within_rad` and centred on it.

use d3fields_core::record::Recorder;

use super::controller::{
    Controller, ControllerGoal, ControllerSettings, Decision, Observation, Report, Robot, WorkspaceBox,
};
use super::goal::GoalView;
use super::keypoint_truth::KeypointTruth;
use super::log::log_goal_points;
use super::params::RearrangeParams;
use super::report::{EpisodeReport, PushRecord};
use super::sim_robot::{SimRobot, log_controller_frame};
use super::sim_views::{ids_of, task_classes};
use super::start::EpisodeStart;
use super::task::{MUG_PAD_RADIUS_M, Skill, TaskSpec};
use super::truth::{Truth, mean};
use crate::error::Result;

/// Runs one pick-and-place rearrangement of `task`; called by
/// [`super::run_episode`].
pub(super) fn run_pick_place_episode(
    task: &TaskSpec,
    params: &RearrangeParams,
    goal_views: Option<Vec<GoalView>>,
    mut recorder: Option<&mut Recorder>,
) -> Result<EpisodeReport> {
    let pp = &params.pick_place;
    let EpisodeStart { started, scene, reference, views, goal_renderings, reference_before } =
        EpisodeStart::new(task, &task.scene_spec(), params, goal_views)?;
    let truth = Truth::new(task, &scene)?;
    let ids = ids_of(params);
    let workspace = WorkspaceBox::simulator_pick_place(params)?;
    let settings = ControllerSettings { params: params.clone(), ids, workspace, skill: Skill::PickPlace };
    let mut controller = Controller::new(ControllerGoal { views, classes: task_classes(task) }, settings)?;
    let mut robot = SimRobot::new(scene, params.clone());

    // First frame: keypoints per object, and which simulator object each
    // loop object is (for judging only).
    let observed = controller.observe(Observation { views: robot.observe()?, ..Observation::default() })?;
    let keypoints = (controller.keypoints_in_world(), controller.object_of_keypoints());
    let scene = robot.scene();
    let mut kp_truth =
        KeypointTruth::new(ids, &observed.labels, robot.last_renderings(), scene, controller.objects(), keypoints)?;
    log_goal_points(&mut recorder, robot.scene(), &controller.goal_points_in_world())?;
    log_controller_frame(&mut recorder, &robot, &controller)?;
    let initial_cost = controller.cost();
    let initial_error_m = truth.error_m(robot.scene())?;

    let mut records = Vec::new();
    let stop = loop {
        let decision = controller.decide(None)?;
        let id = match decision {
            Decision::Done { reason } => break reason,
            Decision::Push { id, .. } | Decision::PickPlace { id, .. } => id,
        };
        let error_before_m = truth.error_m(robot.scene())?;
        let execution = robot.execute(&decision)?;
        let observation = Observation {
            views: robot.observe()?,
            during: execution.during,
            last: Some(Report { decision: id, outcome: execution.outcome }),
        };
        // An unreachable try closes no step: the controller turns the
        // gripper, or leaves the object.
        let Some(step) = controller.observe(observation)?.step else { continue };
        if step.redetected {
            let keypoints = (controller.keypoints_in_world(), controller.object_of_keypoints());
            kp_truth.resampled(robot.scene(), keypoints)?;
        }
        let tracking_error_m = kp_truth.tracking_error_m(robot.scene(), controller.keypoints_in_world())?;
        log_controller_frame(&mut recorder, &robot, &controller)?;
        records.push(PushRecord {
            push: step.push,
            cost_before: step.cost_before,
            predicted_cost: step.predicted_cost,
            cost_after: step.cost_after,
            error_before_m,
            error_after_m: truth.error_m(robot.scene())?,
            tracking_error_m,
            moved_m: None,
            cost_floor: 0.0,
            redetected: step.redetected,
            executed: step.executed,
            planning_s: step.planning_s,
        });
    };

    let scene = robot.scene();
    let per_object = truth.errors_m(scene)?;
    let final_error_m = mean(&per_object);
    let final_planar_error = truth.planar_errors(scene)?;
    let tilts = truth.tilts_rad(scene)?;
    let goals = truth.assigned_goals(scene)?;
    let on_pads = (0..task.objects.len()).all(|i| {
        let on_pad = task.objects[goals[i]].goal_support_m > 0.0;
        !on_pad || (tilts[i] <= pp.upright_within_rad && final_planar_error[i].0 <= MUG_PAD_RADIUS_M)
    });
    let success = per_object.iter().all(|e| *e <= params.success_m) && on_pads;
    Ok(EpisodeReport {
        task: task.task,
        seed: task.seed,
        dynamics: "rigid",
        initial_error_m,
        final_error_m,
        final_error_per_object_m: per_object,
        final_planar_error,
        redetections: controller.redetections(),
        rejected_plans: 0,
        unreachable_attempts: controller.unreachable_attempts(),
        success,
        initial_fraction_inside: None,
        final_fraction_inside: None,
        initial_cost,
        final_cost: controller.cost(),
        final_cost_floor: 0.0,
        pushes: records,
        stop,
        wall_s: started.elapsed().as_secs_f64(),
        reference_before,
        reference_after: scene.render(&reference, &params.render)?,
        goal_renderings,
        goal_belief: None,
    })
}
