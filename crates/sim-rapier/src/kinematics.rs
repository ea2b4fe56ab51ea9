//! Forward kinematics and the geometric Jacobian of the base→tip chain.
//!
//! With `T_0 = I` (the base frame) and, for chain joint `k`,
//! `T_k = T_{k-1} · T_origin,k · Rot(a_k, q_k)` (no rotation for fixed joints),
//! the tip frame is the last `T_k` and the tool point is
//! `p = T_tip · p_tool`. For actuated joint `i` with world axis
//! `ω_i = R_i a_i` through the joint origin `o_i`, the geometric Jacobian of
//! the tool point and of the tool frame's orientation is
//!
//! ```text
//! J_v[:, i] = ω_i × (p − o_i),     J_ω[:, i] = ω_i .
//! ```

use nalgebra::{Isometry3, Matrix3xX, Point3, UnitQuaternion, Vector3};

use crate::error::{Result, SimError};
use crate::urdf::RobotModel;

/// Poses of the chain links in the base frame for one joint configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainPoses {
    /// `(link name, pose in base)` for the base link and every chain child
    /// link, base to tip.
    pub links_in_base: Vec<(String, Isometry3<f64>)>,
    /// The tool point in the base frame, metres.
    pub tool_point_in_base: Point3<f64>,
    /// Joint origins `o_i` in the base frame, one per degree of freedom.
    pub joint_origins_in_base: Vec<Point3<f64>>,
    /// Joint axes `ω_i` in the base frame, one per degree of freedom.
    pub joint_axes_in_base: Vec<Vector3<f64>>,
}

impl ChainPoses {
    /// The tip link's pose in the base frame.
    pub fn tip_in_base(&self) -> Isometry3<f64> {
        self.links_in_base.last().map_or_else(Isometry3::identity, |(_, pose)| *pose)
    }

    /// The pose of a named chain link in the base frame.
    pub fn link_in_base(&self, link: &str) -> Option<Isometry3<f64>> {
        self.links_in_base.iter().find(|(name, _)| name == link).map(|(_, pose)| *pose)
    }
}

/// The tool-point and orientation Jacobians `(J_v, J_ω)`, `3 × n` each, in
/// the base frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ToolJacobian {
    /// Linear velocity of the tool point per unit joint velocity.
    pub linear: Matrix3xX<f64>,
    /// Angular velocity of the tip frame per unit joint velocity.
    pub angular: Matrix3xX<f64>,
}

impl RobotModel {
    /// Forward kinematics at `q` (one angle per degree of freedom, radians).
    /// Errors if `q` has the wrong length or non-finite entries.
    pub fn forward_kinematics(&self, q: &[f64]) -> Result<ChainPoses> {
        self.check_q(q)?;
        let mut pose = Isometry3::identity();
        let mut links_in_base = vec![(self.base_link().to_owned(), pose)];
        let mut joint_origins_in_base = Vec::with_capacity(q.len());
        let mut joint_axes_in_base = Vec::with_capacity(q.len());
        let mut next_q = q.iter();
        for joint in self.chain() {
            pose *= joint.origin_in_parent;
            if joint.is_actuated() {
                let angle = *next_q.next().ok_or_else(|| SimError::InvalidArgument {
                    argument: "q",
                    reason: "fewer values than actuated joints".into(),
                })?;
                joint_origins_in_base.push(Point3::from(pose.translation.vector));
                joint_axes_in_base.push(pose.rotation * joint.axis.into_inner());
                pose *= UnitQuaternion::from_axis_angle(&joint.axis, angle);
            }
            links_in_base.push((joint.child_link.clone(), pose));
        }
        let tool_point_in_base = pose * self.tool_point_in_tip();
        Ok(ChainPoses { links_in_base, tool_point_in_base, joint_origins_in_base, joint_axes_in_base })
    }

    /// The pose of a named chain link in the base frame at `q`.
    ///
    /// ```
    /// let model = sim_rapier::RobotModel::gen3().unwrap();
    /// let ee = model.link_pose_in_base("end_effector_link", &[0.0; 7]).unwrap();
    /// assert!((ee.translation.vector.z - 1.1874).abs() < 1e-4);
    /// ```
    pub fn link_pose_in_base(&self, link: &str, q: &[f64]) -> Result<Isometry3<f64>> {
        self.forward_kinematics(q)?.link_in_base(link).ok_or_else(|| SimError::MissingLink {
            link: link.to_owned(),
            referenced_by: "link_pose_in_base (not on the base→tip chain)".into(),
        })
    }

    /// The tool-point Jacobian at `q` (see the module docs).
    pub fn tool_jacobian(&self, q: &[f64]) -> Result<(ChainPoses, ToolJacobian)> {
        let poses = self.forward_kinematics(q)?;
        let n = q.len();
        let mut linear = Matrix3xX::zeros(n);
        let mut angular = Matrix3xX::zeros(n);
        for i in 0..n {
            let axis = poses.joint_axes_in_base[i];
            let lever = poses.tool_point_in_base - poses.joint_origins_in_base[i];
            linear.set_column(i, &axis.cross(&lever));
            angular.set_column(i, &axis);
        }
        Ok((poses, ToolJacobian { linear, angular }))
    }
}
