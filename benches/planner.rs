//! The push planner on a real decision: `d3fields::rearrange::plan_push`
//! through the shipped learned dynamics from the state of push_single
//! seed 0's first decision (the controller's keypoints, goal and proposals
//! after the first frame), with the default planner settings: the
//! proposals rolled out, then 2 MPPI iterations of 128 samples.
//!
//! - `planner/plan_push_single_seed0`: one whole `plan_push`.
//! - `planner/proposals_push_single_seed0`: the proposals' rollouts alone
//!   (`d3fields::rearrange::evaluate`), the part of a plan before MPPI.
//!
//! The chosen push and its predicted cost are printed, so that a change
//! meant to be bit-exact can be checked against its peer's line.
//!
//! `cargo bench --bench planner`

use criterion::{Criterion, criterion_group, criterion_main};
use d3fields::rearrange::{
    Avoidance, Controller, ControllerGoal, ControllerSettings, GoalView, Ids, Observation, PushCost, RearrangeParams,
    Robot, SimRobot, Skill, Task, TaskSpec, WorkspaceBox, evaluate, plan_push, proposals, reference_camera,
    render_goals, shipped_model,
};
use d3fields_mppi::{PushDynamics, RolloutParams};
use std::hint::black_box;

fn must<T, E: std::fmt::Display>(r: Result<T, E>, what: &str) -> T {
    match r {
        Ok(v) => v,
        Err(e) => panic!("{what}: {e}"),
    }
}

fn planner(c: &mut Criterion) {
    let task = must(TaskSpec::new(Task::PushSingle, 0), "task");
    let params = RearrangeParams::default();
    let views: Vec<GoalView> = must(render_goals(&task, &must(reference_camera(), "camera"), &params.render), "goals")
        .into_iter()
        .map(|g| g.view)
        .collect();
    let classes = task.objects.iter().map(|o| o.category.code() as u32).collect();
    let workspace = must(WorkspaceBox::simulator(&params), "workspace");
    let settings = ControllerSettings { params: params.clone(), ids: Ids::Consistent, workspace, skill: Skill::Push };
    let mut controller = must(Controller::new(ControllerGoal { views, classes }, settings), "controller");
    let mut robot = must(SimRobot::for_task(&task, params.clone()), "robot");
    must(
        controller.observe(Observation { views: must(robot.observe(), "observe"), ..Observation::default() }),
        "first",
    );
    let state = controller.keypoints_in_world().to_vec();
    let object_of = controller.object_of_keypoints().to_vec();
    let targets = controller.goal_targets_xy().to_vec();
    let Some(goal) = controller.goal() else { panic!("no goal after the first frame") };
    let cost = &goal.cost;
    let dynamics = must(
        PushDynamics::new(
            must(shipped_model(), "model"),
            object_of.iter().map(|&i| i as u32).collect(),
            RolloutParams { step_length: 0.02, rigid: params.rigid_projection, ..RolloutParams::default() },
        ),
        "dynamics",
    );
    let planner = params.planner.clone();
    let avoid = Avoidance::default();
    let candidates = proposals(&state, &object_of, &targets, &planner);
    let plan = must(plan_push(&dynamics, cost, &state, &object_of, candidates.clone(), &avoid, &planner), "plan");
    println!(
        "planner: {} keypoints, {} proposals; push {:?} (bits {:08x?}), predicted cost {} (bits {:08x})",
        object_of.len(),
        candidates.len(),
        plan.push,
        plan.push.map(f32::to_bits),
        plan.predicted_cost,
        plan.predicted_cost.to_bits()
    );
    let push_cost = must(PushCost::new(cost, &state, &object_of, &avoid, &planner), "cost");
    let mut group = c.benchmark_group("planner");
    group.sample_size(10);
    group.bench_function("plan_push_single_seed0", |b| {
        b.iter(|| {
            black_box(must(
                plan_push(&dynamics, cost, &state, &object_of, candidates.clone(), &avoid, &planner),
                "plan",
            ))
        })
    });
    group.bench_function("proposals_push_single_seed0", |b| {
        b.iter(|| black_box(evaluate(&dynamics, &push_cost, &state, &candidates, planner.chunk_size)))
    });
    group.finish();
}

criterion_group!(benches, planner);
criterion_main!(benches);
