//! A parallel-jaw gripper in place of the pusher rod.
//!
//! The geometry is a primitive stand-in for a Robotiq 2F-140 (the published
//! 140 mm stroke and a 27 mm wide, 10 mm thick finger pad): a palm box under
//! the tool flange and two finger boxes on prismatic joints that close along
//! the tool's `y` axis. With the palm `h_p` long and the fingers `h_f`, the
//! tool point (TCP) is the centre of the fingertips,
//!
//! ```text
//! p_tool = (0, 0, h_p + h_f)   in the tip link's frame,
//! ```
//!
//! and finger `j ∈ {left, right}` at joint value `s ∈ [0, s_max]` has its
//! inner face at `|y| = w_open / 2 − s`, so the opening is `w = w_open − 2s`.
//! Pushes with the gripper hold it closed: the two fingers then form a
//! 27 × 22 mm block about the TCP, close to the 2 cm rod the learned push
//! dynamics were trained with.
//!
//! The fingers are joints of the arm's multibody, driven by position motors
//! as the arm's joints are ([`crate::robot`]), with the force capped at
//! [`GripperGeometry::max_force_n`] (the 2F-140's upper grip force).

use rapier3d::prelude::*;
use rapier3d_urdf::urdf_rs;

use crate::error::{Result, SimError};
use crate::robot::RobotArm;
use crate::urdf::RobotModel;

/// The left finger's link (closing towards `−y` of the tool frame).
pub const GRIPPER_LEFT_FINGER_LINK: &str = "left_finger_link";
/// The right finger's link (closing towards `+y`).
pub const GRIPPER_RIGHT_FINGER_LINK: &str = "right_finger_link";

/// Dimensions of the gripper, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperGeometry {
    /// The opening `w_open` between the finger pads when open.
    pub max_opening_m: f64,
    /// The smallest opening (fully closed on nothing).
    pub min_opening_m: f64,
    /// Palm length `h_p` along the tool axis.
    pub palm_length_m: f64,
    /// Palm depth along the tool `x` axis.
    pub palm_depth_m: f64,
    /// Finger length `h_f` along the tool axis.
    pub finger_length_m: f64,
    /// Finger pad width along the tool `x` axis.
    pub finger_width_m: f64,
    /// Finger thickness along the closing (`y`) axis.
    pub finger_thickness_m: f64,
    /// The largest force a finger motor applies, newtons.
    pub max_force_n: f64,
}

impl Default for GripperGeometry {
    /// The 2F-140 stand-in: 140 mm stroke, 27 mm pads, 5.5 cm fingers.
    fn default() -> Self {
        Self {
            max_opening_m: 0.14,
            min_opening_m: 0.002,
            palm_length_m: 0.07,
            palm_depth_m: 0.05,
            finger_length_m: 0.055,
            finger_width_m: 0.027,
            finger_thickness_m: 0.01,
            max_force_n: 125.0,
        }
    }
}

impl GripperGeometry {
    /// The finger joints' travel `s_max = (w_open − w_min) / 2`, metres.
    pub fn stroke_per_finger_m(&self) -> f64 {
        0.5 * (self.max_opening_m - self.min_opening_m)
    }

    /// The finger joint value that leaves the opening `opening_m`, clamped to
    /// the stroke.
    pub fn joint_for_opening(&self, opening_m: f64) -> f64 {
        (0.5 * (self.max_opening_m - opening_m)).clamp(0.0, self.stroke_per_finger_m())
    }

    /// The distance from the TCP (fingertips) to the palm's face, metres:
    /// how deep an object may reach between the fingers.
    pub fn reach_m(&self) -> f64 {
        self.finger_length_m
    }

    pub(crate) fn check(&self) -> Result<()> {
        let values = [
            self.max_opening_m,
            self.min_opening_m,
            self.palm_length_m,
            self.palm_depth_m,
            self.finger_length_m,
            self.finger_width_m,
            self.finger_thickness_m,
            self.max_force_n,
        ];
        let ok = values.iter().all(|v| v.is_finite() && *v > 0.0)
            && self.min_opening_m < self.max_opening_m
            && self.max_opening_m <= 0.3
            && self.palm_length_m + self.finger_length_m <= 0.3;
        if ok {
            Ok(())
        } else {
            Err(SimError::InvalidArgument {
                argument: "GripperGeometry",
                reason: "every size must be finite and positive, min_opening_m < max_opening_m ≤ 0.3 m, and the \
                         palm and fingers at most 0.3 m long"
                    .into(),
            })
        }
    }

    /// The palm and finger links and the finger joints as URDF XML.
    fn urdf_xml(&self, parent_link: &str) -> String {
        let g = self;
        let half_open = 0.5 * g.max_opening_m + 0.5 * g.finger_thickness_m;
        let palm = format!(
            "<link name=\"{parent_link}\">\
             <inertial><origin xyz=\"0 0 {c}\"/><mass value=\"0.9\"/>\
             <inertia ixx=\"1e-3\" ixy=\"0\" ixz=\"0\" iyy=\"1e-3\" iyz=\"0\" izz=\"1e-3\"/></inertial>\
             <visual><origin xyz=\"0 0 {c}\"/><geometry><box size=\"{d} {w} {l}\"/></geometry></visual>\
             <collision><origin xyz=\"0 0 {c}\"/><geometry><box size=\"{d} {w} {l}\"/></geometry></collision>\
             </link>",
            c = 0.5 * g.palm_length_m,
            d = g.palm_depth_m,
            w = g.max_opening_m + 2.0 * g.finger_thickness_m,
            l = g.palm_length_m,
        );
        let finger = |name: &str, joint: &str, sign: f64| {
            format!(
                "<link name=\"{name}\">\
                 <inertial><origin xyz=\"0 0 {c}\"/><mass value=\"0.05\"/>\
                 <inertia ixx=\"1e-5\" ixy=\"0\" ixz=\"0\" iyy=\"1e-5\" iyz=\"0\" izz=\"1e-5\"/></inertial>\
                 <visual><origin xyz=\"0 0 {c}\"/><geometry><box size=\"{x} {t} {l}\"/></geometry></visual>\
                 <collision><origin xyz=\"0 0 {c}\"/><geometry><box size=\"{x} {t} {l}\"/></geometry></collision>\
                 </link>\
                 <joint name=\"{joint}\" type=\"prismatic\"><parent link=\"{parent_link}\"/><child link=\"{name}\"/>\
                 <origin xyz=\"0 {y} {z}\" rpy=\"0 0 0\"/><axis xyz=\"0 {ax} 0\"/>\
                 <limit lower=\"0\" upper=\"{s}\" effort=\"{f}\" velocity=\"0.15\"/></joint>",
                c = 0.5 * g.finger_length_m,
                x = g.finger_width_m,
                t = g.finger_thickness_m,
                l = g.finger_length_m,
                y = sign * half_open,
                z = g.palm_length_m,
                ax = -sign,
                s = g.stroke_per_finger_m(),
                f = g.max_force_n,
            )
        };
        format!(
            "<robot name=\"gripper\">{palm}{}{}</robot>",
            finger(GRIPPER_LEFT_FINGER_LINK, "left_finger_joint", 1.0),
            finger(GRIPPER_RIGHT_FINGER_LINK, "right_finger_joint", -1.0),
        )
    }
}

impl RobotModel {
    /// This model with the pusher rod replaced by the parallel-jaw gripper
    /// `geometry`: the tip link becomes the palm, the two fingers hang under
    /// it on prismatic joints (off the IK chain), and the tool point moves to
    /// the fingertips' centre. The chain and its kinematics are unchanged.
    ///
    /// ```
    /// use sim_rapier::{GripperGeometry, RobotModel};
    /// let g = GripperGeometry::default();
    /// let model = RobotModel::gen3().unwrap().with_gripper(&g).unwrap();
    /// assert!((model.tool_point_in_tip().z - (g.palm_length_m + g.finger_length_m)).abs() < 1e-12);
    /// assert_eq!(model.dof(), 7);
    /// assert!(RobotModel::gen3().unwrap().with_gripper(&GripperGeometry { max_opening_m: -1.0, ..g }).is_err());
    /// ```
    pub fn with_gripper(self, geometry: &GripperGeometry) -> Result<Self> {
        geometry.check()?;
        let tip = self.tip_link().to_owned();
        let parts =
            urdf_rs::read_from_string(&geometry.urdf_xml(&tip)).map_err(|e| SimError::UrdfParse(e.to_string()))?;
        let mut robot = self.urdf().clone();
        let palm = parts.links.iter().find(|l| l.name == tip).cloned();
        let link = robot
            .links
            .iter_mut()
            .find(|l| l.name == tip)
            .ok_or_else(|| SimError::MissingLink { link: tip.clone(), referenced_by: "with_gripper".into() })?;
        if let Some(palm) = palm {
            *link = palm;
        }
        robot.links.extend(parts.links.into_iter().filter(|l| l.name != tip));
        robot.joints.extend(parts.joints);
        let model = RobotModel::from_robot(robot, self.base_link(), &tip)?;
        Ok(model.with_tool_point_in_tip(nalgebra::Point3::new(
            0.0,
            0.0,
            geometry.palm_length_m + geometry.finger_length_m,
        )))
    }
}

/// The finger joints of an inserted arm: their multibody links, driven as one.
#[derive(Debug, Clone)]
pub(crate) struct Fingers {
    pub(crate) geometry: GripperGeometry,
    /// The left and right finger bodies.
    pub(crate) bodies: [RigidBodyHandle; 2],
    /// Their colliders.
    pub(crate) colliders: [ColliderHandle; 2],
}

impl Fingers {
    /// Finds the finger links of `arm` in `world` and sets up their motors.
    pub(crate) fn attach(arm: &RobotArm, geometry: GripperGeometry, world: &mut PhysicsWorld) -> Result<Self> {
        let body = |link: &str| {
            arm.link_body(link).ok_or_else(|| SimError::MissingLink {
                link: link.to_owned(),
                referenced_by: "the gripper (not created by the URDF loader)".into(),
            })
        };
        let bodies = [body(GRIPPER_LEFT_FINGER_LINK)?, body(GRIPPER_RIGHT_FINGER_LINK)?];
        let collider = |b: RigidBodyHandle| {
            world
                .bodies
                .get(b)
                .and_then(|rb| rb.colliders().first().copied())
                .ok_or_else(|| SimError::Diverged("a finger has no collider".into()))
        };
        let colliders = [collider(bodies[0])?, collider(bodies[1])?];
        let fingers = Self { geometry, bodies, colliders };
        let force = geometry.max_force_n as f32;
        fingers.for_each(world, |joint| {
            joint.data.set_motor_model(JointAxis::LinX, MotorModel::AccelerationBased);
            joint.data.set_motor_max_force(JointAxis::LinX, force);
        })?;
        Ok(fingers)
    }

    fn for_each(&self, world: &mut PhysicsWorld, mut f: impl FnMut(&mut MultibodyJoint)) -> Result<()> {
        for body in self.bodies {
            let link_id = *world
                .multibody_joints
                .rigid_body_link(body)
                .ok_or_else(|| SimError::Diverged("a finger is not part of the arm's multibody".into()))?;
            let link = world
                .multibody_joints
                .get_multibody_mut(link_id.multibody)
                .and_then(|mb| mb.link_mut(link_id.id))
                .ok_or_else(|| SimError::Diverged("a finger's multibody link vanished".into()))?;
            f(&mut link.joint);
        }
        Ok(())
    }

    /// Aims both finger motors at the opening `opening_m`.
    pub(crate) fn command_opening(
        &self,
        world: &mut PhysicsWorld,
        opening_m: f64,
        stiffness: f64,
        damping: f64,
    ) -> Result<()> {
        let s = self.geometry.joint_for_opening(opening_m) as f32;
        self.for_each(world, |joint| {
            joint.data.set_motor(JointAxis::LinX, s, 0.0, stiffness as f32, damping as f32);
        })
    }

    /// The current opening between the pads, metres (from the left finger's joint).
    pub(crate) fn opening_m(&self, world: &PhysicsWorld) -> Result<f64> {
        let mut s = [0.0f64; 2];
        for (k, body) in self.bodies.iter().enumerate() {
            let link_id = world
                .multibody_joints
                .rigid_body_link(*body)
                .ok_or_else(|| SimError::Diverged("a finger is not part of the arm's multibody".into()))?;
            s[k] = world
                .multibody_joints
                .get_multibody(link_id.multibody)
                .and_then(|mb| mb.link(link_id.id))
                .map(|link| link.joint.coords()[0] as f64)
                .ok_or_else(|| SimError::Diverged("a finger's multibody link vanished".into()))?;
        }
        Ok(self.geometry.max_opening_m - s[0] - s[1])
    }

    /// Whether finger `k`'s collider touches `collider` (an active contact).
    pub(crate) fn touches(&self, world: &PhysicsWorld, k: usize, collider: ColliderHandle) -> bool {
        world.narrow_phase.contact_pair(self.colliders[k], collider).is_some_and(|p| p.has_any_active_contact())
    }
}
