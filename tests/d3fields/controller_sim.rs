//! The rearrangement controller, fed with the simulator's views as any
//! robot's: what it rejects, when it has nothing to do, and that driving
//! the simulator through it is `run_episode`'s loop push for push.

use d3fields::rearrange::{
    CameraView, Controller, ControllerGoal, ControllerSettings, Decision, GoalView, Ids, Observation, Outcome,
    PlanarPose, RearrangeParams, Report, Robot, SimRobot, StopReason, Task, TaskSpec, WorkspaceBox, reference_camera,
    render_goals, run_episode,
};
use d3fields_core::DescriptorMap;
use sim_rapier::{Scene, SegmenterIds};

/// A short push_single episode's settings: 2 pushes, a small planner.
fn short_params() -> RearrangeParams {
    let mut params = RearrangeParams { push_budget: 2, ..RearrangeParams::default() };
    params.planner.samples = 32;
    params.planner.iterations = 1;
    params
}

fn goal_of(task: &TaskSpec, params: &RearrangeParams) -> ControllerGoal {
    let views: Vec<GoalView> =
        render_goals(task, &reference_camera().unwrap(), &params.render).unwrap().into_iter().map(|g| g.view).collect();
    ControllerGoal { views, classes: task.objects.iter().map(|o| o.category.code() as u32).collect() }
}

fn settings(params: &RearrangeParams, ids: Ids) -> ControllerSettings {
    ControllerSettings { params: params.clone(), ids, workspace: WorkspaceBox::simulator(params).unwrap() }
}

fn robot_of(task: &TaskSpec, params: &RearrangeParams) -> SimRobot {
    SimRobot::new(Scene::new(&task.scene_spec()).unwrap(), params.clone())
}

fn message(e: impl std::fmt::Display) -> String {
    e.to_string()
}

#[test]
fn bad_views_reports_and_workspaces_are_errors_naming_the_argument() {
    let task = TaskSpec::new(Task::PushSingle, 0).unwrap();
    let params = short_params();
    let goal = goal_of(&task, &params);
    let mut robot = robot_of(&task, &params);
    let views = robot.observe().unwrap();
    let new = || Controller::new(goal.clone(), settings(&params, Ids::Consistent)).unwrap();

    // No cameras.
    let e = new().act(Observation::default()).unwrap_err();
    assert!(message(&e).contains("views") && message(&e).contains("no cameras"), "{e}");
    // Sizes that disagree with the camera.
    let mut short = views.clone();
    short[1].depth_m.pop();
    let e = message(new().act(Observation { views: short, ..Observation::default() }).unwrap_err());
    assert!(e.contains("views") && e.contains("view 1") && e.contains("depth_m"), "{e}");
    // A descriptor channel count other than the goal's: both counts named.
    let channels = views[0].descriptors.channels();
    let mut other: Vec<CameraView> = views.clone();
    let (rows, cols) = (other[0].descriptors.rows(), other[0].descriptors.cols());
    other[0].descriptors =
        DescriptorMap::new(rows, cols, channels + 1, vec![0.0; rows * cols * (channels + 1)]).unwrap();
    let e = message(new().act(Observation { views: other, ..Observation::default() }).unwrap_err());
    assert!(
        e.contains(&format!("{} descriptor channels", channels + 1)) && e.contains(&format!("have {channels}")),
        "{e}"
    );
    // A report before any decision.
    let report = Report { decision: 0, outcome: Outcome::Executed };
    let e = message(
        new().act(Observation { views: views.clone(), last: Some(report), ..Observation::default() }).unwrap_err(),
    );
    assert!(e.contains("last") && e.contains("no decision was made"), "{e}");
    // After a decision: a report of another one, then none at all, then
    // NaN where the arm failed; the right report is still taken after.
    let mut controller = new();
    let first = controller.act(Observation { views: views.clone(), ..Observation::default() }).unwrap();
    let Decision::Push { id, .. } = first else { panic!("expected a push, got {first:?}") };
    let wrong = Report { decision: id + 7, outcome: Outcome::Executed };
    let e = message(
        controller.act(Observation { views: views.clone(), last: Some(wrong), ..Observation::default() }).unwrap_err(),
    );
    assert!(e.contains("last") && e.contains(&format!("the last decision was {id}")), "{e}");
    let e = message(controller.act(Observation { views: views.clone(), ..Observation::default() }).unwrap_err());
    assert!(e.contains("last") && e.contains("has no report"), "{e}");
    let nan = Report { decision: id, outcome: Outcome::Unreachable { at_m: [f64::NAN, 0.0, 0.1] } };
    let e = message(
        controller.act(Observation { views: views.clone(), last: Some(nan), ..Observation::default() }).unwrap_err(),
    );
    assert!(e.contains("last") && e.contains("not finite"), "{e}");
    let ok = Report { decision: id, outcome: Outcome::Unreachable { at_m: [0.0, 0.0, 0.1] } };
    assert!(controller.act(Observation { views: views.clone(), last: Some(ok), ..Observation::default() }).is_ok());
    // A report of a decision already reported.
    let again = Report { decision: id, outcome: Outcome::Executed };
    let e = message(controller.act(Observation { views, last: Some(again), ..Observation::default() }).unwrap_err());
    assert!(e.contains("last"), "{e}");
    // A pusher below the workspace box; goal images that disagree on channels.
    let mut low = settings(&params, Ids::Consistent);
    low.workspace =
        WorkspaceBox::new(low.workspace.min_m, [low.workspace.max_m[0], low.workspace.max_m[1], 0.005]).unwrap();
    let e = Controller::new(goal.clone(), low).err().map(message).unwrap_or_default();
    assert!(e.contains("workspace") && e.contains("height"), "{e}");
    let empty = ControllerGoal { views: Vec::new(), classes: goal.classes.clone() };
    let e = Controller::new(empty, settings(&params, Ids::Consistent)).err().map(message).unwrap_or_default();
    assert!(e.contains("goal") && e.contains("no goal images"), "{e}");
}

#[test]
fn a_frame_without_the_goals_classes_is_done_with_nothing_to_rearrange() {
    let task = TaskSpec::new(Task::PushSingle, 0).unwrap();
    let params =
        RearrangeParams { segmenter: Some(SegmenterIds { seed: 3, ..SegmenterIds::default() }), ..short_params() };
    let mut goal = goal_of(&task, &params);
    // The goal shows a class the scene does not have.
    goal.classes = vec![999; goal.classes.len()];
    let mut controller = Controller::new(goal, settings(&params, Ids::PerView)).unwrap();
    let views = robot_of(&task, &params).observe().unwrap();
    let decision = controller.act(Observation { views, ..Observation::default() }).unwrap();
    assert_eq!(decision, Decision::Done { reason: StopReason::NothingToRearrange });
}

/// `Controller::run` over the simulator robot pushes exactly what
/// `run_episode` pushes (which also judges with the ground truth), and the
/// pushes lower the true error; the controller never sees the poses.
#[test]
fn driving_the_simulator_through_the_controller_is_run_episodes_loop() {
    let task = TaskSpec::new(Task::PushSingle, 0).unwrap();
    let params = short_params();
    let report = run_episode(&task, &params, None, None).unwrap();
    let mut controller = Controller::new(goal_of(&task, &params), settings(&params, Ids::Consistent)).unwrap();
    let mut robot = robot_of(&task, &params);
    let stop = controller.run(&mut robot).unwrap();
    assert_eq!(stop, report.stop);
    let pushes: Vec<[f32; 4]> = controller.history().iter().map(|s| s.push).collect();
    assert_eq!(pushes, report.pushes.iter().map(|p| p.push).collect::<Vec<_>>());
    assert_eq!(controller.cost(), report.final_cost);
    assert!(report.final_error_m < 0.8 * report.initial_error_m, "{report:?}");
    // The robot's scene ended where the episode's did.
    let moved = robot.scene().pose_in_world(1).unwrap();
    let mut replay = robot_of(&task, &params);
    for p in &report.pushes {
        let d = Decision::Push {
            id: 0,
            start_m: [p.push[0] as f64, p.push[1] as f64],
            end_m: [p.push[2] as f64, p.push[3] as f64],
            height_m: params.push.tip_height_m,
            cost: 0.0,
            predicted_cost: 0.0,
            planning_s: 0.0,
        };
        replay.execute(&d).unwrap();
    }
    assert_eq!(replay.scene().pose_in_world(1).unwrap(), moved);
}

/// The floor of the goal cost (what no planar rigid motion removes) against
/// ground truth: the keypoints moved by the object's true motion from its
/// start to its goal pose cost no less than the floor (that motion is one
/// the floor's search could find), and the floor is most of that cost (the
/// goal image shows another instance, so the correspondences themselves
/// leave it). Seen here: floors 236, 499 px² against 263, 515 px² at the true
/// pose for seeds 0 and 1; an unweighted fit without the descent gave 756
/// against 515 for seed 1.
#[test]
fn the_cost_floor_is_most_of_the_cost_at_the_true_goal_pose() {
    for seed in [0, 1, 2] {
        let task = TaskSpec::new(Task::PushSingle, seed).unwrap();
        let params = short_params();
        let mut robot = robot_of(&task, &params);
        let mut controller = Controller::new(goal_of(&task, &params), settings(&params, Ids::Consistent)).unwrap();
        controller.observe(Observation { views: robot.observe().unwrap(), ..Observation::default() }).unwrap();
        let start = PlanarPose::of(&robot.scene().pose_in_world(1).unwrap());
        let goal = task.objects[0].goal;
        let (s, c) = (goal.yaw_rad - start.yaw_rad).sin_cos();
        let at_goal: Vec<[f32; 3]> = controller
            .keypoints_in_world()
            .chunks_exact(3)
            .map(|p| {
                let (x, y) = (p[0] as f64 - start.x_m, p[1] as f64 - start.y_m);
                [(goal.x_m + c * x - s * y) as f32, (goal.y_m + s * x + c * y) as f32, p[2]]
            })
            .collect();
        let at_truth = controller.goal().unwrap().cost.cost(&at_goal).unwrap();
        let floor = controller.cost_floor();
        eprintln!(
            "push_single seed {seed}: floor {floor:.0} px², at the true goal pose {at_truth:.0} px², now {:.0}",
            controller.cost()
        );
        assert!(floor <= at_truth && floor >= 0.8 * at_truth, "floor {floor}, at the true goal pose {at_truth}");
        assert!(floor < 0.1 * controller.cost());
    }
}
