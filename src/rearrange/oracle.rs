//! The oracle dynamics: every candidate push is executed in a fresh copy of
//! the simulated scene (the upper bound of what a learned model can give).
//!
//! A copy is the task scene rebuilt from its spec (same seed, so the same
//! instances) with every object teleported to its current true pose; the push
//! is executed with the arm, and each keypoint `s_j` of object `i` moves with
//! that object's true motion, `s_j' = T_i' T_i⁻¹ s_j`.

use d3fields_mppi::{BatchDynamics, PlannerRng};
use nalgebra::{Isometry3, Point3};
use sim_rapier::{Push, PushParams, Scene, SceneSpec};

use crate::error::Result;

/// Pushes rolled out in copies of the simulator.
#[derive(Debug, Clone)]
pub struct SimDynamics {
    spec: SceneSpec,
    poses_in_world: Vec<(u16, Isometry3<f64>)>,
    instance_of: Vec<usize>,
    push: PushParams,
}

impl SimDynamics {
    /// Copies of the scene built from `spec` with the objects at
    /// `poses_in_world` (`(instance id, pose)`); keypoint `j` belongs to
    /// entry `instance_of[j]` of `poses_in_world`.
    pub fn new(
        spec: SceneSpec,
        poses_in_world: Vec<(u16, Isometry3<f64>)>,
        instance_of: Vec<usize>,
        push: PushParams,
    ) -> Self {
        Self { spec, poses_in_world, instance_of, push }
    }

    /// Each object's true motion `T_i' T_i⁻¹` under `push`, or `None` when the
    /// push cannot be executed (unreachable).
    pub fn motions(&self, push: &Push) -> Result<Option<Vec<Isometry3<f64>>>> {
        let mut scene = Scene::new(&self.spec)?;
        for (id, pose) in &self.poses_in_world {
            scene.set_pose_in_world(*id, pose)?;
        }
        if scene.execute_push(push, &self.push).is_err() {
            return Ok(None);
        }
        let motions = self
            .poses_in_world
            .iter()
            .map(|(id, before)| Ok(scene.pose_in_world(*id)? * before.inverse()))
            .collect::<Result<Vec<_>>>()?;
        Ok(Some(motions))
    }
}

impl BatchDynamics for SimDynamics {
    type Workspace = ();
    fn state_dim(&self) -> usize {
        self.instance_of.len() * 3
    }
    fn action_dim(&self) -> usize {
        4
    }
    fn workspace(&self, _max_batch: usize) {}
    fn step(&self, _ws: &mut (), states: &[f32], actions: &[f32], _t: usize, _rng: &mut PlannerRng, next: &mut [f32]) {
        let nx = self.state_dim();
        next.copy_from_slice(states);
        for (u, x) in actions.chunks_exact(4).zip(next.chunks_exact_mut(nx)) {
            let push = Push::new([u[0] as f64, u[1] as f64], [u[2] as f64, u[3] as f64]);
            // An unreachable or failed push leaves the keypoints where they are.
            let Ok(Some(motions)) = self.motions(&push) else { continue };
            for (p, &i) in x.chunks_exact_mut(3).zip(&self.instance_of) {
                let q = motions[i] * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                p.copy_from_slice(&[q.x as f32, q.y as f32, q.z as f32]);
            }
        }
    }
}
