//! Joint-space trajectories, shared by the push ([`crate::push`]) and
//! pick-and-place ([`crate::pick_place`]) skills: knots `(t_k, q_k)`, the
//! joint-speed bound on their timing, joint-space transits and straight tool
//! segments, and the loop that drives the motors along them.
//!
//! **Timing.** Moving from `q_a` to `q_b` takes at least
//! `maxᵢ |q_b,i − q_a,i| / (η · q̇_max,i)`, with `η` the fraction of the
//! velocity limits a plan may use. Waypoint `k` of a straight segment of
//! length `L` cut into `n = ⌈L / Δs⌉` pieces is reached at
//! `t_k = t_{k−1} + max(L / (n v), joint time)`.
//!
//! **Transit.** From the last knot's posture to `q*`, 20 knots blended by
//! `b(s) = ½ − ½ cos(π s)`, `s = k / 20`, over `1.5 · max(joint time, 0.5 s)`.
//!
//! **Following.** At `t = t_0 + k · dt` the motors track the piecewise-linear
//! `q*(t)` between the knots around `t`, with the velocity feed-forward
//! `(q_b − q_a) / (t_b − t_a)` while the segment lasts and 0 after the last
//! knot (settling).

use std::ops::ControlFlow;
use std::time::Instant;

use nalgebra::{Isometry3, Point3, Vector3};

use crate::error::{Result, SimError};
use crate::ik::{IkParams, IkTarget, solve_tool_ik};
use crate::scene::Scene;
use crate::urdf::RobotModel;

/// Knots a transit is cut into.
const TRANSIT_PIECES: usize = 20;

/// A joint-space knot: the posture `q` reached at `t_s`.
#[derive(Debug, Clone)]
pub(crate) struct Knot {
    pub(crate) t_s: f64,
    pub(crate) q: Vec<f64>,
}

/// Solves the arm's IK for the tool pointing straight down at world points.
pub(crate) struct ToolDown<'a> {
    model: &'a RobotModel,
    base_inv: Isometry3<f64>,
    down_in_base: Vector3<f64>,
    ik: &'a IkParams,
    velocity_limits_rad_s: Vec<f64>,
    joint_speed_fraction: f64,
}

impl<'a> ToolDown<'a> {
    /// For `scene`'s arm, with `ik` and the fraction `joint_speed_fraction` (η)
    /// of the joint velocity limits.
    pub(crate) fn new(scene: &'a Scene, ik: &'a IkParams, joint_speed_fraction: f64) -> Self {
        let model = scene.robot.model();
        let base_inv = scene.robot.base_in_world().inverse();
        Self {
            model,
            base_inv,
            down_in_base: base_inv * -Vector3::z(),
            ik,
            velocity_limits_rad_s: model.velocity_limits_rad_s(),
            joint_speed_fraction,
        }
    }

    /// The least time from `a` to `b` within the joint-speed bound, seconds.
    pub(crate) fn joint_time(&self, a: &[f64], b: &[f64]) -> f64 {
        let eta = self.joint_speed_fraction;
        a.iter()
            .zip(b)
            .zip(&self.velocity_limits_rad_s)
            .map(|((x, y), v)| (y - x).abs() / (eta * v.max(1e-6)))
            .fold(0.0, f64::max)
    }

    /// The posture with the tool point at `p_world`, pointing down, its `x`
    /// axis along `tool_x_in_world` if given, from the IK seed `seed`.
    pub(crate) fn solve(
        &self,
        p_world: Point3<f64>,
        tool_x_in_world: Option<Vector3<f64>>,
        seed: &[f64],
    ) -> Result<Vec<f64>> {
        let target = IkTarget {
            tool_point_in_base: self.base_inv * p_world,
            tool_axis_in_base: self.down_in_base,
            tool_x_in_base: tool_x_in_world.map(|x| self.base_inv * x),
        };
        match solve_tool_ik(self.model, &target, seed, self.ik) {
            Ok(sol) => Ok(sol.q),
            Err(SimError::Unreachable { error_m, pointing_error_rad, .. }) => {
                Err(SimError::Unreachable { target_m: p_world.coords.into(), error_m, pointing_error_rad })
            }
            Err(e) => Err(e),
        }
    }

    /// Appends a straight tool segment of length `length_m` at `speed_m_s`:
    /// waypoint `k` of `n = ⌈length / spacing⌉` is `solve(k / n, q_{k−1})`,
    /// timed as the module documentation says.
    pub(crate) fn straight(
        &self,
        knots: &mut Vec<Knot>,
        length_m: f64,
        spacing_m: f64,
        speed_m_s: f64,
        mut solve: impl FnMut(f64, &[f64]) -> Result<Vec<f64>>,
    ) -> Result<()> {
        let n = (length_m / spacing_m).ceil().max(1.0) as usize;
        for k in 1..=n {
            let s = k as f64 / n as f64;
            let last = knots.last().ok_or_else(|| SimError::Diverged("empty plan".into()))?;
            let q = solve(s, &last.q)?;
            let dt = (length_m / n as f64 / speed_m_s).max(self.joint_time(&last.q, &q));
            let t_s = last.t_s + dt;
            knots.push(Knot { t_s, q });
        }
        Ok(())
    }

    /// Appends a transit from the last knot to `to`, over
    /// `1.5 · max(joint time, 0.5 s)` (see the module documentation).
    pub(crate) fn transit(&self, knots: &mut Vec<Knot>, to: &[f64]) {
        let Some(last) = knots.last() else {
            return;
        };
        let (t0, duration) = (last.t_s, self.joint_time(&last.q, to).max(0.5) * 1.5);
        transit_timed(knots, to, |s| t0 + duration * s);
    }
}

/// Appends a transit from the last knot to `to` whose knot at fraction `s`
/// is reached at `time_at(s)`.
pub(crate) fn transit_timed(knots: &mut Vec<Knot>, to: &[f64], time_at: impl Fn(f64) -> f64) {
    let Some(from) = knots.last().map(|k| k.q.clone()) else {
        return;
    };
    for k in 1..=TRANSIT_PIECES {
        let s = k as f64 / TRANSIT_PIECES as f64;
        let blend = 0.5 - 0.5 * (std::f64::consts::PI * s).cos();
        let q = from.iter().zip(to).map(|(a, b)| a + blend * (b - a)).collect();
        knots.push(Knot { t_s: time_at(s), q });
    }
}

/// Checks a posture to return to, for the setting `argument`.
pub(crate) fn check_posture(model: &RobotModel, q: &[f64], argument: &'static str) -> Result<()> {
    model.check_q(q).map_err(|_| SimError::InvalidArgument {
        argument,
        reason: format!("expected {} finite joint values", model.dof()),
    })
}

/// Checks a plan's waypoint spacing (≥ 0.1 mm) and joint-speed fraction
/// (in `(0, 1]`), naming the settings `arguments` = `[spacing, fraction]`.
pub(crate) fn check_timing(spacing_m: f64, joint_speed_fraction: f64, arguments: [&'static str; 2]) -> Result<()> {
    if !(spacing_m.is_finite() && spacing_m >= 1e-4) {
        return Err(SimError::InvalidArgument { argument: arguments[0], reason: "must be ≥ 0.1 mm".into() });
    }
    if !(joint_speed_fraction > 0.0 && joint_speed_fraction <= 1.0) {
        return Err(SimError::InvalidArgument { argument: arguments[1], reason: "must be in (0, 1]".into() });
    }
    Ok(())
}

/// Physics steps taken by one execution and the wall-clock time they took.
#[derive(Debug, Default)]
pub(crate) struct Clock {
    pub(crate) steps: usize,
    pub(crate) physics_wall_s: f64,
}

impl Clock {
    /// One physics step of `scene`, counted and timed.
    pub(crate) fn step(&mut self, scene: &mut Scene) -> Result<()> {
        let started = Instant::now();
        scene.step()?;
        self.physics_wall_s += started.elapsed().as_secs_f64();
        self.steps += 1;
        Ok(())
    }
}

/// Where the motors are driven in one step of [`Scene::follow`].
pub(crate) struct Target<'a> {
    /// Steps since the trajectory began (1 for the first).
    pub(crate) step: usize,
    /// The step's time, seconds.
    pub(crate) t_s: f64,
    /// The index of the knot the current segment ends at.
    pub(crate) segment: usize,
    /// Whether `t_s` is within that segment (not settling after the last knot).
    pub(crate) moving: bool,
    /// The posture the motors track.
    pub(crate) q: &'a [f64],
}

impl Scene {
    /// Drives the motors along `knots` and `extra_steps` steps past the last
    /// one (see the module documentation), calling `observe` after every
    /// physics step; [`ControlFlow::Break`] stops there. Returns whether it
    /// ran to the end.
    pub(crate) fn follow(
        &mut self,
        knots: &[Knot],
        extra_steps: usize,
        clock: &mut Clock,
        mut observe: impl FnMut(&Scene, &Target<'_>) -> Result<ControlFlow<()>>,
    ) -> Result<bool> {
        let (Some(first), Some(last)) = (knots.first(), knots.last()) else {
            return Ok(true);
        };
        if knots.len() < 2 {
            return Ok(true);
        }
        let (t0, dt) = (first.t_s, self.dt_s());
        let n = ((last.t_s - t0) / dt).ceil() as usize + extra_steps;
        let mut segment = 1;
        for step in 1..=n {
            let t = t0 + step as f64 * dt;
            while segment + 1 < knots.len() && knots[segment].t_s < t {
                segment += 1;
            }
            let (a, b) = (&knots[segment - 1], &knots[segment]);
            let span = (b.t_s - a.t_s).max(1e-9);
            let s = ((t - a.t_s) / span).clamp(0.0, 1.0);
            let moving = t <= b.t_s;
            let q: Vec<f64> = a.q.iter().zip(&b.q).map(|(x, y)| x + s * (y - x)).collect();
            let qd: Vec<f64> = a.q.iter().zip(&b.q).map(|(x, y)| if moving { (y - x) / span } else { 0.0 }).collect();
            self.robot.set_motor_targets(&mut self.world, &q, &qd)?;
            clock.step(self)?;
            if observe(self, &Target { step, t_s: t, segment, moving, q: &q })?.is_break() {
                return Ok(false);
            }
        }
        Ok(true)
    }
}
