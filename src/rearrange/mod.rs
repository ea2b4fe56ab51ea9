//! Zero-shot rearrangement end to end: a goal image → D³Fields keypoints and
//! correspondence → MPPI over pushes through learned (or simulated) dynamics
//! → Gen3 pushes in rapier, until the keypoints match the goal.

mod avoidance;
mod debris;
mod episode;
mod error;
mod goal;
mod hull;
mod oracle;
mod planner;
mod task;

pub use avoidance::{Avoidance, UNREACHABLE_RADIUS_M};
pub use debris::{SHIPPED_DEBRIS_MODEL, shipped_debris_model};
pub use episode::{
    DynamicsChoice, EpisodeReport, PushRecord, RearrangeParams, SHIPPED_MODEL, StopReason, run_episode, shipped_model,
};
pub use error::{RearrangeError, Result};
pub use goal::{
    Goal, GoalView, RenderedGoal, goal_cost, goal_region, ray_at_height, reference_camera, region_on_table,
    render_goals,
};
pub use hull::{convex_hull, signed_distance};
pub use oracle::SimDynamics;
pub use planner::{
    Borrowed, KeypointCost, PlannedPush, PlannerParams, PushCost, debris_proposals, evaluate, plan_push, proposals,
};
pub use task::{
    DEBRIS_PIECE_M, DEBRIS_PUSHER_RADIUS_M, DEBRIS_PUSHER_WIDTH_M, GoalImageSpec, PlanarPose, Task, TaskObject,
    TaskSpec, WORKSPACE_M, debris_region_radius_m, wrap,
};
