//! Ground truth from the simulator, for judging an episode (never for
//! planning): how far the objects are from their goal poses ([`Truth`]),
//! how far the tracked keypoints are from where the true poses put them,
//! and how far the debris pieces are from the goal disc ([`DebrisTruth`]).

use nalgebra::{Isometry3, Point3};
use sim_rapier::Scene;

use super::error::{RearrangeError, Result};
use super::task::TaskSpec;

/// Ground truth of the object tasks: each object's canonical surface points,
/// and its goal pose.
pub(super) struct Truth {
    points_in_object: Vec<Vec<Point3<f64>>>,
    goal_in_world: Vec<Isometry3<f64>>,
}

impl Truth {
    /// 100 surface points of each of `task`'s objects, and their goal poses
    /// at the objects' current heights in `scene`.
    pub(super) fn new(task: &TaskSpec, scene: &Scene) -> Result<Self> {
        let mut points_in_object = Vec::new();
        let mut goal_in_world = Vec::new();
        for (i, object) in task.objects.iter().enumerate() {
            let id = (i + 1) as u16;
            let body = scene.object(id)?.bodies.first().ok_or_else(|| RearrangeError::InvalidArgument {
                argument: "task",
                reason: format!("object {id} has no body"),
            })?;
            points_in_object.push(body.geometry.surface_points(100, 0));
            let now = scene.pose_in_world(id)?;
            goal_in_world.push(object.goal.at_height(now.translation.z));
        }
        Ok(Self { points_in_object, goal_in_world })
    }

    /// Per object, the mean distance of its points to their goal positions.
    pub(super) fn errors_m(&self, scene: &Scene) -> Result<Vec<f64>> {
        self.points_in_object
            .iter()
            .zip(&self.goal_in_world)
            .enumerate()
            .map(|(i, (points, goal))| {
                let pose = scene.pose_in_world((i + 1) as u16)?;
                Ok(points.iter().map(|p| (pose * p - goal * p).norm()).sum::<f64>() / points.len().max(1) as f64)
            })
            .collect()
    }

    /// The mean of [`Self::errors_m`] over the objects.
    pub(super) fn error_m(&self, scene: &Scene) -> Result<f64> {
        Ok(mean(&self.errors_m(scene)?))
    }
}

/// The mean of `v` (0 when empty).
pub(super) fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Each keypoint of `state` in its object's frame at the scene's true poses
/// (for the ground-truth tracking error).
pub(super) fn in_object_frames(scene: &Scene, state: &[f32], instance_of: &[usize]) -> Result<Vec<Point3<f64>>> {
    state
        .chunks_exact(3)
        .zip(instance_of)
        .map(|(p, &i)| {
            Ok(scene.pose_in_world((i + 1) as u16)?.inverse_transform_point(&Point3::new(
                p[0] as f64,
                p[1] as f64,
                p[2] as f64,
            )))
        })
        .collect()
}

/// Mean distance between the tracked keypoints and where the true poses put
/// them, metres.
pub(super) fn tracking_error_m(
    scene: &Scene,
    state: &[f32],
    instance_of: &[usize],
    in_object: &[Point3<f64>],
) -> Result<f64> {
    let mut sum = 0.0;
    for ((p, &i), q) in state.chunks_exact(3).zip(instance_of).zip(in_object) {
        let pose = scene.pose_in_world((i + 1) as u16)?;
        sum += (Point3::new(p[0] as f64, p[1] as f64, p[2] as f64) - pose * q).norm();
    }
    Ok(sum / instance_of.len().max(1) as f64)
}

/// Ground truth of the debris task: the disc the pieces should end in.
pub(super) struct DebrisTruth {
    /// The disc's centre on the table, world, metres.
    pub(super) centre_xy: [f64; 2],
    /// Its radius, metres.
    pub(super) radius_m: f64,
}

impl DebrisTruth {
    /// Each piece's distance outside the disc, metres (0 inside).
    fn distances_m(&self, scene: &Scene) -> Result<Vec<f64>> {
        Ok(scene
            .body_poses_in_world(1)?
            .iter()
            .map(|p| {
                ((p.translation.x - self.centre_xy[0]).hypot(p.translation.y - self.centre_xy[1]) - self.radius_m)
                    .max(0.0)
            })
            .collect())
    }
    /// The pieces' mean distance outside the disc, metres.
    pub(super) fn error_m(&self, scene: &Scene) -> Result<f64> {
        let d = self.distances_m(scene)?;
        Ok(d.iter().sum::<f64>() / d.len().max(1) as f64)
    }
    /// The fraction of pieces whose centre is in the disc.
    pub(super) fn fraction_inside(&self, scene: &Scene) -> Result<f64> {
        let d = self.distances_m(scene)?;
        Ok(d.iter().filter(|&&x| x == 0.0).count() as f64 / d.len().max(1) as f64)
    }
}
