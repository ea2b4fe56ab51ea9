//! The robot description: a URDF parsed with urdf-rs (through the
//! `rapier3d_urdf::urdf_rs` re-export, so there is a single copy of its
//! types), validated, and reduced to the serial base→tip chain the
//! kinematics works on.
//!
//! A URDF joint places its child link in its parent's frame by
//!
//! ```text
//! T_parent←child(q) = T_origin · Rot(axis, q),   T_origin = Trans(xyz) · Rz(yaw) · Ry(pitch) · Rx(roll)
//! ```
//!
//! (fixed-axis roll-pitch-yaw), where `q` is the joint angle for revolute and
//! continuous joints and absent for fixed joints.

use std::collections::{HashMap, HashSet};

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rapier3d_urdf::urdf_rs;

use crate::error::{Result, SimError};

/// The Kinova Gen3 7-DoF URDF shipped with this crate (primitive geometry,
/// a 0.12 m pusher rod under `end_effector_link`).
pub const GEN3_URDF: &str = include_str!("../assets/gen3.urdf");

/// The link whose frame is the robot base.
pub const GEN3_BASE_LINK: &str = "base_link";
/// The Gen3 tool flange link.
pub const GEN3_END_EFFECTOR_LINK: &str = "end_effector_link";
/// The pusher rod's radius in the shipped URDF, metres.
pub const GEN3_PUSHER_RADIUS_M: f64 = 0.01;

/// The pusher rod link (fixed under `end_effector_link`).
pub const GEN3_PUSHER_LINK: &str = "pusher_link";

/// How a chain joint moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointKind {
    /// A revolute joint with limits `[lower, upper]`, radians.
    Revolute {
        /// Lower limit, radians.
        lower_rad: f64,
        /// Upper limit, radians.
        upper_rad: f64,
    },
    /// A revolute joint without limits.
    Continuous,
    /// A rigid connection.
    Fixed,
}

/// One joint of the base→tip chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainJoint {
    /// The URDF joint name.
    pub name: String,
    /// Parent link name.
    pub parent_link: String,
    /// Child link name.
    pub child_link: String,
    /// `T_origin`: the child frame at `q = 0` in the parent frame.
    pub origin_in_parent: Isometry3<f64>,
    /// The rotation axis in the child frame (unit).
    pub axis: Unit<Vector3<f64>>,
    /// Motion type and limits.
    pub kind: JointKind,
    /// Velocity limit, rad/s (0 for fixed joints).
    pub velocity_limit_rad_s: f64,
    /// Effort limit, N·m (0 for fixed joints).
    pub effort_limit_nm: f64,
}

impl ChainJoint {
    /// Whether the joint has a degree of freedom.
    pub fn is_actuated(&self) -> bool {
        !matches!(self.kind, JointKind::Fixed)
    }
}

/// A validated URDF reduced to the serial chain from a base link to a tip
/// link, plus the tool point (the pusher tip) in the tip link's frame.
#[derive(Debug, Clone)]
pub struct RobotModel {
    robot: urdf_rs::Robot,
    chain: Vec<ChainJoint>,
    base_link: String,
    tip_link: String,
    tool_point_in_tip: Point3<f64>,
}

impl RobotModel {
    /// Parses and validates `urdf_xml`, and extracts the chain from
    /// `base_link` to `tip_link`. The tool point is the far end (`+z` end) of
    /// the tip link's first collision cylinder or capsule, or the tip link's
    /// origin if it has none.
    ///
    /// Errors: unparsable XML or unknown joint types ([`SimError::UrdfParse`]),
    /// joints naming undefined links ([`SimError::MissingLink`]), links with
    /// two parents, cycles or several roots ([`SimError::InvalidTree`]),
    /// prismatic/floating/planar/spherical joints on the chain
    /// ([`SimError::UnsupportedJoint`]).
    ///
    /// ```
    /// use sim_rapier::{RobotModel, GEN3_URDF};
    /// let model = RobotModel::from_urdf_str(GEN3_URDF, "base_link", "pusher_link").unwrap();
    /// assert_eq!(model.dof(), 7);
    /// assert!(RobotModel::from_urdf_str("<robot", "base_link", "pusher_link").is_err());
    /// ```
    pub fn from_urdf_str(urdf_xml: &str, base_link: &str, tip_link: &str) -> Result<Self> {
        Self::from_robot(parse_urdf(urdf_xml)?, base_link, tip_link)
    }

    /// [`Self::from_urdf_str`] on an already parsed URDF.
    pub(crate) fn from_robot(robot: urdf_rs::Robot, base_link: &str, tip_link: &str) -> Result<Self> {
        validate_tree(&robot)?;
        for (link, arg) in [(base_link, "base_link argument"), (tip_link, "tip_link argument")] {
            if !robot.links.iter().any(|l| l.name == link) {
                return Err(SimError::MissingLink { link: link.to_owned(), referenced_by: arg.to_owned() });
            }
        }
        let chain = extract_chain(&robot, base_link, tip_link)?;
        let tool_point_in_tip = tool_point(&robot, tip_link);
        Ok(Self { robot, chain, base_link: base_link.to_owned(), tip_link: tip_link.to_owned(), tool_point_in_tip })
    }

    /// The shipped Gen3 model, chain `base_link → pusher_link`.
    ///
    /// ```
    /// let model = sim_rapier::RobotModel::gen3().unwrap();
    /// assert!((model.tool_point_in_tip().z - 0.12).abs() < 1e-12);
    /// ```
    pub fn gen3() -> Result<Self> {
        Self::from_urdf_str(GEN3_URDF, GEN3_BASE_LINK, GEN3_PUSHER_LINK)
    }

    /// This model with the tip link's cylinders (the pusher rod's visual and
    /// collision shapes) given radius `radius_m`; its length, the tool point
    /// and the kinematics are unchanged. A wider rod sweeps a wider band
    /// (for debris, [`Self::with_pusher_paddle`] does better).
    ///
    /// ```
    /// let model = sim_rapier::RobotModel::gen3().unwrap().with_pusher_radius(0.03).unwrap();
    /// assert!((model.tool_point_in_tip().z - 0.12).abs() < 1e-12);
    /// assert!(sim_rapier::RobotModel::gen3().unwrap().with_pusher_radius(0.5).is_err());
    /// ```
    pub fn with_pusher_radius(mut self, radius_m: f64) -> Result<Self> {
        check_pusher_radius(radius_m, "radius_m")?;
        self.replace_tip_cylinders("with_pusher_radius", "radius_m", |_, length| urdf_rs::Geometry::Cylinder {
            radius: radius_m,
            length,
        })?;
        Ok(self)
    }

    /// This model with the tip link's cylinders replaced by boxes — a paddle
    /// `2r` thick along the tool's `x` axis, `width_m` wide along its `y`
    /// axis, as long as the rod — so that holding the tool's `x` along a
    /// push sweeps a band `width_m` wide with a flat face. The tool point and
    /// the kinematics are unchanged.
    ///
    /// ```
    /// let model = sim_rapier::RobotModel::gen3().unwrap().with_pusher_paddle(0.1).unwrap();
    /// assert!((model.tool_point_in_tip().z - 0.12).abs() < 1e-12);
    /// assert!(sim_rapier::RobotModel::gen3().unwrap().with_pusher_paddle(0.0).is_err());
    /// ```
    pub fn with_pusher_paddle(mut self, width_m: f64) -> Result<Self> {
        check_pusher_width(width_m, "width_m")?;
        if width_m == 0.0 {
            return Err(SimError::InvalidArgument {
                argument: "width_m",
                reason: "a paddle needs a positive width".into(),
            });
        }
        self.replace_tip_cylinders("with_pusher_paddle", "width_m", |radius, length| urdf_rs::Geometry::Box {
            size: urdf_rs::Vec3([2.0 * radius, width_m, length]),
        })?;
        Ok(self)
    }

    /// Replaces every cylinder `(radius, length)` among the tip link's
    /// visual and collision geometries by `shape(radius, length)`; an error
    /// naming `argument` if there is none.
    fn replace_tip_cylinders(
        &mut self,
        caller: &str,
        argument: &'static str,
        shape: impl Fn(f64, f64) -> urdf_rs::Geometry,
    ) -> Result<()> {
        let tip = self.tip_link.clone();
        let link = self
            .robot
            .links
            .iter_mut()
            .find(|l| l.name == tip)
            .ok_or_else(|| SimError::MissingLink { link: tip.clone(), referenced_by: caller.to_owned() })?;
        let geometries =
            link.visual.iter_mut().map(|v| &mut v.geometry).chain(link.collision.iter_mut().map(|c| &mut c.geometry));
        let mut found = false;
        for geometry in geometries {
            if let urdf_rs::Geometry::Cylinder { radius, length } = *geometry {
                *geometry = shape(radius, length);
                found = true;
            }
        }
        if found {
            Ok(())
        } else {
            Err(SimError::InvalidArgument { argument, reason: format!("tip link `{tip}` has no cylinder to replace") })
        }
    }

    /// This model with the tool point at `point_in_tip` (tip link frame).
    pub(crate) fn with_tool_point_in_tip(mut self, point_in_tip: Point3<f64>) -> Self {
        self.tool_point_in_tip = point_in_tip;
        self
    }

    /// The parsed URDF.
    pub fn urdf(&self) -> &urdf_rs::Robot {
        &self.robot
    }

    /// The chain joints, base to tip (fixed joints included).
    pub fn chain(&self) -> &[ChainJoint] {
        &self.chain
    }

    /// The actuated chain joints, base to tip.
    pub fn actuated_joints(&self) -> impl Iterator<Item = &ChainJoint> {
        self.chain.iter().filter(|j| j.is_actuated())
    }

    /// Number of degrees of freedom `n` (actuated chain joints).
    pub fn dof(&self) -> usize {
        self.actuated_joints().count()
    }

    /// The base link name.
    pub fn base_link(&self) -> &str {
        &self.base_link
    }

    /// The tip link name.
    pub fn tip_link(&self) -> &str {
        &self.tip_link
    }

    /// The tool point (pusher tip) in the tip link's frame, metres.
    pub fn tool_point_in_tip(&self) -> Point3<f64> {
        self.tool_point_in_tip
    }

    /// Joint limits `(lower, upper)` per degree of freedom, radians;
    /// `(-inf, inf)` for continuous joints.
    pub fn joint_limits_rad(&self) -> Vec<(f64, f64)> {
        self.actuated_joints()
            .map(|j| match j.kind {
                JointKind::Revolute { lower_rad, upper_rad } => (lower_rad, upper_rad),
                _ => (f64::NEG_INFINITY, f64::INFINITY),
            })
            .collect()
    }

    /// Velocity limits per degree of freedom, rad/s.
    pub fn velocity_limits_rad_s(&self) -> Vec<f64> {
        self.actuated_joints().map(|j| j.velocity_limit_rad_s).collect()
    }

    /// Effort limits per degree of freedom, N·m.
    pub fn effort_limits_nm(&self) -> Vec<f64> {
        self.actuated_joints().map(|j| j.effort_limit_nm).collect()
    }

    /// Checks that `q` has one finite entry per degree of freedom.
    pub fn check_q(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.dof() {
            return Err(SimError::InvalidArgument {
                argument: "q",
                reason: format!("expected {} joint values, got {}", self.dof(), q.len()),
            });
        }
        if let Some(k) = q.iter().position(|v| !v.is_finite()) {
            return Err(SimError::InvalidArgument { argument: "q", reason: format!("entry {k} is not finite") });
        }
        Ok(())
    }
}

/// Checks a pusher rod radius is in `[0.002, 0.08]` m, naming `argument`.
pub(crate) fn check_pusher_radius(radius_m: f64, argument: &'static str) -> Result<()> {
    if (0.002..=0.08).contains(&radius_m) {
        Ok(())
    } else {
        Err(SimError::InvalidArgument { argument, reason: format!("{radius_m} is not in [0.002, 0.08] m") })
    }
}

/// Checks a paddle width is in `[0, 0.3]` m (0: the round rod), naming
/// `argument`.
pub(crate) fn check_pusher_width(width_m: f64, argument: &'static str) -> Result<()> {
    if (0.0..=0.3).contains(&width_m) {
        Ok(())
    } else {
        Err(SimError::InvalidArgument { argument, reason: format!("{width_m} is not in [0, 0.3] m") })
    }
}

/// `T = Trans(xyz) · Rz(yaw) · Ry(pitch) · Rx(roll)` of a URDF `<origin>`.
pub fn urdf_pose_to_isometry(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = pose.xyz.0;
    let [roll, pitch, yaw] = pose.rpy.0;
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_euler_angles(roll, pitch, yaw))
}

fn validate_tree(robot: &urdf_rs::Robot) -> Result<()> {
    let mut names = HashSet::new();
    for link in &robot.links {
        if !names.insert(link.name.as_str()) {
            return Err(SimError::InvalidTree(format!("link `{}` is defined twice", link.name)));
        }
    }
    let mut parent_of: HashMap<&str, &str> = HashMap::new();
    for joint in &robot.joints {
        for link in [&joint.parent.link, &joint.child.link] {
            if !names.contains(link.as_str()) {
                return Err(SimError::MissingLink {
                    link: link.clone(),
                    referenced_by: format!("joint `{}`", joint.name),
                });
            }
        }
        if parent_of.insert(joint.child.link.as_str(), joint.parent.link.as_str()).is_some() {
            return Err(SimError::InvalidTree(format!("link `{}` has two parent joints", joint.child.link)));
        }
        let values = joint.origin.xyz.0.iter().chain(joint.origin.rpy.0.iter()).chain(joint.axis.xyz.0.iter());
        if values.into_iter().any(|v| !v.is_finite()) {
            return Err(SimError::InvalidTree(format!("joint `{}` has a non-finite origin or axis", joint.name)));
        }
    }
    let roots: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).filter(|n| !parent_of.contains_key(n)).collect();
    if roots.len() != 1 {
        return Err(SimError::InvalidTree(format!("expected exactly one root link, found {roots:?}")));
    }
    // Every link must reach the root without revisiting a link (no cycles).
    for link in &robot.links {
        let mut current = link.name.as_str();
        let mut steps = 0;
        while let Some(parent) = parent_of.get(current) {
            current = parent;
            steps += 1;
            if steps > robot.links.len() {
                return Err(SimError::InvalidTree(format!("link `{}` is on a cycle", link.name)));
            }
        }
    }
    Ok(())
}

fn extract_chain(robot: &urdf_rs::Robot, base_link: &str, tip_link: &str) -> Result<Vec<ChainJoint>> {
    let joint_of_child: HashMap<&str, &urdf_rs::Joint> =
        robot.joints.iter().map(|j| (j.child.link.as_str(), j)).collect();
    let mut reversed = Vec::new();
    let mut current = tip_link;
    while current != base_link {
        let joint = joint_of_child
            .get(current)
            .ok_or_else(|| SimError::InvalidTree(format!("no path from `{base_link}` down to `{tip_link}`")))?;
        reversed.push(*joint);
        current = joint.parent.link.as_str();
    }
    reversed
        .into_iter()
        .rev()
        .map(|joint| {
            let kind = match joint.joint_type {
                urdf_rs::JointType::Revolute => {
                    let (lower_rad, upper_rad) = (joint.limit.lower, joint.limit.upper);
                    if !(lower_rad.is_finite() && upper_rad.is_finite() && lower_rad <= upper_rad) {
                        return Err(SimError::InvalidTree(format!(
                            "joint `{}` has invalid limits [{lower_rad}, {upper_rad}]",
                            joint.name
                        )));
                    }
                    JointKind::Revolute { lower_rad, upper_rad }
                }
                urdf_rs::JointType::Continuous => JointKind::Continuous,
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                ref other => {
                    return Err(SimError::UnsupportedJoint {
                        joint: joint.name.clone(),
                        joint_type: format!("{other:?}"),
                    });
                }
            };
            let axis = Unit::try_new(Vector3::from(joint.axis.xyz.0), 1e-9)
                .ok_or_else(|| SimError::InvalidTree(format!("joint `{}` has a zero axis", joint.name)))?;
            let actuated = !matches!(kind, JointKind::Fixed);
            Ok(ChainJoint {
                name: joint.name.clone(),
                parent_link: joint.parent.link.clone(),
                child_link: joint.child.link.clone(),
                origin_in_parent: urdf_pose_to_isometry(&joint.origin),
                axis,
                kind,
                velocity_limit_rad_s: if actuated { joint.limit.velocity } else { 0.0 },
                effort_limit_nm: if actuated { joint.limit.effort } else { 0.0 },
            })
        })
        .collect()
}

fn tool_point(robot: &urdf_rs::Robot, tip_link: &str) -> Point3<f64> {
    let Some(link) = robot.links.iter().find(|l| l.name == tip_link) else {
        return Point3::origin();
    };
    for collision in &link.collision {
        let half_length = match collision.geometry {
            urdf_rs::Geometry::Cylinder { length, .. } => length / 2.0,
            urdf_rs::Geometry::Capsule { length, radius } => length / 2.0 + radius,
            _ => continue,
        };
        return urdf_pose_to_isometry(&collision.origin) * Point3::new(0.0, 0.0, half_length);
    }
    Point3::origin()
}

/// Parses URDF text with urdf-rs after a strict XML parse (roxmltree): the
/// XML crate under urdf-rs (RustyXML 0.3) accepts some malformed XML and
/// then panics while re-serialising it ("No namespace prefix bound", found
/// by fuzzing), so text that is not well-formed XML, with every namespace
/// prefix bound, is an error first. A DTD is refused (roxmltree's default:
/// no entity expansion). A panic inside urdf-rs is still caught and
/// reported as an error, as a last resort.
pub(crate) fn parse_urdf(urdf_xml: &str) -> Result<urdf_rs::Robot> {
    roxmltree::Document::parse(urdf_xml).map_err(|e| SimError::UrdfParse(format!("not well-formed XML: {e}")))?;
    match std::panic::catch_unwind(|| urdf_rs::read_from_string(urdf_xml)) {
        Ok(robot) => robot.map_err(|e| SimError::UrdfParse(e.to_string())),
        Err(_) => Err(SimError::UrdfParse("the URDF reader (urdf-rs) failed on this XML".into())),
    }
}
