//! The pick-and-place skill (with [`SceneSpec::gripper`](crate::SceneSpec::gripper)).
//!
//! A [`PickPlace`] gives two gripper poses: where the fingertips' centre (the
//! TCP) closes on the object, and where it lets go; each with the yaw of the
//! tool's `x` axis (the fingers close along the tool's `y`). The arm
//!
//! 1. transits in joint space to `h_a` above the grasp, fingers open;
//! 2. descends straight to the grasp pose;
//! 3. closes at `v_c`; **assisted grasp**: as soon as both fingers touch the
//!    same object, a fixed joint between the palm and that object is made (the
//!    rule of OmniGibson's assisted grasping), and the fingers hold;
//!    closing fully on nothing is [`GraspOutcome::Missed`] (the arm lifts
//!    and returns, nothing is carried);
//! 4. lifts straight to the carry height `z_c`, moves straight to above the
//!    place pose (turning the yaw linearly), descends straight to it;
//! 5. opens: the joint is released and the object rests where it is;
//! 6. lifts straight to `h_a` above the place pose and returns to `return_to`.
//!
//! While carrying, the grasp holds as long as at least one finger touches the
//! object; after `grip_lost_steps` steps with neither, the joint is released
//! and the object falls ([`GraspOutcome::Dropped`]). Every waypoint is solved
//! by IK before anything moves; an unreachable one is
//! [`SimError::Unreachable`] and the scene is unchanged. Straight segments
//! are timed as pushes are ([`crate::push`]): `Δs / v` or the joint-speed
//! bound, whichever is longer.

use std::time::Instant;

use nalgebra::{Point3, Vector3};
use rapier3d::prelude::*;

use crate::convert::{isometry_from_pose, pose_from_isometry};
use crate::error::{Result, SimError};
use crate::ik::{GEN3_PARK_Q, IkParams, IkTarget, solve_tool_ik};
use crate::scene::Scene;

/// A pick-and-place: the TCP's grasp and place poses, world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PickPlace {
    /// Where the TCP closes, `(x, y, z)`, metres.
    pub grasp_m: [f64; 3],
    /// The tool `x` axis' yaw at the grasp, radians (the fingers close across it).
    pub grasp_yaw_rad: f64,
    /// Where the TCP opens, `(x, y, z)`, metres.
    pub place_m: [f64; 3],
    /// The tool `x` axis' yaw at the place, radians.
    pub place_yaw_rad: f64,
}

impl PickPlace {
    /// A pick-and-place from `grasp_m` at `grasp_yaw_rad` to `place_m` at `place_yaw_rad`.
    ///
    /// ```
    /// let p = sim_rapier::PickPlace::new([0.0, 0.0, 0.02], 0.0, [0.1, 0.0, 0.02], 0.5);
    /// assert_eq!(p.place_yaw_rad, 0.5);
    /// ```
    pub fn new(grasp_m: [f64; 3], grasp_yaw_rad: f64, place_m: [f64; 3], place_yaw_rad: f64) -> Self {
        Self { grasp_m, grasp_yaw_rad, place_m, place_yaw_rad }
    }
}

/// Settings of the pick-and-place skill.
#[derive(Debug, Clone, PartialEq)]
pub struct PickPlaceParams {
    /// The approach height `h_a` above the grasp and place poses, metres.
    pub approach_height_m: f64,
    /// The TCP height `z_c` while carrying, world frame, metres.
    pub carry_height_m: f64,
    /// TCP speed of the carry, m/s.
    pub speed_m_s: f64,
    /// TCP speed of descents and lifts, m/s.
    pub vertical_speed_m_s: f64,
    /// Closing speed `v_c` of the opening, m/s.
    pub close_speed_m_s: f64,
    /// Steps with no finger on the held object before it is dropped.
    pub grip_lost_steps: usize,
    /// Steps held after opening, so the object settles.
    pub release_steps: usize,
    /// Fraction of the joint velocity limits the plan may use.
    pub joint_speed_fraction: f64,
    /// Waypoint spacing of straight segments, metres.
    pub waypoint_spacing_m: f64,
    /// The posture the arm returns to (`None`: stay above the place pose).
    pub return_to: Option<Vec<f64>>,
    /// IK settings.
    pub ik: IkParams,
}

impl Default for PickPlaceParams {
    fn default() -> Self {
        Self {
            approach_height_m: 0.1,
            carry_height_m: 0.18,
            speed_m_s: 0.15,
            vertical_speed_m_s: 0.08,
            close_speed_m_s: 0.1,
            grip_lost_steps: 48,
            release_steps: 120,
            joint_speed_fraction: 0.5,
            waypoint_spacing_m: 0.005,
            return_to: Some(GEN3_PARK_Q.to_vec()),
            ik: IkParams::default(),
        }
    }
}

/// How the grasp went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GraspOutcome {
    /// The object was carried and let go at the place pose.
    Placed {
        /// The object's instance id.
        instance_id: u16,
    },
    /// The fingers closed fully without both touching one object.
    Missed,
    /// The object slipped out while carrying and fell.
    Dropped {
        /// The object's instance id.
        instance_id: u16,
    },
}

/// What a pick-and-place did.
#[derive(Debug, Clone, PartialEq)]
pub struct PickPlaceReport {
    /// The outcome.
    pub outcome: GraspOutcome,
    /// The opening when the grasp was made (the object's width across the
    /// fingers), metres; `None` when missed.
    pub grasp_opening_m: Option<f64>,
    /// Physics steps taken.
    pub steps: usize,
    /// Simulated duration, seconds.
    pub sim_duration_s: f64,
    /// Wall-clock time spent planning (IK), seconds.
    pub planning_wall_s: f64,
    /// Wall-clock time spent stepping the physics, seconds.
    pub physics_wall_s: f64,
}

/// Joint-space knots `(t, q)` of one phase.
type Knots = Vec<(f64, Vec<f64>)>;

/// The planned phases, each starting where the previous ends.
struct Plan {
    to_grasp: Knots,
    to_place: Knots,
    away: Knots,
    /// Knots of a missed grasp's retreat (straight up, then return).
    retreat: Knots,
}

impl Scene {
    /// Plans and executes `pick` (see the module documentation). Errors
    /// without moving anything when the scene has no gripper, the settings
    /// are invalid ([`SimError::InvalidArgument`]) or a waypoint is out of
    /// reach ([`SimError::Unreachable`]).
    ///
    /// ```
    /// use sim_rapier::{Category, GraspOutcome, GripperGeometry, ObjectSpec, PickPlace, PickPlaceParams, Scene, SceneSpec};
    /// let spec = SceneSpec {
    ///     gripper: Some(GripperGeometry::default()),
    ///     ..SceneSpec::with_objects(1, vec![ObjectSpec::at(Category::Box, 0.0, 0.0, 0.0)])
    /// };
    /// let mut scene = Scene::new(&spec).unwrap();
    /// let pick = PickPlace::new([0.1, 0.15, 0.03], 0.0, [0.1, -0.1, 0.03], 0.0);
    /// let report = scene.execute_pick_place(&pick, &PickPlaceParams::default()).unwrap();
    /// assert_eq!(report.outcome, GraspOutcome::Missed);
    /// ```
    pub fn execute_pick_place(&mut self, pick: &PickPlace, params: &PickPlaceParams) -> Result<PickPlaceReport> {
        let fingers = self.fingers.clone().ok_or(SimError::InvalidArgument {
            argument: "scene",
            reason: "pick-and-place needs a gripper (SceneSpec::gripper)".into(),
        })?;
        check(pick, params)?;
        let started = Instant::now();
        let plan = self.plan_pick_place(pick, params)?;
        let planning_wall_s = started.elapsed().as_secs_f64();
        let (k, c) = (self.robot.motor_params().stiffness, self.robot.motor_params().damping);
        let mut run = Run { steps: 0, physics_wall_s: 0.0 };

        fingers.command_opening(&mut self.world, fingers.geometry.max_opening_m, k, c)?;
        self.follow(&plan.to_grasp, &mut run, |_| Ok(true))?;

        // Close until both fingers touch one object, or fully.
        let g = fingers.geometry;
        let close_steps =
            ((g.max_opening_m - g.min_opening_m) / (params.close_speed_m_s * self.dt_s())).ceil() as usize;
        let mut grasped: Option<(u16, f64)> = None;
        for step in 1..=close_steps + params.release_steps / 2 {
            let opening = (g.max_opening_m - step as f64 * params.close_speed_m_s * self.dt_s()).max(g.min_opening_m);
            fingers.command_opening(&mut self.world, opening, k, c)?;
            run.step(self)?;
            if let Some(id) = self.touched_by_both() {
                grasped = Some((id, fingers.opening_m(&self.world)?));
                break;
            }
        }
        let Some((instance_id, grasp_opening)) = grasped else {
            fingers.command_opening(&mut self.world, g.max_opening_m, k, c)?;
            self.follow(&plan.retreat, &mut run, |_| Ok(true))?;
            return Ok(run.report(self, GraspOutcome::Missed, None, planning_wall_s));
        };
        // Hold a little tighter than the contact opening, and join.
        fingers.command_opening(&mut self.world, (grasp_opening - 0.004).max(g.min_opening_m), k, c)?;
        self.attach(instance_id)?;

        let mut lost = 0usize;
        let grip_lost_steps = params.grip_lost_steps;
        let carried = self.follow(&plan.to_place, &mut run, |scene| {
            if scene.touched_by_either(instance_id) {
                lost = 0;
            } else {
                lost += 1;
            }
            Ok(lost < grip_lost_steps)
        })?;
        self.release();
        fingers.command_opening(&mut self.world, g.max_opening_m, k, c)?;
        for _ in 0..params.release_steps {
            run.step(self)?;
        }
        self.follow(&plan.away, &mut run, |_| Ok(true))?;
        let outcome =
            if carried { GraspOutcome::Placed { instance_id } } else { GraspOutcome::Dropped { instance_id } };
        Ok(run.report(self, outcome, Some(grasp_opening), planning_wall_s))
    }

    /// The object both fingers touch, if any.
    fn touched_by_both(&self) -> Option<u16> {
        let fingers = self.fingers.as_ref()?;
        self.objects().iter().find_map(|o| {
            let touches = |k: usize| {
                o.bodies.iter().any(|b| {
                    self.world
                        .bodies
                        .get(b.handle)
                        .is_some_and(|rb| rb.colliders().iter().any(|c| fingers.touches(&self.world, k, *c)))
                })
            };
            (touches(0) && touches(1)).then_some(o.instance_id)
        })
    }

    /// Whether either finger touches object `instance_id`.
    fn touched_by_either(&self, instance_id: u16) -> bool {
        let (Some(fingers), Ok(object)) = (self.fingers.as_ref(), self.object(instance_id)) else {
            return false;
        };
        object.bodies.iter().any(|b| {
            self.world.bodies.get(b.handle).is_some_and(|rb| {
                rb.colliders()
                    .iter()
                    .any(|c| fingers.touches(&self.world, 0, *c) || fingers.touches(&self.world, 1, *c))
            })
        })
    }

    /// Joins object `instance_id` to the palm where both are now.
    fn attach(&mut self, instance_id: u16) -> Result<()> {
        let object =
            self.object(instance_id)?.bodies.first().map(|b| b.handle).ok_or(SimError::UnknownInstance(instance_id))?;
        let tip = self.robot.model().tip_link().to_owned();
        let palm = self
            .robot
            .link_body(&tip)
            .ok_or_else(|| SimError::MissingLink { link: tip.clone(), referenced_by: "the gripper's palm".into() })?;
        let pose = |h: RigidBodyHandle| {
            self.world
                .bodies
                .get(h)
                .map(|b| isometry_from_pose(b.position()))
                .ok_or_else(|| SimError::Diverged("a body vanished".into()))
        };
        let object_in_palm = pose(palm)?.inverse() * pose(object)?;
        let joint = FixedJointBuilder::new().local_frame1(pose_from_isometry(&object_in_palm)).contacts_enabled(false);
        let handle = self.world.impulse_joints.insert(palm, object, joint, true);
        self.held = Some((instance_id, handle));
        Ok(())
    }

    /// Lets go of the held object, if any.
    fn release(&mut self) {
        if let Some((_, handle)) = self.held.take() {
            self.world.impulse_joints.remove(handle, true);
        }
    }

    /// Runs `knots` with the motors; `keep_going` after every step may stop
    /// it (returns whether it ran to the end).
    fn follow(
        &mut self,
        knots: &Knots,
        run: &mut Run,
        mut keep_going: impl FnMut(&Scene) -> Result<bool>,
    ) -> Result<bool> {
        let Some(((t_end, _), (t0, _))) = knots.last().zip(knots.first()) else {
            return Ok(true);
        };
        let dt = self.dt_s();
        let n = ((t_end - t0) / dt).ceil() as usize;
        let mut segment = 1;
        for step in 1..=n {
            let t = t0 + step as f64 * dt;
            while segment + 1 < knots.len() && knots[segment].0 < t {
                segment += 1;
            }
            let ((ta, qa), (tb, qb)) = (&knots[segment - 1], &knots[segment]);
            let span = (tb - ta).max(1e-9);
            let s = ((t - ta) / span).clamp(0.0, 1.0);
            let q: Vec<f64> = qa.iter().zip(qb).map(|(a, b)| a + s * (b - a)).collect();
            let qd: Vec<f64> = qa.iter().zip(qb).map(|(a, b)| if t <= *tb { (b - a) / span } else { 0.0 }).collect();
            self.robot.set_motor_targets(&mut self.world, &q, &qd)?;
            run.step(self)?;
            if !keep_going(self)? {
                return Ok(false);
            }
        }
        Ok(true)
    }

    fn plan_pick_place(&self, pick: &PickPlace, params: &PickPlaceParams) -> Result<Plan> {
        let model = self.robot.model();
        let base_inv = self.robot.base_in_world().inverse();
        let down_in_base = base_inv * -Vector3::z();
        let vel_limits = model.velocity_limits_rad_s();
        let eta = params.joint_speed_fraction;
        let joint_time = |a: &[f64], b: &[f64]| -> f64 {
            a.iter().zip(b).zip(&vel_limits).map(|((x, y), v)| (y - x).abs() / (eta * v.max(1e-6))).fold(0.0, f64::max)
        };
        let solve = |p: Point3<f64>, yaw: f64, seed: &[f64]| -> Result<Vec<f64>> {
            let target = IkTarget {
                tool_point_in_base: base_inv * p,
                tool_axis_in_base: down_in_base,
                tool_x_in_base: Some(base_inv * Vector3::new(yaw.cos(), yaw.sin(), 0.0)),
            };
            match solve_tool_ik(model, &target, seed, &params.ik) {
                Ok(sol) => Ok(sol.q),
                Err(SimError::Unreachable { error_m, pointing_error_rad, .. }) => {
                    Err(SimError::Unreachable { target_m: p.coords.into(), error_m, pointing_error_rad })
                }
                Err(e) => Err(e),
            }
        };
        let transit = |knots: &mut Knots, to: &[f64]| {
            let (t0, from) = knots.last().cloned().unwrap_or((0.0, to.to_vec()));
            let duration = joint_time(&from, to).max(0.5) * 1.5;
            for k in 1..=20 {
                let s = k as f64 / 20.0;
                let blend = 0.5 - 0.5 * (std::f64::consts::PI * s).cos();
                knots.push((t0 + duration * s, from.iter().zip(to).map(|(a, b)| a + blend * (b - a)).collect()));
            }
        };
        let straight =
            |knots: &mut Knots, from: (Point3<f64>, f64), to: (Point3<f64>, f64), speed: f64| -> Result<()> {
                let length = (to.0 - from.0).norm();
                let n = (length / params.waypoint_spacing_m).ceil().max(1.0) as usize;
                for k in 1..=n {
                    let s = k as f64 / n as f64;
                    let p = from.0 + (to.0 - from.0) * s;
                    let yaw = from.1 + s * wrap_angle(to.1 - from.1);
                    let (t0, previous) = knots.last().cloned().ok_or(SimError::Diverged("empty plan".into()))?;
                    let q = solve(p, yaw, &previous)?;
                    let dt = (length / n as f64 / speed).max(joint_time(&previous, &q));
                    knots.push((t0 + dt, q));
                }
                Ok(())
            };
        let (g, y_g) = (Point3::from(pick.grasp_m), pick.grasp_yaw_rad);
        let (p, y_p) = (Point3::from(pick.place_m), pick.place_yaw_rad);
        let above = |x: Point3<f64>| Point3::new(x.x, x.y, x.z + params.approach_height_m);
        let carry = |x: Point3<f64>| Point3::new(x.x, x.y, params.carry_height_m.max(x.z + params.approach_height_m));
        let (vz, v) = (params.vertical_speed_m_s, params.speed_m_s);

        let q_now = self.robot_joint_positions()?;
        let mut to_grasp: Knots = vec![(0.0, q_now)];
        let q_above = solve(above(g), y_g, &params.ik.home_q)?;
        transit(&mut to_grasp, &q_above);
        straight(&mut to_grasp, (above(g), y_g), (g, y_g), vz)?;

        let at_grasp = to_grasp.last().cloned().ok_or(SimError::Diverged("empty plan".into()))?;
        let mut to_place: Knots = vec![(0.0, at_grasp.1.clone())];
        straight(&mut to_place, (g, y_g), (carry(g), y_g), vz)?;
        straight(&mut to_place, (carry(g), y_g), (carry(p), y_p), v)?;
        straight(&mut to_place, (carry(p), y_p), (p, y_p), vz)?;

        let at_place = to_place.last().cloned().ok_or(SimError::Diverged("empty plan".into()))?;
        let mut away: Knots = vec![(0.0, at_place.1)];
        straight(&mut away, (p, y_p), (above(p), y_p), vz)?;
        let mut retreat: Knots = vec![(0.0, at_grasp.1)];
        straight(&mut retreat, (g, y_g), (above(g), y_g), vz)?;
        if let Some(q_back) = &params.return_to {
            model.check_q(q_back).map_err(|_| SimError::InvalidArgument {
                argument: "PickPlaceParams::return_to",
                reason: format!("expected {} finite joint values", model.dof()),
            })?;
            transit(&mut away, q_back);
            transit(&mut retreat, q_back);
        }
        Ok(Plan { to_grasp, to_place, away, retreat })
    }
}

/// Step counting and timing of one execution.
struct Run {
    steps: usize,
    physics_wall_s: f64,
}

impl Run {
    fn step(&mut self, scene: &mut Scene) -> Result<()> {
        let started = Instant::now();
        scene.step()?;
        self.physics_wall_s += started.elapsed().as_secs_f64();
        self.steps += 1;
        Ok(())
    }

    fn report(
        &self,
        scene: &Scene,
        outcome: GraspOutcome,
        grasp_opening_m: Option<f64>,
        planning_wall_s: f64,
    ) -> PickPlaceReport {
        PickPlaceReport {
            outcome,
            grasp_opening_m,
            steps: self.steps,
            sim_duration_s: self.steps as f64 * scene.dt_s(),
            planning_wall_s,
            physics_wall_s: self.physics_wall_s,
        }
    }
}

/// `a` wrapped into `(−π, π]`.
fn wrap_angle(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let a = a.rem_euclid(tau);
    if a > std::f64::consts::PI { a - tau } else { a }
}

fn check(pick: &PickPlace, params: &PickPlaceParams) -> Result<()> {
    let values: [(&'static str, &[f64]); 4] = [
        ("PickPlace::grasp_m", &pick.grasp_m),
        ("PickPlace::grasp_yaw_rad", std::slice::from_ref(&pick.grasp_yaw_rad)),
        ("PickPlace::place_m", &pick.place_m),
        ("PickPlace::place_yaw_rad", std::slice::from_ref(&pick.place_yaw_rad)),
    ];
    if let Some((argument, v)) = values.into_iter().find(|(_, v)| v.iter().any(|x| !x.is_finite())) {
        return Err(SimError::InvalidArgument { argument, reason: format!("{v:?} is not finite") });
    }
    if pick.grasp_m[2] < 0.0 || pick.place_m[2] < 0.0 {
        return Err(SimError::InvalidArgument {
            argument: "pick",
            reason: "the grasp and place heights must be ≥ 0 (the table top)".into(),
        });
    }
    let positive = [
        ("approach_height_m", params.approach_height_m),
        ("carry_height_m", params.carry_height_m),
        ("speed_m_s", params.speed_m_s),
        ("vertical_speed_m_s", params.vertical_speed_m_s),
        ("close_speed_m_s", params.close_speed_m_s),
    ];
    for (name, v) in positive {
        if !(v.is_finite() && v > 0.0 && v <= 1.0) {
            return Err(SimError::InvalidArgument {
                argument: "PickPlaceParams",
                reason: format!("{name} = {v} must be in (0, 1]"),
            });
        }
    }
    if !(params.joint_speed_fraction > 0.0 && params.joint_speed_fraction <= 1.0) {
        return Err(SimError::InvalidArgument {
            argument: "PickPlaceParams::joint_speed_fraction",
            reason: "must be in (0, 1]".into(),
        });
    }
    if !(params.waypoint_spacing_m.is_finite() && params.waypoint_spacing_m >= 1e-4) {
        return Err(SimError::InvalidArgument {
            argument: "PickPlaceParams::waypoint_spacing_m",
            reason: "must be ≥ 0.1 mm".into(),
        });
    }
    if params.grip_lost_steps == 0 || params.grip_lost_steps > 100_000 || params.release_steps > 100_000 {
        return Err(SimError::InvalidArgument {
            argument: "PickPlaceParams",
            reason: "grip_lost_steps must be in 1..=100000 and release_steps ≤ 100000".into(),
        });
    }
    Ok(())
}
