//! The rearrangement loop (paper Sec. 3.4, Fig. 2c) in the simulator.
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
//!    `push_budget` pushes are spent.
//!
//! Success is measured with the simulator's ground truth: the mean distance
//! between each object's canonical surface points (100 per object) at its
//! current pose and at its goal pose, in 3D, ≤ `success_m` (2 cm).

use std::ops::ControlFlow;
use std::time::Instant;

use d3fields_core::correspondence::CorrespondenceParams;
use d3fields_core::keypoints::{KeypointParams, Keypoints, sample_keypoints};
use d3fields_core::record::{PushMark, Recorder};
use d3fields_core::tracking::{Tracker, TrackerParams};
use d3fields_core::{Field, FieldParams, QueryOutputs, View};
use d3fields_mppi::{PropNet, PushDynamics, RigidProjection, RolloutParams, checkpoint};
use nalgebra::{Isometry3, Point3};
use sim_rapier::{Push, PushParams, RenderParams, Rendering, Scene};

use super::avoidance::Avoidance;
use super::debris::run_debris_episode;
use super::error::{RearrangeError, Result};
use super::goal::{GoalView, goal_cost, reference_camera, render_goals};
use super::oracle::SimDynamics;
use super::planner::{PlannedPush, PlannerParams, plan_push, proposals};
use super::task::{PlanarPose, Task, TaskSpec, wrap};

/// The trained push dynamics shipped with the crate
/// (`crates/d3fields-mppi/assets/push_dynamics.safetensors`, made by
/// `cargo run --release --example train_dynamics`).
pub const SHIPPED_MODEL: &[u8] = include_bytes!("../../crates/d3fields-mppi/assets/push_dynamics.safetensors");

/// The shipped model, loaded.
pub fn shipped_model() -> Result<PropNet> {
    Ok(checkpoint::from_safetensors(SHIPPED_MODEL)?)
}

/// Which dynamics the planner rolls pushes out with.
#[derive(Debug, Clone, Default)]
pub enum DynamicsChoice {
    /// The learned propagation network (the shipped model when `None`).
    #[default]
    Learned,
    /// A given network.
    Network(Box<PropNet>),
    /// The oracle: copies of the simulator ([`SimDynamics`]).
    Simulator,
}

impl DynamicsChoice {
    /// `gnn` or `sim`, as the command line spells it.
    pub fn name(&self) -> &'static str {
        match self {
            DynamicsChoice::Learned | DynamicsChoice::Network(_) => "gnn",
            DynamicsChoice::Simulator => "sim",
        }
    }
}

impl std::str::FromStr for DynamicsChoice {
    type Err = RearrangeError;
    /// `gnn` (the shipped model) or `sim` (the oracle).
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "gnn" => Ok(DynamicsChoice::Learned),
            "sim" => Ok(DynamicsChoice::Simulator),
            other => Err(RearrangeError::InvalidArgument {
                argument: "dynamics",
                reason: format!("expected \"gnn\" or \"sim\", got {other:?}"),
            }),
        }
    }
}

/// Settings of one rearrangement.
#[derive(Debug, Clone)]
pub struct RearrangeParams {
    /// The dynamics the planner uses.
    pub dynamics: DynamicsChoice,
    /// At most this many pushes.
    pub push_budget: usize,
    /// Stop when the goal cost's RMS error is below this, pixels.
    pub stop_rms_px: f32,
    /// Stop when the best push is predicted to lower the cost by less than
    /// this fraction.
    pub min_improvement: f32,
    /// Re-plans (with `σ` widened by one more multiple each time) allowed
    /// after a plan predicted too little improvement, before stopping.
    pub patience: usize,
    /// Stop when this many executed pushes in a row have not lowered the
    /// measured goal cost (from the tracked keypoints) below `1 −
    /// min_improvement` times the lowest one so far: the model keeps
    /// promising what the scene does not do. 0 = never; objects only (the
    /// debris loop stops on predictions). Default 3.
    pub no_progress_pushes: usize,
    /// During a push, the keypoints are tracked every this much pusher
    /// travel, metres.
    pub track_every_m: f64,
    /// After a push, an object whose tracked keypoints lie on its observed
    /// surface (valid, `|d| < 1 cm`, its label) less often than this
    /// fraction is re-detected: fresh keypoints, matched to the goal again.
    /// 0 turns re-detection off.
    pub redetect_below: f32,
    /// Whether the learned model's predictions are projected onto rigid
    /// motions per object (default: yes; every task object is rigid).
    pub rigid_projection: RigidProjection,
    /// Success threshold of the ground-truth mean keypoint error, metres.
    pub success_m: f64,
    /// The planner.
    pub planner: PlannerParams,
    /// Rendering of the corner views and the goal images.
    pub render: RenderParams,
    /// The field.
    pub field: FieldParams,
    /// Keypoint sampling (the seed is offset by the object index).
    pub keypoints: KeypointParams,
    /// Tracking.
    pub tracker: TrackerParams,
    /// Goal correspondence (the instance is set per object).
    pub correspondence: CorrespondenceParams,
    /// The arm's push skill.
    pub push: PushParams,
    /// The region keypoints are sampled in, `(min, max)` corners, world, metres.
    pub keypoint_bounds_m: ([f32; 3], [f32; 3]),
    /// Debris task: the pusher tip's height above the table, metres (below
    /// the 6 mm pieces' tops; `push.tip_height_m` is for objects).
    pub debris_tip_height_m: f64,
    /// Debris task: success when at least this fraction of the pieces lies
    /// in the goal region (ground truth).
    pub debris_success_fraction: f64,
    /// Debris task: proposal sweeps start at up to this many outlying keypoints.
    pub debris_anchors: usize,
    /// Debris task: the region cost's margin, pixels of the reference camera
    /// ([`d3fields_core::goal_region::GoalRegion::with_margin_px`]): the plan
    /// aims at the region eroded by this much, so pieces end inside, not on
    /// the border (12 px = 1.5 cm on the table).
    pub debris_margin_px: f32,
    /// Debris task: the longest push, metres (replaces
    /// `planner.max_push_m`: a sweep crosses the patch and the region).
    pub debris_max_push_m: f32,
}

impl RearrangeParams {
    /// Whether a goal cost (pixels², mean over keypoints) has reached the
    /// goal: its RMS error is at most [`Self::stop_rms_px`].
    pub(super) fn goal_reached(&self, cost: f32) -> bool {
        cost.max(0.0).sqrt() <= self.stop_rms_px
    }

    /// These settings planning with `dynamics`; the oracle, whose every
    /// rollout is a full simulated push, also gets
    /// [`PlannerParams::for_simulator`].
    ///
    /// ```
    /// use d3fields::rearrange::{DynamicsChoice, RearrangeParams};
    /// let p = RearrangeParams::default().with_dynamics("sim".parse().unwrap());
    /// assert_eq!((p.dynamics.name(), p.planner.samples), ("sim", 8));
    /// ```
    pub fn with_dynamics(self, dynamics: DynamicsChoice) -> Self {
        let planner =
            if matches!(dynamics, DynamicsChoice::Simulator) { self.planner.for_simulator() } else { self.planner };
        Self { dynamics, planner, ..self }
    }
}

impl Default for RearrangeParams {
    fn default() -> Self {
        Self {
            dynamics: DynamicsChoice::Learned,
            push_budget: 15,
            stop_rms_px: 8.0,
            min_improvement: 0.01,
            patience: 2,
            no_progress_pushes: 3,
            track_every_m: 0.01,
            redetect_below: 0.5,
            rigid_projection: RigidProjection::PerInstance,
            success_m: 0.02,
            planner: PlannerParams::default(),
            render: RenderParams::default(),
            field: FieldParams::default(),
            keypoints: KeypointParams::default(),
            tracker: TrackerParams::default(),
            correspondence: CorrespondenceParams { scale: 20.0, ..CorrespondenceParams::default() },
            push: PushParams::default(),
            keypoint_bounds_m: ([-0.45, -0.38, 0.0], [0.42, 0.38, 0.2]),
            debris_tip_height_m: 0.003,
            debris_success_fraction: 0.8,
            debris_anchors: 12,
            debris_max_push_m: 0.3,
            debris_margin_px: 12.0,
        }
    }
}

/// What one push of the loop did.
#[derive(Debug, Clone, PartialEq)]
pub struct PushRecord {
    /// `[sx, sy, ex, ey]`, world, metres.
    pub push: [f32; 4],
    /// Goal cost before the push (pixels², mean over keypoints).
    pub cost_before: f32,
    /// The model's prediction of the cost after it (with penalties).
    pub predicted_cost: f32,
    /// Goal cost after it, from the tracked keypoints.
    pub cost_after: f32,
    /// Ground-truth mean keypoint error before the push, metres.
    pub error_before_m: f64,
    /// Ground-truth mean keypoint error after it, metres.
    pub error_after_m: f64,
    /// After it, the mean distance between the tracked keypoints and where
    /// the simulator's true poses put them (each keypoint fixed in its
    /// object's frame at the first frame), metres: large values mean the
    /// tracker lost the object, not that the plan was bad. Measured before
    /// any re-detection. 0 for debris, whose keypoints are sampled afresh on
    /// every frame.
    pub tracking_error_m: f64,
    /// Whether a lost track was re-detected after this push.
    pub redetected: bool,
    /// Whether the arm could execute it (false: unreachable, nothing moved;
    /// an unreachable plan is normally replanned and not recorded).
    pub executed: bool,
    /// Planning wall time, seconds.
    pub planning_s: f64,
}

/// Why the loop stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// The goal cost fell below the threshold.
    GoalReached,
    /// No push was predicted to improve the cost enough, or there was none
    /// to propose (the goal matches put every object within 5 mm and 2° of
    /// its goal pose, or too few of its keypoints matched the goal).
    NoImprovement,
    /// The push budget was spent.
    BudgetSpent,
    /// [`RearrangeParams::no_progress_pushes`] executed pushes in a row did
    /// not lower the measured cost.
    NoProgress,
}

impl StopReason {
    /// A short name.
    pub fn name(self) -> &'static str {
        match self {
            StopReason::GoalReached => "goal_reached",
            StopReason::NoImprovement => "no_improvement",
            StopReason::BudgetSpent => "budget_spent",
            StopReason::NoProgress => "no_progress",
        }
    }
}

/// The outcome of one rearrangement.
#[derive(Debug, Clone)]
pub struct EpisodeReport {
    /// The task.
    pub task: Task,
    /// Its seed.
    pub seed: u64,
    /// `gnn` or `sim`.
    pub dynamics: &'static str,
    /// Ground-truth mean keypoint error at the start, metres (debris: the
    /// pieces' mean distance outside the goal region).
    pub initial_error_m: f64,
    /// … at the end, metres.
    pub final_error_m: f64,
    /// Per object, the final error, metres.
    pub final_error_per_object_m: Vec<f64>,
    /// Per object, the final `(position error m, |yaw error| rad)` on the
    /// table plane.
    pub final_planar_error: Vec<(f64, f64)>,
    /// How many times a lost track was re-detected (see
    /// [`RearrangeParams::redetect_below`]).
    pub redetections: usize,
    /// Planned pushes the arm could not reach (nothing moved; each was
    /// replanned without spending budget, and the waypoint it failed at
    /// avoided afterwards, see [`super::Avoidance`]).
    pub unreachable_attempts: usize,
    /// Whether `final_error_m ≤ success_m` (debris: whether
    /// `final_fraction_inside ≥ debris_success_fraction`).
    pub success: bool,
    /// Debris: the fraction of pieces in the goal region at the start
    /// (ground truth); `None` for objects.
    pub initial_fraction_inside: Option<f64>,
    /// … at the end.
    pub final_fraction_inside: Option<f64>,
    /// Goal cost at the start and the end (pixels²).
    pub initial_cost: f32,
    /// … at the end.
    pub final_cost: f32,
    /// The pushes, in order.
    pub pushes: Vec<PushRecord>,
    /// Why it stopped.
    pub stop: StopReason,
    /// Wall-clock time of the whole episode, seconds.
    pub wall_s: f64,
    /// The reference camera's view at the start, at the end, and of each goal image.
    pub reference_before: Rendering,
    /// … at the end.
    pub reference_after: Rendering,
    /// … of each goal image (empty when goal views were given).
    pub goal_renderings: Vec<Rendering>,
}

impl EpisodeReport {
    /// Pushes executed (unreachable ones not counted).
    pub fn pushes_executed(&self) -> usize {
        self.pushes.iter().filter(|p| p.executed).count()
    }
    /// Mean planning time per push, seconds.
    pub fn mean_planning_s(&self) -> f64 {
        if self.pushes.is_empty() {
            0.0
        } else {
            self.pushes.iter().map(|p| p.planning_s).sum::<f64>() / self.pushes.len() as f64
        }
    }
}

/// For each keypoint (concatenated over objects), its object's index.
fn instance_of_keypoints(keypoints: &[Keypoints]) -> Vec<usize> {
    keypoints.iter().enumerate().flat_map(|(i, k)| std::iter::repeat_n(i, k.points_in_world.len())).collect()
}

/// Each keypoint of `state` in its object's frame at the scene's true poses
/// (for the ground-truth tracking error).
fn in_object_frames(scene: &Scene, state: &[f32], instance_of: &[usize]) -> Result<Vec<Point3<f64>>> {
    state
        .chunks_exact(3)
        .zip(instance_of)
        .map(|(p, &i)| {
            Ok(scene.pose_in_world((i + 1) as u16)?.inverse_transform_point(&Point3::new(
                p[0] as f64,
                p[1] as f64,
                p[2] as f64,
            )))
        })
        .collect()
}

/// Mean distance between the tracked keypoints and where the true poses put
/// them, metres.
fn tracking_error_m(scene: &Scene, state: &[f32], instance_of: &[usize], in_object: &[Point3<f64>]) -> Result<f64> {
    let mut sum = 0.0;
    for ((p, &i), q) in state.chunks_exact(3).zip(instance_of).zip(in_object) {
        let pose = scene.pose_in_world((i + 1) as u16)?;
        sum += (Point3::new(p[0] as f64, p[1] as f64, p[2] as f64) - pose * q).norm();
    }
    Ok(sum / instance_of.len().max(1) as f64)
}

/// Fraction of `points` the field sees on `instance`'s surface: valid,
/// `|d| < 1 cm` and normalised instance probability above ½.
fn on_instance_fraction(field: &Field, points: &[[f32; 3]], instance: usize) -> Result<f32> {
    let s = field.query(points, None, QueryOutputs { features: false, masks: true, color: false })?;
    let m = field.instances();
    let p = s.masks.unwrap_or_default();
    let on = (0..points.len())
        .filter(|&k| {
            let row = &p[k * m..(k + 1) * m];
            let total: f32 = row.iter().sum();
            s.valid[k] && s.d[k].abs() < 0.01 && total > 0.0 && row.get(instance).is_some_and(|&q| q / total > 0.5)
        })
        .count();
    Ok(on as f32 / points.len().max(1) as f32)
}

/// Renders the corner rig and builds the field.
pub(super) fn observe(scene: &Scene, params: &RearrangeParams) -> Result<(Field, Vec<View>)> {
    let renderings = scene.render_rig(&params.render)?;
    let views = scene
        .camera_rig()
        .cameras()
        .iter()
        .zip(&renderings)
        .map(|(c, r)| r.to_view(&c.camera, scene.num_labels()))
        .collect::<d3fields_core::Result<Vec<_>>>()?;
    Ok((Field::new(views.clone(), params.field)?, views))
}

/// Ground truth: each object's canonical surface points, and its goal pose.
struct Truth {
    points_in_object: Vec<Vec<Point3<f64>>>,
    goal_in_world: Vec<Isometry3<f64>>,
}

impl Truth {
    fn new(task: &TaskSpec, scene: &Scene) -> Result<Self> {
        let mut points_in_object = Vec::new();
        let mut goal_in_world = Vec::new();
        for (i, object) in task.objects.iter().enumerate() {
            let id = (i + 1) as u16;
            let body = scene.object(id)?.bodies.first().ok_or_else(|| RearrangeError::InvalidArgument {
                argument: "task",
                reason: format!("object {id} has no body"),
            })?;
            points_in_object.push(body.geometry.surface_points(100, 0));
            let now = scene.pose_in_world(id)?;
            goal_in_world.push(object.goal.at_height(now.translation.z));
        }
        Ok(Self { points_in_object, goal_in_world })
    }

    /// Per object, the mean distance of its points to their goal positions.
    fn errors_m(&self, scene: &Scene) -> Result<Vec<f64>> {
        self.points_in_object
            .iter()
            .zip(&self.goal_in_world)
            .enumerate()
            .map(|(i, (points, goal))| {
                let pose = scene.pose_in_world((i + 1) as u16)?;
                Ok(points.iter().map(|p| (pose * p - goal * p).norm()).sum::<f64>() / points.len().max(1) as f64)
            })
            .collect()
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

pub(super) fn time_ns(scene: &Scene) -> u64 {
    (scene.steps() as f64 * scene.dt_s() * 1e9) as u64
}

pub(super) fn log_frame(
    recorder: &mut Option<&mut Recorder>,
    scene: &Scene,
    views: &[View],
    keypoints: &[[f32; 3]],
) -> Result<()> {
    if let Some(rec) = recorder.as_deref_mut() {
        let t = time_ns(scene);
        rec.log_views(t, views)?;
        rec.log_keypoints(t, keypoints, 0.004, [40, 220, 90])?;
        let q = scene.robot_joint_positions()?;
        let names: Vec<String> = (1..=q.len()).map(|i| format!("joint_{i}")).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        rec.log_joint_states(t, &names, &q)?;
    }
    Ok(())
}

/// The caller's goal views, or the task's rendered goal images (with their
/// renderings, for pictures).
pub(super) fn goal_views_or_rendered(
    task: &TaskSpec,
    goal_views: Option<Vec<GoalView>>,
    reference: &d3fields_core::Camera,
    params: &RearrangeParams,
) -> Result<(Vec<GoalView>, Vec<Rendering>)> {
    Ok(match goal_views {
        Some(v) => (v, Vec::new()),
        None => {
            let rendered = render_goals(task, reference, &params.render)?;
            let renderings = rendered.iter().map(|g| g.rendering.clone()).collect();
            (rendered.into_iter().map(|g| g.view).collect(), renderings)
        }
    })
}

/// Whether an attempted push was executed: `Some(true)`; `None` when the arm
/// could not reach it and nothing moved — plan again without it, and without
/// spending budget — up to `budget` times, then `Some(false)` (recorded as
/// not executed). The waypoint it failed at goes to `avoid`.
pub(super) fn executed(
    pushed: std::result::Result<sim_rapier::PushReport, sim_rapier::SimError>,
    unreachable: &mut usize,
    budget: usize,
    avoid: &mut Avoidance,
) -> Result<Option<bool>> {
    match pushed {
        Ok(_) => Ok(Some(true)),
        Err(sim_rapier::SimError::Unreachable { target_m, .. }) => {
            avoid.unreachable_xy.push([target_m[0] as f32, target_m[1] as f32]);
            if *unreachable < budget {
                *unreachable += 1;
                Ok(None)
            } else {
                Ok(Some(false))
            }
        }
        Err(e) => Err(e.into()),
    }
}

/// What a loop does with a planned push.
pub(super) enum PlanVerdict {
    /// Execute it.
    Execute,
    /// Plan again (wider, see [`attempt_planner`]).
    Retry,
    /// Stop: [`StopReason::NoImprovement`].
    GiveUp,
}

/// Judges a plan predicted to reach `predicted` from `cost_now`: one that
/// promises less than [`RearrangeParams::min_improvement`] is a stall, and
/// more than [`RearrangeParams::patience`] stalls in a row give up; any
/// other plan is executed and resets `stalls`.
pub(super) fn judge_plan(predicted: f32, cost_now: f32, stalls: &mut usize, params: &RearrangeParams) -> PlanVerdict {
    if predicted > cost_now * (1.0 - params.min_improvement) {
        *stalls += 1;
        return if *stalls > params.patience { PlanVerdict::GiveUp } else { PlanVerdict::Retry };
    }
    *stalls = 0;
    PlanVerdict::Execute
}

/// The measured goal cost of the executed pushes: the lowest so far, and
/// how many pushes in a row have not lowered it by
/// [`RearrangeParams::min_improvement`].
pub(super) struct MeasuredProgress {
    best: f32,
    since_best: usize,
}

impl MeasuredProgress {
    /// Starting from the cost before the first push.
    pub(super) fn new(initial_cost: f32) -> Self {
        Self { best: initial_cost, since_best: 0 }
    }

    /// Records the cost after an executed push and says whether
    /// [`RearrangeParams::no_progress_pushes`] pushes in a row have now
    /// failed to lower it. After a re-detection the cost is that of new
    /// keypoints and goal matches, so the count starts again from it.
    pub(super) fn stalled(&mut self, cost_after: f32, redetected: bool, params: &RearrangeParams) -> bool {
        if redetected || cost_after < self.best * (1.0 - params.min_improvement) {
            self.best = cost_after;
            self.since_best = 0;
        } else {
            self.since_best += 1;
        }
        params.no_progress_pushes > 0 && self.since_best >= params.no_progress_pushes
    }
}

/// The planner of attempt `k` after `stalls` stalls in a row: its own seed,
/// and after a plan that promised too little, a wider search (`σ · (1 +
/// stalls)`) before giving up.
pub(super) fn attempt_planner(params: &RearrangeParams, k: usize, stalls: usize) -> PlannerParams {
    PlannerParams {
        seed: params.planner.seed.wrapping_add(k as u64),
        sigma_m: params.planner.sigma_m * (1.0 + stalls as f32),
        ..params.planner.clone()
    }
}

/// Whether a push showed the model wrong where it was planned — it was not
/// executed, or changed the cost by less than 1 % — so later plans avoid it.
pub(super) fn is_tabu(executed: bool, cost_before: f32, cost_after: f32) -> bool {
    !executed || (cost_after - cost_before).abs() < 0.01 * cost_before
}

/// Logs the pushes a plan considered (the first 64) and the chosen one.
pub(super) fn log_plan(recorder: &mut Option<&mut Recorder>, scene: &Scene, plan: &PlannedPush) -> Result<()> {
    if let Some(rec) = recorder.as_deref_mut() {
        let as_push = |u: &[f32; 4]| PushMark {
            start_in_world: [u[0] as f64, u[1] as f64, 0.01],
            end_in_world: [u[2] as f64, u[3] as f64, 0.01],
        };
        let mut logged: Vec<PushMark> = plan.considered.iter().take(64).map(as_push).collect();
        logged.push(as_push(&plan.push));
        rec.log_pushes(time_ns(scene), &logged)?;
    }
    Ok(())
}

/// Runs one rearrangement of `task`. `goal_views` replaces the rendered goal
/// images (e.g. descriptor maps from a foundation model); `recorder` receives
/// views, keypoints, goal points, the considered and chosen pushes, and the
/// arm's joint states.
pub fn run_episode(
    task: &TaskSpec,
    params: &RearrangeParams,
    goal_views: Option<Vec<GoalView>>,
    mut recorder: Option<&mut Recorder>,
) -> Result<EpisodeReport> {
    let started = Instant::now();
    if params.push_budget == 0 {
        return Err(RearrangeError::InvalidArgument { argument: "push_budget", reason: "must be at least 1".into() });
    }
    if task.task == Task::Debris {
        return run_debris_episode(task, params, goal_views, recorder);
    }
    let mut scene = Scene::new(&task.scene_spec())?;
    let reference = reference_camera()?;
    let (views, goal_renderings) = goal_views_or_rendered(task, goal_views, &reference, params)?;
    let truth = Truth::new(task, &scene)?;

    // First frame: keypoints per object.
    let (field, field_views) = observe(&scene, params)?;
    let mut tracker = Tracker::new(params.tracker);
    let mut keypoints: Vec<Keypoints> = Vec::new();
    for i in 0..task.objects.len() {
        let kp = sample_keypoints(
            &field,
            i + 1,
            params.keypoint_bounds_m,
            &KeypointParams { seed: params.keypoints.seed + i as u64, ..params.keypoints },
        )?;
        tracker.add(kp.clone())?;
        keypoints.push(kp);
    }
    let mut goal = goal_cost(&views, &keypoints, &params.correspondence)?;
    let mut instance_of = instance_of_keypoints(&keypoints);
    let current = |tracker: &Tracker| -> Vec<f32> {
        tracker.tracks().iter().flat_map(|t| t.points_in_world.iter().flatten().copied()).collect()
    };
    let mut state = current(&tracker);
    let mut keypoints_in_object = in_object_frames(&scene, &state, &instance_of)?;
    if let Some(rec) = recorder.as_deref_mut() {
        let goal_points: Vec<[f32; 3]> = goal
            .targets_xy
            .iter()
            .zip(state.chunks_exact(3))
            .filter_map(|(g, p)| g.map(|g| [g[0], g[1], p[2]]))
            .collect();
        rec.log_point_cloud(time_ns(&scene), &goal_points, &vec![[255, 60, 200]; goal_points.len()])?;
    }
    log_frame(
        &mut recorder,
        &scene,
        &field_views,
        &tracker.tracks().iter().flat_map(|t| t.points_in_world.clone()).collect::<Vec<_>>(),
    )?;

    let net = match &params.dynamics {
        DynamicsChoice::Learned => Some(shipped_model()?),
        DynamicsChoice::Network(net) => Some((**net).clone()),
        DynamicsChoice::Simulator => None,
    };
    let model_for = |instance_of: &[usize]| -> Result<Option<PushDynamics>> {
        Ok(net
            .clone()
            .map(|net| {
                PushDynamics::new(
                    net,
                    instance_of.iter().map(|&i| i as u32).collect(),
                    RolloutParams {
                        step_length: 0.02,
                        pusher_height: 0.0,
                        rigid: params.rigid_projection,
                        ..RolloutParams::default()
                    },
                )
            })
            .transpose()?)
    };
    let mut learned = model_for(&instance_of)?;
    let mut redetections = 0;

    let reference_before = scene.render(&reference, &params.render)?;
    let initial_cost = goal.cost.cost(state.as_chunks::<3>().0)?;
    let initial_error_m = mean(&truth.errors_m(&scene)?);
    let mut pushes = Vec::new();
    let mut stop = StopReason::BudgetSpent;
    let mut cost_now = initial_cost;
    let mut stalls = 0;
    let mut progress = MeasuredProgress::new(initial_cost);
    let mut avoid = Avoidance::new();
    let mut unreachable = 0;
    for k in 0..3 * params.push_budget + params.patience {
        if pushes.len() >= params.push_budget {
            break;
        }
        if params.goal_reached(cost_now) {
            stop = StopReason::GoalReached;
            break;
        }
        let error_before_m = mean(&truth.errors_m(&scene)?);
        let planner = attempt_planner(params, k, stalls);
        let candidates = proposals(&state, &instance_of, &goal.targets_xy, &planner);
        if candidates.is_empty() {
            // The goal matches put every object within 5 mm and 2° of its
            // goal (or too few keypoints matched): nothing to propose.
            stop = StopReason::NoImprovement;
            break;
        }
        let plan = match &learned {
            Some(model) => plan_push(model, &goal.cost, &state, &instance_of, candidates, &avoid, &planner)?,
            None => {
                let poses = (0..task.objects.len())
                    .map(|i| Ok(((i + 1) as u16, scene.pose_in_world((i + 1) as u16)?)))
                    .collect::<Result<Vec<_>>>()?;
                let oracle = SimDynamics::new(task.scene_spec(), poses, instance_of.clone(), params.push.clone());
                plan_push(&oracle, &goal.cost, &state, &instance_of, candidates, &avoid, &planner)?
            }
        };
        match judge_plan(plan.predicted_cost, cost_now, &mut stalls, params) {
            PlanVerdict::Execute => {}
            PlanVerdict::Retry => continue,
            PlanVerdict::GiveUp => {
                stop = StopReason::NoImprovement;
                break;
            }
        }
        log_plan(&mut recorder, &scene, &plan)?;
        let u = plan.push;
        // Track part-way along the push too: the tracker follows small
        // inter-frame motions, not a whole push at once.
        let mut next_mark = params.track_every_m;
        let mut failure: Option<RearrangeError> = None;
        let pushed = scene.execute_push_observed(
            &Push::new([u[0] as f64, u[1] as f64], [u[2] as f64, u[3] as f64]),
            &params.push,
            |scene, step| {
                if step.push_progress_m.is_some_and(|s| s >= next_mark) {
                    next_mark += params.track_every_m;
                    let tracked = observe(scene, params).and_then(|(field, _)| Ok(tracker.step(&field)?));
                    if let Err(e) = tracked {
                        failure = Some(e);
                        return ControlFlow::Break(());
                    }
                }
                ControlFlow::Continue(())
            },
        );
        if let Some(e) = failure {
            return Err(e);
        }
        let Some(executed) = executed(pushed, &mut unreachable, params.push_budget, &mut avoid)? else {
            avoid.tabu.push(u);
            continue;
        };
        let mut tracking_error_after_m = None;
        let mut redetected = false;
        if executed {
            let (field, field_views) = observe(&scene, params)?;
            tracker.step(&field)?;
            tracking_error_after_m =
                Some(tracking_error_m(&scene, &current(&tracker), &instance_of, &keypoints_in_object)?);
            // A track whose keypoints no longer sit on their object's
            // observed surface is lost (a fast turn can leave the tracker's
            // local optimum): sample that object's keypoints afresh and
            // match them to the goal again.
            let mut lost = false;
            for (i, track) in tracker.tracks().iter().enumerate() {
                let frac = on_instance_fraction(&field, &track.points_in_world, track.instance)?;
                if frac < params.redetect_below {
                    let seed = params.keypoints.seed + i as u64 + 1000 * (pushes.len() as u64 + 1);
                    keypoints[i] = sample_keypoints(
                        &field,
                        track.instance,
                        params.keypoint_bounds_m,
                        &KeypointParams { seed, ..params.keypoints },
                    )?;
                    lost = true;
                } else {
                    keypoints[i] = Keypoints { points_in_world: track.points_in_world.clone(), ..keypoints[i].clone() };
                }
            }
            if lost {
                redetections += 1;
                redetected = true;
                tracker = Tracker::new(params.tracker);
                for k in &keypoints {
                    tracker.add(k.clone())?;
                }
                goal = goal_cost(&views, &keypoints, &params.correspondence)?;
                instance_of = instance_of_keypoints(&keypoints);
                learned = model_for(&instance_of)?;
                keypoints_in_object = in_object_frames(&scene, &current(&tracker), &instance_of)?;
                // The pushes that moved nothing were judged with the lost keypoints.
                avoid.tabu.clear();
            }
            state = current(&tracker);
            log_frame(&mut recorder, &scene, &field_views, state.as_chunks::<3>().0)?;
        }
        let cost_after = goal.cost.cost(state.as_chunks::<3>().0)?;
        if is_tabu(executed, cost_now, cost_after) {
            avoid.tabu.push(u);
        }
        let error_after_m = mean(&truth.errors_m(&scene)?);
        let tracking_error_m = match tracking_error_after_m {
            Some(e) => e,
            None => tracking_error_m(&scene, &state, &instance_of, &keypoints_in_object)?,
        };
        pushes.push(PushRecord {
            push: u,
            cost_before: cost_now,
            predicted_cost: plan.predicted_cost,
            cost_after,
            error_before_m,
            error_after_m,
            tracking_error_m,
            redetected,
            executed,
            planning_s: plan.planning_s,
        });
        cost_now = cost_after;
        if executed && progress.stalled(cost_after, redetected, params) && !params.goal_reached(cost_now) {
            stop = StopReason::NoProgress;
            break;
        }
    }
    let per_object = truth.errors_m(&scene)?;
    let final_planar_error = task
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let now = PlanarPose::of(&scene.pose_in_world((i + 1) as u16)?);
            Ok(((now.x_m - o.goal.x_m).hypot(now.y_m - o.goal.y_m), wrap(now.yaw_rad - o.goal.yaw_rad).abs()))
        })
        .collect::<Result<Vec<_>>>()?;
    let final_error_m = mean(&per_object);
    Ok(EpisodeReport {
        task: task.task,
        seed: task.seed,
        dynamics: params.dynamics.name(),
        initial_error_m,
        final_error_m,
        final_error_per_object_m: per_object,
        final_planar_error,
        redetections,
        unreachable_attempts: avoid.unreachable_xy.len(),
        success: final_error_m <= params.success_m,
        initial_fraction_inside: None,
        final_fraction_inside: None,
        initial_cost,
        final_cost: cost_now,
        pushes,
        stop,
        wall_s: started.elapsed().as_secs_f64(),
        reference_before,
        reference_after: scene.render(&reference, &params.render)?,
        goal_renderings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unreachable_at(x: f64, y: f64) -> std::result::Result<sim_rapier::PushReport, sim_rapier::SimError> {
        Err(sim_rapier::SimError::Unreachable { target_m: [x, y, 0.12], error_m: 0.05, pointing_error_rad: 0.0 })
    }

    #[test]
    fn executed_replans_unreachable_pushes_within_the_budget_and_records_where_they_failed() {
        let mut avoid = Avoidance::new();
        let mut unreachable = 0;
        // Two replans allowed: the first two failures plan again (None), the
        // third is recorded as not executed; every failure's waypoint is kept.
        assert_eq!(executed(unreachable_at(0.5, 0.1), &mut unreachable, 2, &mut avoid).unwrap(), None);
        assert_eq!(executed(unreachable_at(0.6, 0.2), &mut unreachable, 2, &mut avoid).unwrap(), None);
        assert_eq!(executed(unreachable_at(0.7, 0.3), &mut unreachable, 2, &mut avoid).unwrap(), Some(false));
        assert_eq!(unreachable, 2);
        assert_eq!(avoid.unreachable_xy, vec![[0.5, 0.1], [0.6, 0.2], [0.7, 0.3]]);
        assert!(avoid.presumed_unreachable([0.51, 0.1]) && !avoid.presumed_unreachable([0.0, 0.0]));
        // A push that ran is executed and changes nothing.
        let ran = sim_rapier::PushReport {
            planned_tip_path_in_world: Vec::new(),
            tip_path_in_world: Vec::new(),
            max_push_tracking_error_m: 0.0,
            steps: 1,
            sim_duration_s: 0.0,
            planning_wall_s: 0.0,
            physics_wall_s: 0.0,
        };
        assert_eq!(executed(Ok(ran), &mut unreachable, 2, &mut avoid).unwrap(), Some(true));
        assert_eq!(avoid.unreachable_xy.len(), 3);
        // Any other simulator error is an error.
        let diverged = Err(sim_rapier::SimError::Diverged("test".into()));
        assert!(executed(diverged, &mut unreachable, 2, &mut avoid).is_err());
    }

    /// Three executed pushes in a row that do not lower the lowest measured
    /// cost by 1 % stop the loop; a push that does, or a re-detection,
    /// starts the count again; 0 never stops.
    #[test]
    fn measured_progress_stalls_after_pushes_that_do_not_lower_the_cost() {
        let params = RearrangeParams::default();
        assert_eq!((params.no_progress_pushes, params.min_improvement), (3, 0.01));
        let mut p = MeasuredProgress::new(1000.0);
        // 1000 → 500 improves; 496 is within 1 % of 500, 600 worse, 497 within 1 %.
        let stalled: Vec<bool> = [500.0, 496.0, 600.0, 497.0].iter().map(|&c| p.stalled(c, false, &params)).collect();
        assert_eq!(stalled, [false, false, false, true]);
        let mut p = MeasuredProgress::new(1000.0);
        // 400 is a new best and resets the count; so does a re-detection at a higher cost.
        let stalled: Vec<bool> = [1000.0, 995.0, 400.0, 400.0, 401.0, 900.0, 899.0, 898.0, 897.0]
            .iter()
            .zip([false, false, false, false, false, true, false, false, false])
            .map(|(&c, redetected)| p.stalled(c, redetected, &params))
            .collect();
        assert_eq!(stalled, [false, false, false, false, false, false, false, false, true]);
        let off = RearrangeParams { no_progress_pushes: 0, ..RearrangeParams::default() };
        let mut p = MeasuredProgress::new(1.0);
        assert!((0..20).all(|_| !p.stalled(2.0, false, &off)));
    }
}
