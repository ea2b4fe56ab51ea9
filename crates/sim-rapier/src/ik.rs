//! Inverse kinematics for the tool point with the tool axis pointing in a
//! given direction (straight down for pushing).
//!
//! The task is five-dimensional: the tool point `p(q)` must reach `p*`, and
//! the tool axis `z(q)` (the tip frame's z) must align with `z*`. With the
//! position error `e_p = p* − p`, the pointing error `e_a = z × z*` (its
//! norm is `sin` of the angle between them, and rotating by `e_a` turns `z`
//! towards `z*`), and the tip frame's x and y axes `x(q)`, `y(q)`, the task
//! error and Jacobian are
//!
//! ```text
//! e = [ e_p ; w·xᵀe_a ; w·yᵀe_a ],     J = [ J_v ; w·xᵀJ_ω ; w·yᵀJ_ω ]     (5 × n)
//! ```
//!
//! (the rotation about the tool axis itself is free). A target that also
//! fixes the tool's `x` axis to `x*` (a paddle held across the push) makes
//! the task six-dimensional, with the full orientation error
//!
//! ```text
//! e_a = ½ (x × x* + y × y* + z × z*),   y* = z* × x*,
//! e = [ e_p ; w·e_a ],     J = [ J_v ; w·J_ω ]     (6 × n).
//! ```
//!
//! Each iteration takes
//! the damped-least-squares step with a null-space pull towards the home
//! posture `q_h`:
//!
//! ```text
//! J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹,     Δq = J⁺ e + (I − J⁺J) · k (q_h − q),
//! ```
//!
//! scales it so that no joint moves more than `max_step_rad`, and clamps to
//! the joint limits. If the start configuration does not converge, the
//! solver restarts from the home posture and then from seeded random
//! configurations within the limits.

use nalgebra::{DMatrix, DVector, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Result, SimError};
use crate::urdf::RobotModel;

/// The home posture of the shipped Gen3 model, radians: the tool points
/// straight down about 0.2 m above the table, 0.42 m in front of the base.
pub const GEN3_HOME_Q: [f64; 7] = [0.0, 0.4, std::f64::consts::PI, -1.8, 0.0, -0.95, std::f64::consts::FRAC_PI_2];

/// The parked posture of the shipped Gen3 model, radians: folded back over
/// its base so the cameras see the table (Kinova's "retract" posture).
pub const GEN3_PARK_Q: [f64; 7] = [0.0, -0.35, std::f64::consts::PI, -2.55, 0.0, -0.87, std::f64::consts::FRAC_PI_2];

/// Solver settings.
#[derive(Debug, Clone, PartialEq)]
pub struct IkParams {
    /// Damping `λ` of the least-squares step (metres-equivalent).
    pub damping: f64,
    /// Weight `w` of the pointing rows, metres per radian.
    pub pointing_weight_m: f64,
    /// Gain `k` of the null-space pull towards `home_q`.
    pub nullspace_gain: f64,
    /// The home posture `q_h`, radians.
    pub home_q: Vec<f64>,
    /// Largest change of any joint per iteration, radians.
    pub max_step_rad: f64,
    /// Iterations per attempt.
    pub max_iterations: usize,
    /// Accepted tool-point error, metres.
    pub position_tolerance_m: f64,
    /// Accepted angle between tool axis and target axis, radians.
    pub pointing_tolerance_rad: f64,
    /// Attempts from random starts after the given seed and home failed.
    pub random_restarts: usize,
    /// Seed of the random restarts.
    pub seed: u64,
}

impl Default for IkParams {
    fn default() -> Self {
        Self {
            damping: 0.02,
            pointing_weight_m: 0.3,
            nullspace_gain: 0.05,
            home_q: GEN3_HOME_Q.to_vec(),
            max_step_rad: 0.2,
            max_iterations: 300,
            position_tolerance_m: 5e-4,
            pointing_tolerance_rad: 5e-3,
            random_restarts: 6,
            seed: 0,
        }
    }
}

/// A target for the tool: point and axis direction, base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkTarget {
    /// Where the tool point must be, metres, base frame.
    pub tool_point_in_base: Point3<f64>,
    /// Where the tool axis must point (normalised internally), base frame.
    pub tool_axis_in_base: Vector3<f64>,
    /// Where the tool's `x` axis must point, base frame (its component
    /// along `tool_axis_in_base` is dropped, the rest normalised); `None`
    /// leaves the rotation about the tool axis free.
    pub tool_x_in_base: Option<Vector3<f64>>,
}

impl IkTarget {
    /// A target with the tool pointing straight down (`−z` of the base).
    ///
    /// ```
    /// let t = sim_rapier::IkTarget::pointing_down([0.4, 0.0, 0.05].into());
    /// assert_eq!(t.tool_axis_in_base.z, -1.0);
    /// ```
    pub fn pointing_down(tool_point_in_base: Point3<f64>) -> Self {
        Self { tool_point_in_base, tool_axis_in_base: -Vector3::z(), tool_x_in_base: None }
    }

    /// This target with the tool's `x` axis also fixed to `tool_x_in_base`.
    ///
    /// ```
    /// let t = sim_rapier::IkTarget::pointing_down([0.4, 0.0, 0.05].into()).with_tool_x([0.0, 1.0, 0.0].into());
    /// assert_eq!(t.tool_x_in_base.map(|x| x.y), Some(1.0));
    /// ```
    pub fn with_tool_x(self, tool_x_in_base: Vector3<f64>) -> Self {
        Self { tool_x_in_base: Some(tool_x_in_base), ..self }
    }
}

/// A converged solution.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Joint angles, radians.
    pub q: Vec<f64>,
    /// Remaining tool-point error, metres.
    pub position_error_m: f64,
    /// Remaining angle between tool axis and target axis, radians (with a
    /// target `x` axis, the larger of that angle and the one between the
    /// `x` axes).
    pub pointing_error_rad: f64,
    /// Iterations used, over all attempts.
    pub iterations: usize,
}

/// Solves the tool IK from `q_start`. Returns [`SimError::Unreachable`] when
/// no attempt gets within both tolerances, and [`SimError::InvalidArgument`]
/// for a malformed start, home posture or target.
///
/// ```
/// use sim_rapier::{solve_tool_ik, IkParams, IkTarget, RobotModel, GEN3_HOME_Q};
/// let model = RobotModel::gen3().unwrap();
/// let target = IkTarget::pointing_down([0.45, 0.1, 0.05].into());
/// let sol = solve_tool_ik(&model, &target, &GEN3_HOME_Q, &IkParams::default()).unwrap();
/// assert!(sol.position_error_m < 1e-3);
/// ```
pub fn solve_tool_ik(model: &RobotModel, target: &IkTarget, q_start: &[f64], params: &IkParams) -> Result<IkSolution> {
    model.check_q(q_start)?;
    model.check_q(&params.home_q).map_err(|_| SimError::InvalidArgument {
        argument: "IkParams::home_q",
        reason: format!("expected {} finite joint values", model.dof()),
    })?;
    let axis_target = target.tool_axis_in_base.try_normalize(1e-9).ok_or_else(|| SimError::InvalidArgument {
        argument: "tool_axis_in_base",
        reason: "zero or non-finite direction".into(),
    })?;
    let x_target = match target.tool_x_in_base {
        None => None,
        Some(x) => Some((x - axis_target * x.dot(&axis_target)).try_normalize(1e-6).ok_or_else(|| {
            SimError::InvalidArgument {
                argument: "tool_x_in_base",
                reason: "zero, non-finite or parallel to tool_axis_in_base".into(),
            }
        })?),
    };
    if !target.tool_point_in_base.coords.iter().all(|v| v.is_finite()) {
        return Err(SimError::InvalidArgument { argument: "tool_point_in_base", reason: "non-finite".into() });
    }
    let limits = model.joint_limits_rad();
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut starts = vec![clamp_to_limits(q_start, &limits), clamp_to_limits(&params.home_q, &limits)];
    for _ in 0..params.random_restarts {
        starts.push(
            limits
                .iter()
                .zip(&params.home_q)
                .map(|(&(lo, hi), &home)| {
                    let (lo, hi) = (lo.max(home - std::f64::consts::PI), hi.min(home + std::f64::consts::PI));
                    rng.random_range(lo..=hi)
                })
                .collect(),
        );
    }
    let mut best: Option<IkSolution> = None;
    let mut total_iterations = 0;
    for start in starts {
        let attempt = descend(model, target.tool_point_in_base, (axis_target, x_target), start, &limits, params)?;
        total_iterations += attempt.iterations;
        let converged = attempt.position_error_m <= params.position_tolerance_m
            && attempt.pointing_error_rad <= params.pointing_tolerance_rad;
        let better = best.as_ref().is_none_or(|b| {
            attempt.position_error_m + attempt.pointing_error_rad * params.pointing_weight_m
                < b.position_error_m + b.pointing_error_rad * params.pointing_weight_m
        });
        if better {
            best = Some(attempt);
        }
        if converged {
            break;
        }
    }
    let mut best =
        best.ok_or_else(|| SimError::InvalidArgument { argument: "IkParams", reason: "no attempts".into() })?;
    best.iterations = total_iterations;
    if best.position_error_m <= params.position_tolerance_m && best.pointing_error_rad <= params.pointing_tolerance_rad
    {
        Ok(best)
    } else {
        Err(SimError::Unreachable {
            target_m: target.tool_point_in_base.coords.into(),
            error_m: best.position_error_m,
            pointing_error_rad: best.pointing_error_rad,
        })
    }
}

fn clamp_to_limits(q: &[f64], limits: &[(f64, f64)]) -> Vec<f64> {
    q.iter().zip(limits).map(|(&v, &(lo, hi))| v.clamp(lo, hi)).collect()
}

fn descend(
    model: &RobotModel,
    point: Point3<f64>,
    (axis_target, x_target): (Vector3<f64>, Option<Vector3<f64>>),
    mut q: Vec<f64>,
    limits: &[(f64, f64)],
    params: &IkParams,
) -> Result<IkSolution> {
    let n = q.len();
    let w = params.pointing_weight_m;
    let mut iterations = 0;
    loop {
        let (poses, jac) = model.tool_jacobian(&q)?;
        let tip = poses.tip_in_base();
        let (x_axis, y_axis, z_axis) = (tip * Vector3::x(), tip * Vector3::y(), tip * Vector3::z());
        let e_p = point - poses.tool_point_in_base;
        let e_a = match x_target {
            None => z_axis.cross(&axis_target),
            Some(x_t) => {
                0.5 * (x_axis.cross(&x_t) + y_axis.cross(&axis_target.cross(&x_t)) + z_axis.cross(&axis_target))
            }
        };
        let angle = |a: &Vector3<f64>, b: &Vector3<f64>| a.dot(b).clamp(-1.0, 1.0).acos();
        let pointing_error_rad = x_target.map_or(0.0, |x_t| angle(&x_axis, &x_t)).max(angle(&z_axis, &axis_target));
        let position_error_m = e_p.norm();
        let done = position_error_m <= params.position_tolerance_m * 0.2
            && pointing_error_rad <= params.pointing_tolerance_rad * 0.2;
        if done || iterations >= params.max_iterations {
            return Ok(IkSolution { q, position_error_m, pointing_error_rad, iterations });
        }
        iterations += 1;
        // Orientation rows: the error's components along the tool's x and y
        // (the axis itself free), or all three when x is fixed too.
        let (all_rows, m) = match x_target {
            None => ([x_axis, y_axis, Vector3::zeros()], 5),
            Some(_) => ([Vector3::x(), Vector3::y(), Vector3::z()], 6),
        };
        let rows = &all_rows[..m - 3];
        let mut j = DMatrix::zeros(m, n);
        let mut e = DVector::zeros(m);
        for r in 0..3 {
            e[r] = e_p[r];
        }
        for (k, axis) in rows.iter().enumerate() {
            e[3 + k] = w * axis.dot(&e_a);
        }
        for c in 0..n {
            for r in 0..3 {
                j[(r, c)] = jac.linear[(r, c)];
            }
            let omega = jac.angular.column(c);
            for (k, axis) in rows.iter().enumerate() {
                j[(3 + k, c)] = w * axis.dot(&omega);
            }
        }
        let jt = j.transpose();
        let gram = &j * &jt + DMatrix::identity(m, m) * (params.damping * params.damping);
        let Some(gram_inv) = gram.try_inverse() else {
            return Ok(IkSolution { q, position_error_m, pointing_error_rad, iterations });
        };
        let pinv = &jt * gram_inv;
        let task = &pinv * &e;
        let pull =
            DVector::from_iterator(n, q.iter().zip(&params.home_q).map(|(a, h)| params.nullspace_gain * (h - a)));
        let null = (DMatrix::identity(n, n) - &pinv * &j) * pull;
        let mut step = task + null;
        let largest = step.amax();
        if largest > params.max_step_rad {
            step *= params.max_step_rad / largest;
        }
        for (i, qi) in q.iter_mut().enumerate() {
            *qi = (*qi + step[i]).clamp(limits[i].0, limits[i].1);
        }
    }
}
