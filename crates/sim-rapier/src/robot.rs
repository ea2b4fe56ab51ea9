//! The Gen3 arm in rapier: the URDF loaded through rapier3d-urdf as a
//! multibody with a fixed root and self-contacts disabled, driven by joint
//! position motors.
//!
//! Each actuated joint `i` carries a motor on its angular axis that applies
//! (in rapier's acceleration-based model, so the gains do not depend on the
//! link inertias)
//!
//! ```text
//! q̈_i = k · (q*_i − q_i) + c · (q̇*_i − q̇_i)
//! ```
//!
//! with position target `q*`, velocity feed-forward `q̇*`, stiffness `k` and
//! damping `c` from [`MotorParams`].

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Isometry3, Point3};
use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};

use crate::convert::{isometry_from_pose, pose_from_isometry};
use crate::error::{Result, SimError};
use crate::urdf::RobotModel;

/// Joint motor gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorParams {
    /// Stiffness `k`, 1/s².
    pub stiffness: f64,
    /// Damping `c`, 1/s.
    pub damping: f64,
}

impl Default for MotorParams {
    fn default() -> Self {
        Self { stiffness: 40_000.0, damping: 400.0 }
    }
}

/// The arm inserted into a rapier world.
#[derive(Debug, Clone)]
pub struct RobotArm {
    model: RobotModel,
    base_in_world: Isometry3<f64>,
    link_bodies: HashMap<String, RigidBodyHandle>,
    colliders: Vec<ColliderHandle>,
    /// Body of the child link of every actuated joint, base to tip.
    joint_bodies: Vec<RigidBodyHandle>,
    motor: MotorParams,
}

impl RobotArm {
    /// Inserts `model` with its base at `base_in_world` into the sets, with
    /// every collider's user data set to `collider_user_data` (the label the
    /// renderer reports) and the joints at `q`.
    pub fn insert(
        model: RobotModel,
        base_in_world: Isometry3<f64>,
        q: &[f64],
        collider_user_data: u128,
        motor: MotorParams,
        world: &mut PhysicsWorld,
    ) -> Result<Self> {
        model.check_q(q)?;
        let options = UrdfLoaderOptions {
            make_roots_fixed: true,
            squeeze_empty_fixed_links: false,
            shift: pose_from_isometry(&base_in_world),
            collider_blueprint: ColliderBuilder::default().density(0.0).friction(0.4).user_data(collider_user_data),
            // A sleeping multibody would ignore new motor targets.
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            ..UrdfLoaderOptions::default()
        };
        let robot = UrdfRobot::from_robot(model.urdf(), options, Path::new("."));
        let link_names: Vec<String> = robot
            .links
            .iter()
            .map(|l| model.urdf().links.get(l.urdf_link_index).map_or_else(String::new, |u| u.name.clone()))
            .collect();
        let handles = robot.insert_using_multibody_joints(
            &mut world.bodies,
            &mut world.colliders,
            &mut world.multibody_joints,
            UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
        );
        let mut link_bodies = HashMap::new();
        let mut colliders = Vec::new();
        for (name, link) in link_names.into_iter().zip(&handles.links) {
            link_bodies.insert(name, link.body);
            colliders.extend(link.colliders.iter().map(|c| c.handle));
        }
        let joint_bodies = model
            .actuated_joints()
            .map(|j| {
                link_bodies.get(&j.child_link).copied().ok_or_else(|| SimError::MissingLink {
                    link: j.child_link.clone(),
                    referenced_by: format!("joint `{}` (not created by the URDF loader)", j.name),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let mut arm = Self { model, base_in_world, link_bodies, colliders, joint_bodies, motor };
        let efforts = arm.model.effort_limits_nm();
        arm.for_each_joint(world, |i, joint| {
            joint.data.set_motor_model(JointAxis::AngX, MotorModel::AccelerationBased);
            // The motor torque is capped at the URDF effort limit (N·m).
            joint.data.set_motor_max_force(JointAxis::AngX, efforts[i] as f32);
        })?;
        arm.teleport(world, q)?;
        Ok(arm)
    }

    /// The kinematic model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// The base pose in the world.
    pub fn base_in_world(&self) -> &Isometry3<f64> {
        &self.base_in_world
    }

    /// The robot's colliders.
    pub fn colliders(&self) -> &[ColliderHandle] {
        &self.colliders
    }

    /// The rapier body of a URDF link.
    pub fn link_body(&self, link: &str) -> Option<RigidBodyHandle> {
        self.link_bodies.get(link).copied()
    }

    /// The motor gains.
    pub fn motor_params(&self) -> MotorParams {
        self.motor
    }

    fn for_each_joint(&self, world: &mut PhysicsWorld, mut f: impl FnMut(usize, &mut MultibodyJoint)) -> Result<()> {
        for (i, body) in self.joint_bodies.iter().enumerate() {
            let link_id = *world
                .multibody_joints
                .rigid_body_link(*body)
                .ok_or_else(|| SimError::Diverged("robot link is not part of a multibody".into()))?;
            let link = world
                .multibody_joints
                .get_multibody_mut(link_id.multibody)
                .and_then(|mb| mb.link_mut(link_id.id))
                .ok_or_else(|| SimError::Diverged("robot multibody link vanished".into()))?;
            f(i, &mut link.joint);
        }
        Ok(())
    }

    /// The joint angles rapier currently has, radians.
    pub fn joint_positions(&self, world: &PhysicsWorld) -> Result<Vec<f64>> {
        self.joint_bodies
            .iter()
            .map(|body| {
                let link_id = world
                    .multibody_joints
                    .rigid_body_link(*body)
                    .ok_or_else(|| SimError::Diverged("robot link is not part of a multibody".into()))?;
                world
                    .multibody_joints
                    .get_multibody(link_id.multibody)
                    .and_then(|mb| mb.link(link_id.id))
                    .map(|link| link.joint.coords()[3] as f64)
                    .ok_or_else(|| SimError::Diverged("robot multibody link vanished".into()))
            })
            .collect()
    }

    /// Sets the joint angles directly (zero velocity), moves the link bodies
    /// accordingly and aims the motors at `q`. Colliders follow on the next
    /// physics step.
    pub fn teleport(&mut self, world: &mut PhysicsWorld, q: &[f64]) -> Result<()> {
        self.model.check_q(q)?;
        let (k, c) = (self.motor.stiffness as f32, self.motor.damping as f32);
        self.for_each_joint(world, |i, joint| {
            let current = joint.coords()[3];
            joint.apply_displacement(&[q[i] as f32 - current]);
            joint.data.set_motor(JointAxis::AngX, q[i] as f32, 0.0, k, c);
        })?;
        let body = self.joint_bodies.first().copied();
        let link_id = body.and_then(|b| world.multibody_joints.rigid_body_link(b).copied());
        if let Some(mb) = link_id.and_then(|l| world.multibody_joints.get_multibody_mut(l.multibody)) {
            mb.generalized_velocity_mut().fill(0.0);
            mb.forward_kinematics(&world.bodies, true);
            mb.update_rigid_bodies(&mut world.bodies, true);
        }
        Ok(())
    }

    /// Aims the motors at `q_target` with velocity feed-forward `qd_target`.
    pub fn set_motor_targets(&self, world: &mut PhysicsWorld, q_target: &[f64], qd_target: &[f64]) -> Result<()> {
        self.model.check_q(q_target)?;
        if qd_target.len() != q_target.len() {
            return Err(SimError::InvalidArgument {
                argument: "qd_target",
                reason: "length differs from q_target".into(),
            });
        }
        let (k, c) = (self.motor.stiffness as f32, self.motor.damping as f32);
        self.for_each_joint(world, |i, joint| {
            joint.data.set_motor(JointAxis::AngX, q_target[i] as f32, qd_target[i] as f32, k, c);
        })
    }

    /// The pose of a URDF link as rapier reports it, world frame.
    pub fn link_pose_in_world(&self, world: &PhysicsWorld, link: &str) -> Result<Isometry3<f64>> {
        let handle = self.link_body(link).ok_or_else(|| SimError::MissingLink {
            link: link.to_owned(),
            referenced_by: "link_pose_in_world".into(),
        })?;
        let body = world.bodies.get(handle).ok_or_else(|| SimError::Diverged("robot body vanished".into()))?;
        Ok(isometry_from_pose(body.position()))
    }

    /// The tool point (pusher tip) as rapier reports it, world frame.
    pub fn tool_point_in_world(&self, world: &PhysicsWorld) -> Result<Point3<f64>> {
        let tip = self.link_pose_in_world(world, self.model.tip_link())?;
        Ok(tip * self.model.tool_point_in_tip())
    }
}
