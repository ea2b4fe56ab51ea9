//! Zero-shot rearrangement end to end: a goal image → D³Fields keypoints and
//! correspondence → MPPI over pushes through learned (or simulated) dynamics
//! → Gen3 pushes in rapier, until the keypoints match the goal.
//!
//! The rooms: [`run_episode`] (`run.rs`) hands a task to its loop, the
//! object tasks' (`episode.rs`: the [`Controller`] of `controller/`, which
//! needs no simulator, driving the [`SimRobot`] of `sim_robot.rs`, whose views are
//! `sim_views.rs`') or
//! debris' (`debris.rs`); both run the shared steps of `step.rs` (plan,
//! judge, the tabu pushes, the progress stop) with their settings from `params.rs`, the networks of `model.rs`,
//! the ground truth of `truth.rs` and the recording of `log.rs`, and report
//! in the types of `report.rs`. Planning is `planner.rs` (with `hull.rs`,
//! `planar_fit.rs`, `avoidance.rs` and `object_count.rs`, and the oracle of `oracle.rs`), the
//! check that a plan touches an object `contact.rs`, goals `goal.rs` (and
//! the floor perception leaves, `goal_floor.rs`), tasks
//! `task.rs`. The success benchmark's work units and its one table and JSON
//! formatter are `bench.rs`.

mod avoidance;
mod bench;
mod contact;
mod controller;
mod debris;
mod episode;
mod goal;
mod goal_assignment;
mod goal_floor;
mod hull;
mod keypoint_truth;
mod log;
mod model;
mod object_count;
mod oracle;
mod params;
mod perception;
mod pick_place;
mod placement;
mod planar_fit;
mod planner;
mod report;
mod run;
mod sim_robot;
mod sim_views;
mod start;
mod step;
mod task;
mod truth;

pub use crate::error::{Error as RearrangeError, Result};
pub use avoidance::{Avoidance, UNREACHABLE_RADIUS_M};
pub use bench::{
    BENCH_DESCRIPTORS, BENCH_DYNAMICS, BENCH_FIRST_SEED, BENCH_IDS, BENCH_SEEDS, BENCH_TABLE_HEADER, BENCH_TIMING_KEYS,
    BenchDescriptors, BenchSettings, BenchUnit, EpisodeSummary, RIGID_DYNAMICS, bench_ids_name, bench_json, bench_row,
    bench_skip_reason, bench_table, bench_units, bench_units_with_ids, run_bench_unit,
};
pub use contact::{Footprints, Pusher};
pub use controller::{
    CameraView, Controller, ControllerGoal, ControllerSettings, ControllerStep, Decision, Execution, GRASP_SLACK_M,
    Ids, Observation, Observed, Oracle, Outcome, Report, Robot, WorkspaceBox,
};
pub use goal::{
    Goal, GoalView, RenderedGoal, goal_cost, goal_region, ray_at_height, reference_camera, region_on_table,
    render_goals,
};
pub use hull::{convex_hull, signed_distance};
pub use model::{SHIPPED_DEBRIS_MODEL, SHIPPED_MODEL, shipped_debris_model, shipped_model};
pub use oracle::SimDynamics;
pub use params::{DebrisParams, DynamicsChoice, FinePushes, PickPlaceTaskParams, RearrangeParams};
pub use planar_fit::RobustGoal;
pub use planner::{
    Borrowed, KeypointCost, PlannedPush, PlannerParams, PushCost, debris_proposals, evaluate, plan_push, proposals,
};
pub use report::{EpisodeReport, GoalBelief, IDLE_PUSH_M, PushRecord, StopReason};
pub use run::run_episode;
pub use sim_robot::SimRobot;
pub use task::{
    DEBRIS_PIECE_M, DEBRIS_PUSHER_RADIUS_M, DEBRIS_PUSHER_WIDTH_M, GoalImageSpec, MUG_PAD_RADIUS_M,
    PICK_PLACE_WORKSPACE_M, PlanarPose, Skill, Task, TaskObject, TaskSpec, WORKSPACE_M, debris_region_radius_m, wrap,
};
