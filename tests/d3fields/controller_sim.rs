//! The rearrangement controller, fed with the simulator's views as any
//! robot's: what it rejects, when it has nothing to do, and that driving
//! the simulator through it is `run_episode`'s loop push for push.

use d3fields::rearrange::{
    CameraView, Controller, ControllerGoal, ControllerSettings, Decision, Execution, GoalView, Ids, Observation,
    Outcome, PlanarPose, RearrangeParams, Report, Robot, SimRobot, Skill, StopReason, Task, TaskSpec, WorkspaceBox,
    reference_camera, render_goals, run_episode,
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
    let workspace = WorkspaceBox::simulator(params).unwrap();
    ControllerSettings { params: params.clone(), ids, workspace, skill: Skill::Push }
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

/// A short pick-and-place episode's settings: 3 pick-and-places.
fn pick_place_params() -> RearrangeParams {
    let mut params = RearrangeParams::default();
    params.pick_place.budget = 3;
    params
}

fn pick_place_settings(params: &RearrangeParams) -> ControllerSettings {
    let workspace = WorkspaceBox::simulator_pick_place(params).unwrap();
    ControllerSettings { params: params.clone(), ids: Ids::Consistent, workspace, skill: Skill::PickPlace }
}

/// The simulator robot, with the decisions it was given recorded and, for
/// the decisions named in `fail`, the outcome given there reported instead
/// of executing them (nothing moves).
struct Scripted {
    robot: SimRobot,
    decisions: Vec<Decision>,
    fail: Vec<(usize, Outcome)>,
    /// What each decision's report said.
    outcomes: Vec<Outcome>,
}

impl Robot for Scripted {
    fn observe(&mut self) -> d3fields::Result<Vec<CameraView>> {
        self.robot.observe()
    }
    fn execute(&mut self, decision: &Decision) -> d3fields::Result<Execution> {
        self.decisions.push(decision.clone());
        let execution = match self.fail.iter().find(|(k, _)| *k == self.decisions.len() - 1) {
            Some(&(_, outcome)) => Execution { outcome, during: Vec::new() },
            None => self.robot.execute(decision)?,
        };
        self.outcomes.push(execution.outcome);
        Ok(execution)
    }
}

/// The pick-and-place fields of a decision: grasp, grasp yaw, place, place
/// yaw, opening.
fn pick_of(d: &Decision) -> ([f64; 3], f64, [f64; 3], f64, f64) {
    match *d {
        Decision::PickPlace { grasp_m, grasp_yaw_rad, place_m, place_yaw_rad, opening_m, .. } => {
            (grasp_m, grasp_yaw_rad, place_m, place_yaw_rad, opening_m)
        }
        ref other => panic!("expected a pick-and-place, got {other:?}"),
    }
}

/// `Controller::run` with the pick-and-place skill over the simulator robot
/// places exactly what `run_episode` places, every decision inside the
/// workspace box (its grasp within the slack) with an opening the gripper
/// has, and the true error falls; the controller never sees the poses.
#[test]
fn the_pick_and_place_controller_drives_the_simulator_as_run_episode_does() {
    let task = TaskSpec::new(Task::ShoeRow, 0).unwrap();
    let params = pick_place_params();
    let report = run_episode(&task, &params, None, None).unwrap();
    let mut controller = Controller::new(goal_of(&task, &params), pick_place_settings(&params)).unwrap();
    let mut robot =
        Scripted { robot: robot_of(&task, &params), decisions: Vec::new(), fail: Vec::new(), outcomes: Vec::new() };
    let stop = controller.run(&mut robot).unwrap();
    assert_eq!(stop, report.stop);
    let places: Vec<[f32; 4]> = controller.history().iter().map(|s| s.push).collect();
    assert_eq!(places, report.pushes.iter().map(|p| p.push).collect::<Vec<_>>());
    assert_eq!(controller.cost(), report.final_cost);
    assert_eq!(controller.unreachable_attempts(), report.unreachable_attempts);
    assert!(report.final_error_m < 0.2 * report.initial_error_m, "{report:?}");
    let ws = WorkspaceBox::simulator_pick_place(&params).unwrap();
    let slack = d3fields::rearrange::GRASP_SLACK_M;
    assert!(!robot.decisions.is_empty());
    for d in &robot.decisions {
        let (grasp, _, place, _, opening) = pick_of(d);
        assert!(ws.contains_xy([place[0], place[1]]), "{d:?}");
        assert!((ws.min_m[2]..=ws.max_m[2]).contains(&place[2]) && (ws.min_m[2]..=ws.max_m[2]).contains(&grasp[2]));
        for ((g, lo), hi) in grasp.iter().zip(ws.min_m).zip(ws.max_m).take(2) {
            assert!(*g >= lo - slack && *g <= hi + slack, "{d:?}");
        }
        // A shoe is 8–11 cm across; the stroke is the 2F-140's.
        assert!(opening > 0.07 && opening <= params.pick_place.stroke_m, "{d:?}");
    }
}

/// An unreachable pick-and-place is answered with the same grasp and place,
/// the gripper turned half a turn; a second one leaves that object (the
/// next decision is another's); a missed grasp is a step that moved nothing,
/// and the object is planned again.
#[test]
fn an_unreachable_pick_is_turned_once_then_left_and_a_missed_grasp_is_planned_again() {
    let task = TaskSpec::new(Task::ShoeRow, 0).unwrap();
    let params = pick_place_params();
    let pi = std::f64::consts::PI;

    let fail = vec![(0, Outcome::Unreachable { at_m: [0.0, 0.0, 0.1] }), (1, Outcome::Unreachable { at_m: [0.0; 3] })];
    let mut controller = Controller::new(goal_of(&task, &params), pick_place_settings(&params)).unwrap();
    let mut robot = Scripted { robot: robot_of(&task, &params), decisions: Vec::new(), fail, outcomes: Vec::new() };
    controller.run(&mut robot).unwrap();
    let d = &robot.decisions;
    assert!(d.len() >= 3, "{d:?}");
    let (g0, yaw0, p0, place_yaw0, _) = pick_of(&d[0]);
    let (g1, yaw1, p1, place_yaw1, _) = pick_of(&d[1]);
    assert_eq!((g0, p0), (g1, p1));
    assert!((yaw1 - yaw0 - pi).abs() < 1e-12 && (place_yaw1 - place_yaw0 - pi).abs() < 1e-12);
    let (g2, ..) = pick_of(&d[2]);
    assert!((g2[0] - g0[0]).hypot(g2[1] - g0[1]) > 0.05, "the left object was planned again: {g0:?}, {g2:?}");
    assert!(controller.unreachable_attempts() >= 2);
    let reached = robot.outcomes.iter().filter(|o| !matches!(o, Outcome::Unreachable { .. })).count();
    assert_eq!(controller.history().len(), reached, "an unreachable try is no step: {:?}", robot.outcomes);

    let fail = vec![(0, Outcome::GraspMissed)];
    let mut controller = Controller::new(goal_of(&task, &params), pick_place_settings(&params)).unwrap();
    let mut robot = Scripted { robot: robot_of(&task, &params), decisions: Vec::new(), fail, outcomes: Vec::new() };
    controller.run(&mut robot).unwrap();
    let first = &controller.history()[0];
    assert!(!first.executed && first.moved_m < 0.002, "{first:?}");
    assert!((first.cost_after - first.cost_before).abs() < 0.05 * first.cost_before, "{first:?}");
    let (g0, ..) = pick_of(&robot.decisions[0]);
    let (g1, ..) = pick_of(&robot.decisions[1]);
    assert!((g1[0] - g0[0]).hypot(g1[1] - g0[1]) < 0.01, "the missed object comes first again: {g0:?}, {g1:?}");
}

/// A push's report cannot say the grasp missed, and the decision keeps
/// waiting for its true report.
#[test]
fn a_push_reported_as_a_missed_grasp_is_an_error_naming_last() {
    let task = TaskSpec::new(Task::PushSingle, 0).unwrap();
    let params = short_params();
    let mut controller = Controller::new(goal_of(&task, &params), settings(&params, Ids::Consistent)).unwrap();
    let views = robot_of(&task, &params).observe().unwrap();
    let first = controller.act(Observation { views: views.clone(), ..Observation::default() }).unwrap();
    let id = first.id().unwrap();
    for outcome in [Outcome::GraspMissed, Outcome::Dropped] {
        let last = Some(Report { decision: id, outcome });
        let e =
            message(controller.act(Observation { views: views.clone(), last, ..Observation::default() }).unwrap_err());
        assert!(e.contains("last") && e.contains("was a push"), "{e}");
    }
    let last = Some(Report { decision: id, outcome: Outcome::Executed });
    assert!(controller.act(Observation { views, last, ..Observation::default() }).is_ok());
}
