//! The controller's own cost per decision, planning excluded
//! (`d3fields::rearrange::Controller`, push_single seed 0, the simulator's
//! views as a robot's):
//!
//! - `controller/observe_frame`: one frame taken in with no decision
//!   pending: the views checked and turned into the field, the keypoints
//!   tracked into it (what each streamed frame costs);
//! - `controller/field_and_track_frame`: the peer of `observe_frame` in
//!   the same run, the same work through the core alone (the renderings as
//!   core views, the field, one tracker step), as the loop did it before
//!   the controller, from keypoints sampled on the first frame as the
//!   controller's: `observe_frame − field_and_track_frame` is what the
//!   controller itself adds per frame (checks, copies, bookkeeping);
//! - `controller/report_and_frames`: the report of an executed push with the
//!   frames streamed along it and the frame after it: tracking through all
//!   of them, the re-detection check, the goal cost and the loop's
//!   bookkeeping; what `act` adds to planning per decision. The frame count
//!   is printed.
//!
//! `cargo bench --bench controller`

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use d3fields::rearrange::{
    Controller, ControllerGoal, ControllerSettings, Decision, GoalView, Ids, Observation, RearrangeParams, Report,
    Robot, SimRobot, Skill, Task, TaskSpec, WorkspaceBox, reference_camera, render_goals,
};
use d3fields_core::Field;
use d3fields_core::keypoints::{KeypointParams, sample_keypoints};
use d3fields_core::tracking::Tracker;
use std::hint::black_box;

fn must<T, E: std::fmt::Display>(r: Result<T, E>, what: &str) -> T {
    match r {
        Ok(v) => v,
        Err(e) => panic!("{what}: {e}"),
    }
}

struct Setup {
    task: TaskSpec,
    params: RearrangeParams,
    goal: ControllerGoal,
}

impl Setup {
    fn new() -> Self {
        let task = must(TaskSpec::new(Task::PushSingle, 0), "task");
        let params = RearrangeParams::default();
        let views: Vec<GoalView> =
            must(render_goals(&task, &must(reference_camera(), "camera"), &params.render), "goals")
                .into_iter()
                .map(|g| g.view)
                .collect();
        let classes = task.objects.iter().map(|o| o.category.code() as u32).collect();
        Self { task, params, goal: ControllerGoal { views, classes } }
    }

    fn controller(&self) -> Controller {
        let workspace = must(WorkspaceBox::simulator(&self.params), "workspace");
        let settings =
            ControllerSettings { params: self.params.clone(), ids: Ids::Consistent, workspace, skill: Skill::Push };
        must(Controller::new(self.goal.clone(), settings), "controller")
    }

    fn robot(&self) -> SimRobot {
        must(SimRobot::for_task(&self.task, self.params.clone()), "robot")
    }
}

fn controller(c: &mut Criterion) {
    let setup = Setup::new();
    let mut robot = setup.robot();
    let first = Observation { views: must(robot.observe(), "observe"), ..Observation::default() };
    let first_renderings = robot.last_renderings().to_vec();
    // The first decision, executed: its report and frames.
    let mut planned = setup.controller();
    let decision = must(planned.act(first.clone()), "act");
    let Decision::Push { id, .. } = decision else { panic!("no push planned: {decision:?}") };
    let execution = must(robot.execute(&decision), "execute");
    let after = Observation {
        views: must(robot.observe(), "observe"),
        during: execution.during,
        last: Some(Report { decision: id, outcome: execution.outcome }),
    };
    println!("controller/report_and_frames: {} streamed frames + the frame after", after.during.len());

    let mut group = c.benchmark_group("controller");
    let mut tracking = setup.controller();
    must(tracking.observe(first.clone()), "first frame");
    let frame = Observation { views: after.views.clone(), ..Observation::default() };
    group.bench_function("observe_frame", |b| {
        b.iter_batched(
            || frame.clone(),
            |frame| black_box(must(tracking.observe(frame), "observe")),
            BatchSize::LargeInput,
        )
    });
    // The peer: the core alone on the same frame's renderings.
    let renderings = robot.last_renderings().to_vec();
    let cameras: Vec<_> = robot.scene().camera_rig().cameras().iter().map(|c| c.camera.clone()).collect();
    let labels = robot.scene().num_labels();
    let core_views = |renderings: &[sim_rapier::Rendering]| -> Vec<d3fields_core::View> {
        renderings.iter().zip(&cameras).map(|(r, c)| must(r.to_view(c, labels), "view")).collect()
    };
    // Keypoints sampled on the first frame, as the controller's are.
    let first_field = must(Field::new(core_views(&first_renderings), setup.params.field), "field");
    let kp = must(
        sample_keypoints(
            &first_field,
            1,
            setup.params.keypoint_bounds_m,
            &KeypointParams { seed: setup.params.keypoints.seed, ..setup.params.keypoints },
        ),
        "keypoints",
    );
    let mut tracker = Tracker::new(setup.params.tracker);
    must(tracker.add(kp), "track");
    group.bench_function("field_and_track_frame", |b| {
        b.iter(|| {
            let field = must(Field::new(core_views(&renderings), setup.params.field), "field");
            black_box(must(tracker.step(&field), "step"))
        })
    });
    group.sample_size(10);
    group.bench_function("report_and_frames", |b| {
        b.iter_batched(
            || {
                let mut c = setup.controller();
                must(c.act(first.clone()), "act");
                (c, after.clone())
            },
            |(mut c, after)| {
                let observed = must(c.observe(after), "observe");
                black_box((c, observed))
            },
            BatchSize::PerIteration,
        )
    });
    group.finish();
}

criterion_group!(benches, controller);
criterion_main!(benches);
