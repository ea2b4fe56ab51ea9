//! The push skill.
//!
//! A push `start → end` on the table plane is executed at tip height `h`
//! (default 1 cm) as four segments: a joint-space transit from the current
//! posture to above the start (at `h_a`), a straight descent to
//! `(start, h)`, a straight line to `(end, h)` at `v` (default 0.1 m/s), and
//! a straight lift to `(end, h_a)`; optionally a joint-space return to the
//! parked posture. Straight segments are sampled every `Δs` and solved by
//! [IK](crate::ik) with each solution seeding the next; the whole plan is
//! solved before anything moves, and any unreachable waypoint is an error.
//! Waypoint `k` of a straight segment is reached at
//!
//! ```text
//! t_k = t_{k−1} + max( Δs / v ,  maxᵢ |q_k,i − q_{k−1},i| / (η · q̇_max,i) )
//! ```
//!
//! so the tip never exceeds `v` and no joint exceeds the fraction `η` of its
//! velocity limit. The motors track the piecewise-linear `q*(t)` with the
//! velocity feed-forward `q̇*(t)`.
//!
//! With a paddle ([`SceneSpec::pusher_width_m`](crate::SceneSpec::pusher_width_m) > 0) every
//! waypoint also holds the tool's `x` axis along the push direction, so the
//! paddle's face stays across it.

use std::ops::{ControlFlow, Range};
use std::time::Instant;

use nalgebra::{Point3, Vector3};

use crate::error::{Result, SimError};
use crate::ik::{GEN3_PARK_Q, IkParams};
use crate::scene::Scene;
use crate::trajectory::{Clock, Knot, ToolDown, check_posture, check_timing, transit_timed};

/// A push on the table plane, world frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Push {
    /// Where the tip comes down, `(x, y)`.
    pub start: [f64; 2],
    /// Where the tip stops, `(x, y)`.
    pub end: [f64; 2],
}

impl Push {
    /// A push from `start` to `end`.
    ///
    /// ```
    /// let p = sim_rapier::Push::new([0.0, -0.1], [0.0, 0.1]);
    /// assert!((p.length_m() - 0.2).abs() < 1e-12);
    /// ```
    pub fn new(start: [f64; 2], end: [f64; 2]) -> Self {
        Self { start, end }
    }

    /// The push length, metres.
    pub fn length_m(&self) -> f64 {
        ((self.end[0] - self.start[0]).powi(2) + (self.end[1] - self.start[1]).powi(2)).sqrt()
    }
}

/// Settings of the push skill.
#[derive(Debug, Clone, PartialEq)]
pub struct PushParams {
    /// Tip height `h` above the table during the push, metres.
    pub tip_height_m: f64,
    /// Tip height `h_a` of the approach and lift, metres.
    pub approach_height_m: f64,
    /// Tip speed `v` along the push, m/s.
    pub speed_m_s: f64,
    /// Tip speed of the descent and lift, m/s.
    pub vertical_speed_m_s: f64,
    /// The arm's Cartesian speed limit; `speed_m_s` and `vertical_speed_m_s`
    /// above it are rejected, m/s.
    pub max_cartesian_speed_m_s: f64,
    /// Fraction `η` of the joint velocity limits the plan may use.
    pub joint_speed_fraction: f64,
    /// Waypoint spacing `Δs` of straight segments, metres.
    pub waypoint_spacing_m: f64,
    /// Steps held at the end of the plan so the arm and objects settle.
    pub settle_steps: usize,
    /// The posture the arm returns to afterwards (`None`: stay above the end).
    pub return_to: Option<Vec<f64>>,
    /// IK settings.
    pub ik: IkParams,
}

impl Default for PushParams {
    fn default() -> Self {
        Self {
            tip_height_m: 0.01,
            approach_height_m: 0.12,
            speed_m_s: 0.1,
            vertical_speed_m_s: 0.1,
            max_cartesian_speed_m_s: 0.5,
            joint_speed_fraction: 0.5,
            waypoint_spacing_m: 0.005,
            settle_steps: 120,
            return_to: Some(GEN3_PARK_Q.to_vec()),
            ik: IkParams::default(),
        }
    }
}

/// What a push did.
#[derive(Debug, Clone, PartialEq)]
pub struct PushReport {
    /// The planned tip waypoints, world frame (straight segments only).
    pub planned_tip_path_in_world: Vec<Point3<f64>>,
    /// `(time since the push began in s, tip position)` of the executed
    /// motion as rapier simulated it, one per physics step, world frame.
    pub tip_path_in_world: Vec<(f64, Point3<f64>)>,
    /// Largest distance between the simulated and the planned tip during the
    /// straight line `start → end`, metres.
    pub max_push_tracking_error_m: f64,
    /// Physics steps taken.
    pub steps: usize,
    /// Simulated duration, seconds.
    pub sim_duration_s: f64,
    /// Wall-clock time spent planning (IK), seconds.
    pub planning_wall_s: f64,
    /// Wall-clock time spent stepping the physics, seconds.
    pub physics_wall_s: f64,
}

/// A planned push.
struct PushPlan {
    /// The joint-space knots.
    knots: Vec<Knot>,
    /// The knots that end a segment of the push line `start → end`.
    pushing: Range<usize>,
    /// The planned tip waypoints of the straight segments, world frame.
    planned: Vec<Point3<f64>>,
}

/// One physics step of an executing push, as [`Scene::execute_push_observed`]
/// reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PushStep {
    /// Physics steps taken since the push began (1 for the first).
    pub step: usize,
    /// Time since the push began, seconds.
    pub t_s: f64,
    /// The simulated tip after this step, world frame.
    pub tip_in_world: Point3<f64>,
    /// During the straight line `start → end`: how far along it the *planned*
    /// tip is, metres (`0` at `start`, the push length at `end`); `None` in
    /// the other segments.
    pub push_progress_m: Option<f64>,
}

impl Scene {
    /// Plans and executes `push`. Nothing moves if any waypoint is
    /// unreachable ([`SimError::Unreachable`]) or the settings are invalid
    /// ([`SimError::InvalidArgument`]).
    pub fn execute_push(&mut self, push: &Push, params: &PushParams) -> Result<PushReport> {
        self.execute_push_observed(push, params, |_, _| ControlFlow::Continue(()))
    }

    /// [`Scene::execute_push`], calling `observe` with the scene after every
    /// physics step, e.g. to record object poses part-way along the push.
    /// Returning [`ControlFlow::Break`] stops the push there (the arm stays
    /// where it is; the report covers the steps taken).
    ///
    /// ```
    /// use std::ops::ControlFlow;
    /// use sim_rapier::{Category, ObjectSpec, Push, PushParams, Scene, SceneSpec};
    /// let mut scene = Scene::new(&SceneSpec::with_objects(1, vec![ObjectSpec::at(Category::Box, 0.0, 0.0, 0.0)])).unwrap();
    /// let mut halfway = None;
    /// let push = Push::new([-0.1, 0.0], [0.0, 0.0]);
    /// scene.execute_push_observed(&push, &PushParams::default(), |scene, step| {
    ///     if step.push_progress_m.is_some_and(|s| s >= 0.05) {
    ///         halfway = Some(scene.pose_in_world(1).unwrap());
    ///         return ControlFlow::Break(());
    ///     }
    ///     ControlFlow::Continue(())
    /// }).unwrap();
    /// assert!(halfway.is_some());
    /// ```
    pub fn execute_push_observed(
        &mut self,
        push: &Push,
        params: &PushParams,
        mut observe: impl FnMut(&Scene, &PushStep) -> ControlFlow<()>,
    ) -> Result<PushReport> {
        check(push, params)?;
        let planning_started = Instant::now();
        let PushPlan { knots, pushing, planned } = self.plan_push(push, params)?;
        let planning_wall_s = planning_started.elapsed().as_secs_f64();

        let base = *self.robot.base_in_world();
        let dt = self.dt_s();
        let end_t = knots.last().map_or(0.0, |k| k.t_s);
        if end_t > MAX_PUSH_DURATION_S {
            return Err(SimError::InvalidArgument {
                argument: "speed_m_s",
                reason: format!(
                    "the push would take {end_t:.1} s of simulated time at speed_m_s = {} and vertical_speed_m_s = {}, \
                     more than the {MAX_PUSH_DURATION_S} s limit (MAX_PUSH_DURATION_S): raise the speeds",
                    params.speed_m_s, params.vertical_speed_m_s
                ),
            });
        }
        let total_steps = (end_t / dt).ceil() as usize + params.settle_steps;
        let mut tip_path = Vec::with_capacity(total_steps);
        let mut max_err: f64 = 0.0;
        let length = push.length_m().max(1e-12);
        let direction = [(push.end[0] - push.start[0]) / length, (push.end[1] - push.start[1]) / length];
        let mut clock = Clock::default();
        self.follow(&knots, params.settle_steps, &mut clock, |scene, target| {
            let tip = scene.tool_point_in_world()?;
            let mut push_progress_m = None;
            if pushing.contains(&target.segment) && target.moving {
                let planned_tip = base * scene.robot.model().forward_kinematics(target.q)?.tool_point_in_base;
                max_err = max_err.max((tip - planned_tip).norm());
                let along =
                    (planned_tip.x - push.start[0]) * direction[0] + (planned_tip.y - push.start[1]) * direction[1];
                push_progress_m = Some(along);
            }
            tip_path.push((target.t_s, tip));
            Ok(observe(scene, &PushStep { step: target.step, t_s: target.t_s, tip_in_world: tip, push_progress_m }))
        })?;
        Ok(PushReport {
            planned_tip_path_in_world: planned,
            tip_path_in_world: tip_path,
            max_push_tracking_error_m: max_err,
            steps: clock.steps,
            sim_duration_s: clock.steps as f64 * dt,
            planning_wall_s,
            physics_wall_s: clock.physics_wall_s,
        })
    }

    fn plan_push(&self, push: &Push, params: &PushParams) -> Result<PushPlan> {
        let length = push.length_m();
        let along_in_world = if length > 1e-9 {
            Vector3::new((push.end[0] - push.start[0]) / length, (push.end[1] - push.start[1]) / length, 0.0)
        } else {
            Vector3::x()
        };
        let tool_x_in_world = (self.spec().pusher_width_m > 0.0).then_some(along_in_world);
        let arm = ToolDown::new(self, &params.ik, params.joint_speed_fraction);
        let above_start = Point3::new(push.start[0], push.start[1], params.approach_height_m);
        let at_start = Point3::new(push.start[0], push.start[1], params.tip_height_m);
        let at_end = Point3::new(push.end[0], push.end[1], params.tip_height_m);
        let above_end = Point3::new(push.end[0], push.end[1], params.approach_height_m);

        let q_now = self.robot_joint_positions()?;
        let q_above_start = arm.solve(above_start, tool_x_in_world, &params.ik.home_q)?;
        // Joint-space transit, split into short knots so the motors follow a smooth ramp.
        let transit = arm.joint_time(&q_now, &q_above_start).max(0.5);
        let mut knots = vec![Knot { t_s: 0.0, q: q_now }];
        transit_timed(&mut knots, &q_above_start, |s| transit * s * 1.5);
        let mut planned = Vec::new();
        let mut pushing = 0..0;
        let segments = [
            (above_start, at_start, params.vertical_speed_m_s, false),
            (at_start, at_end, params.speed_m_s, true),
            (at_end, above_end, params.vertical_speed_m_s, false),
        ];
        for (from, to, speed, is_push) in segments {
            let first = knots.len();
            arm.straight(&mut knots, (to - from).norm(), params.waypoint_spacing_m, speed, |s, previous| {
                let p = from + (to - from) * s;
                planned.push(p);
                arm.solve(p, tool_x_in_world, previous)
            })?;
            if is_push {
                pushing = first..knots.len();
            }
        }
        if let Some(q_back) = &params.return_to {
            check_posture(self.robot.model(), q_back, "PushParams::return_to")?;
            arm.transit(&mut knots, q_back);
        }
        Ok(PushPlan { knots, pushing, planned })
    }
}

/// The longest push [`Scene::execute_push`] runs, in simulated seconds
/// (approach, push and retreat): a default push takes about 5 s; a speed so
/// slow that the push would take longer is refused before anything moves
/// (at the default 240 Hz, 28 800 physics steps).
pub const MAX_PUSH_DURATION_S: f64 = 120.0;

fn check(push: &Push, params: &PushParams) -> Result<()> {
    if push.start.iter().chain(&push.end).any(|v| !v.is_finite()) {
        return Err(SimError::InvalidArgument { argument: "push", reason: "non-finite start or end".into() });
    }
    let speeds =
        [("PushParams::speed_m_s", params.speed_m_s), ("PushParams::vertical_speed_m_s", params.vertical_speed_m_s)];
    for (argument, v) in speeds {
        if !(v.is_finite() && v > 0.0 && v <= params.max_cartesian_speed_m_s) {
            return Err(SimError::InvalidArgument {
                argument,
                reason: format!("{v} must be in (0, {}] m/s", params.max_cartesian_speed_m_s),
            });
        }
    }
    let heights_ok = params.tip_height_m.is_finite()
        && params.tip_height_m >= 0.0
        && params.approach_height_m.is_finite()
        && params.approach_height_m >= params.tip_height_m;
    if !heights_ok {
        return Err(SimError::InvalidArgument {
            argument: "PushParams::tip_height_m",
            reason: format!(
                "{} must be finite, ≥ 0 and at most approach_height_m = {}",
                params.tip_height_m, params.approach_height_m
            ),
        });
    }
    check_timing(
        params.waypoint_spacing_m,
        params.joint_speed_fraction,
        ["PushParams::waypoint_spacing_m", "PushParams::joint_speed_fraction"],
    )
}
