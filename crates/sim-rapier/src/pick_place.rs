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

use std::ops::ControlFlow;
use std::time::Instant;

use nalgebra::{Point3, Vector3};
use rapier3d::prelude::*;

use crate::convert::{isometry_from_pose, pose_from_isometry};
use crate::error::{Result, SimError};
use crate::ik::{GEN3_PARK_Q, IkParams};
use crate::scene::Scene;
use crate::trajectory::{Clock, Knot, ToolDown, check_posture, check_timing};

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

/// Joint-space knots of one phase.
type Knots = Vec<Knot>;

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
        let mut run = Clock::default();

        fingers.command_opening(&mut self.world, fingers.geometry.max_opening_m, k, c)?;
        self.follow(&plan.to_grasp, 0, &mut run, |_, _| Ok(ControlFlow::Continue(())))?;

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
            self.follow(&plan.retreat, 0, &mut run, |_, _| Ok(ControlFlow::Continue(())))?;
            return Ok(report(&run, self, GraspOutcome::Missed, None, planning_wall_s));
        };
        // Hold a little tighter than the contact opening, and join.
        fingers.command_opening(&mut self.world, (grasp_opening - 0.004).max(g.min_opening_m), k, c)?;
        self.attach(instance_id)?;

        let mut lost = 0usize;
        let grip_lost_steps = params.grip_lost_steps;
        let carried = self.follow(&plan.to_place, 0, &mut run, |scene, _| {
            if scene.touched_by_either(instance_id) {
                lost = 0;
            } else {
                lost += 1;
            }
            Ok(if lost < grip_lost_steps { ControlFlow::Continue(()) } else { ControlFlow::Break(()) })
        })?;
        self.release();
        fingers.command_opening(&mut self.world, g.max_opening_m, k, c)?;
        for _ in 0..params.release_steps {
            run.step(self)?;
        }
        self.follow(&plan.away, 0, &mut run, |_, _| Ok(ControlFlow::Continue(())))?;
        let outcome =
            if carried { GraspOutcome::Placed { instance_id } } else { GraspOutcome::Dropped { instance_id } };
        Ok(report(&run, self, outcome, Some(grasp_opening), planning_wall_s))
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

    fn plan_pick_place(&self, pick: &PickPlace, params: &PickPlaceParams) -> Result<Plan> {
        let arm = ToolDown::new(self, &params.ik, params.joint_speed_fraction);
        let solve =
            |p: Point3<f64>, yaw: f64, seed: &[f64]| arm.solve(p, Some(Vector3::new(yaw.cos(), yaw.sin(), 0.0)), seed);
        let straight = |knots: &mut Knots, from: (Point3<f64>, f64), to: (Point3<f64>, f64), speed: f64| {
            arm.straight(knots, (to.0 - from.0).norm(), params.waypoint_spacing_m, speed, |s, previous| {
                solve(from.0 + (to.0 - from.0) * s, from.1 + s * wrap_angle(to.1 - from.1), previous)
            })
        };
        let (g, y_g) = (Point3::from(pick.grasp_m), pick.grasp_yaw_rad);
        let (p, y_p) = (Point3::from(pick.place_m), pick.place_yaw_rad);
        let above = |x: Point3<f64>| Point3::new(x.x, x.y, x.z + params.approach_height_m);
        let carry = |x: Point3<f64>| Point3::new(x.x, x.y, params.carry_height_m.max(x.z + params.approach_height_m));
        let (vz, v) = (params.vertical_speed_m_s, params.speed_m_s);
        let start = |q: Vec<f64>| vec![Knot { t_s: 0.0, q }];
        let last_q =
            |knots: &Knots| knots.last().map(|k| k.q.clone()).ok_or_else(|| SimError::Diverged("empty plan".into()));

        let mut to_grasp = start(self.robot_joint_positions()?);
        let q_above = solve(above(g), y_g, &params.ik.home_q)?;
        arm.transit(&mut to_grasp, &q_above);
        straight(&mut to_grasp, (above(g), y_g), (g, y_g), vz)?;

        let at_grasp = last_q(&to_grasp)?;
        let mut to_place = start(at_grasp.clone());
        straight(&mut to_place, (g, y_g), (carry(g), y_g), vz)?;
        straight(&mut to_place, (carry(g), y_g), (carry(p), y_p), v)?;
        straight(&mut to_place, (carry(p), y_p), (p, y_p), vz)?;

        let mut away = start(last_q(&to_place)?);
        straight(&mut away, (p, y_p), (above(p), y_p), vz)?;
        let mut retreat = start(at_grasp);
        straight(&mut retreat, (g, y_g), (above(g), y_g), vz)?;
        if let Some(q_back) = &params.return_to {
            check_posture(self.robot.model(), q_back, "PickPlaceParams::return_to")?;
            arm.transit(&mut away, q_back);
            arm.transit(&mut retreat, q_back);
        }
        Ok(Plan { to_grasp, to_place, away, retreat })
    }
}

/// The report of one execution.
fn report(
    clock: &Clock,
    scene: &Scene,
    outcome: GraspOutcome,
    grasp_opening_m: Option<f64>,
    planning_wall_s: f64,
) -> PickPlaceReport {
    PickPlaceReport {
        outcome,
        grasp_opening_m,
        steps: clock.steps,
        sim_duration_s: clock.steps as f64 * scene.dt_s(),
        planning_wall_s,
        physics_wall_s: clock.physics_wall_s,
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
    check_timing(
        params.waypoint_spacing_m,
        params.joint_speed_fraction,
        ["PickPlaceParams::waypoint_spacing_m", "PickPlaceParams::joint_speed_fraction"],
    )?;
    if params.grip_lost_steps == 0 || params.grip_lost_steps > 100_000 || params.release_steps > 100_000 {
        return Err(SimError::InvalidArgument {
            argument: "PickPlaceParams",
            reason: "grip_lost_steps must be in 1..=100000 and release_steps ≤ 100000".into(),
        });
    }
    Ok(())
}
