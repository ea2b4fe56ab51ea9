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
pub use debris::{shipped_debris_model, SHIPPED_DEBRIS_MODEL};
pub use episode::{run_episode, shipped_model, DynamicsChoice, EpisodeReport, PushRecord, RearrangeParams, StopReason, SHIPPED_MODEL};
pub use error::{RearrangeError, Result};
pub use goal::{goal_cost, goal_region, ray_at_height, reference_camera, region_on_table, render_goals, Goal, GoalView, RenderedGoal};
pub use hull::{convex_hull, signed_distance};
pub use oracle::SimDynamics;
pub use planner::{debris_proposals, evaluate, plan_push, proposals, Borrowed, KeypointCost, PlannedPush, PlannerParams, PushCost};
pub use task::{debris_region_radius_m, wrap, GoalImageSpec, DEBRIS_PIECE_M, DEBRIS_PUSHER_RADIUS_M, DEBRIS_PUSHER_WIDTH_M, PlanarPose, Task, TaskObject, TaskSpec, WORKSPACE_M};
