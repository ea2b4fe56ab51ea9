//! Ground truth from the simulator, for judging an episode (never for
//! planning): how far the objects are from their goal poses ([`Truth`]),
//! how far the tracked keypoints are from where the true poses put them,
//! and how far the debris pieces are from the goal disc ([`DebrisTruth`]).

use d3fields_core::assignment::assign;
use nalgebra::{Isometry3, Point3};
use sim_rapier::Scene;

use super::task::{PlanarPose, TaskSpec, wrap};
use crate::error::{Error, Result};

/// Ground truth of the object tasks: each object's canonical surface points,
/// and its goal pose.
pub(super) struct Truth {
    points_in_object: Vec<Vec<Point3<f64>>>,
    /// Per object, its goal pose's planar part and support height.
    goals: Vec<(PlanarPose, f64)>,
    /// Per object, how high its centre rests above its support, metres.
    rest_height_m: Vec<f64>,
    /// Per object, which objects' goals it may take (itself; and, when
    /// interchangeable, every interchangeable object of its category).
    may_take: Vec<Vec<usize>>,
}

impl Truth {
    /// 100 surface points of each of `task`'s objects, their goal poses,
    /// and the heights they rest at in `scene` (above the table, or above
    /// the object they start on).
    pub(super) fn new(task: &TaskSpec, scene: &Scene) -> Result<Self> {
        let mut points_in_object = Vec::new();
        let mut rest_height_m = Vec::new();
        for (i, object) in task.objects.iter().enumerate() {
            let id = (i + 1) as u16;
            let body = scene.object(id)?.bodies.first().ok_or_else(|| Error::InvalidArgument {
                argument: "task",
                reason: format!("object {id} has no body"),
            })?;
            points_in_object.push(body.geometry.surface_points(100, 0));
            let now = scene.pose_in_world(id)?;
            let support = match object.start_on {
                Some(k) => {
                    let below = scene.object(k as u16 + 1)?.bodies.first().map_or(0.0, |b| b.geometry.half_extents_m.z);
                    scene.pose_in_world(k as u16 + 1)?.translation.z + below
                }
                None => 0.0,
            };
            rest_height_m.push(now.translation.z - support);
        }
        let goals = task.objects.iter().map(|o| (o.goal, o.goal_support_m)).collect();
        let may_take = task
            .objects
            .iter()
            .enumerate()
            .map(|(i, o)| {
                (0..task.objects.len())
                    .filter(|&g| {
                        let other = &task.objects[g];
                        g == i || (o.interchangeable && other.interchangeable && other.category == o.category)
                    })
                    .collect()
            })
            .collect();
        Ok(Self { points_in_object, goals, rest_height_m, may_take })
    }

    /// Object `i`'s goal pose if it takes goal `g`.
    fn goal_pose(&self, i: usize, g: usize) -> Isometry3<f64> {
        let (pose, support) = self.goals[g];
        pose.at_height(support + self.rest_height_m[i])
    }

    /// The mean distance of object `i`'s points to where goal `g` puts them.
    fn error_to(&self, scene: &Scene, i: usize, g: usize) -> Result<f64> {
        let pose = scene.pose_in_world((i + 1) as u16)?;
        let goal = self.goal_pose(i, g);
        let points = &self.points_in_object[i];
        Ok(points.iter().map(|p| (pose * p - goal * p).norm()).sum::<f64>() / points.len().max(1) as f64)
    }

    /// Per object, the goal it is judged against: itself, or for
    /// interchangeable objects the best assignment of objects to goals
    /// (minimum summed error).
    pub(super) fn assigned_goals(&self, scene: &Scene) -> Result<Vec<usize>> {
        let n = self.goals.len();
        let mut costs = vec![f64::INFINITY; n * n];
        for (i, goals) in self.may_take.iter().enumerate() {
            for &g in goals {
                costs[i * n + g] = self.error_to(scene, i, g)?;
            }
        }
        let a = assign(&costs, n, n)?;
        Ok(a.row_to_column.iter().enumerate().map(|(i, g)| g.unwrap_or(i)).collect())
    }

    /// Per object, the mean distance of its points to their goal positions
    /// (for interchangeable objects, under [`Self::assigned_goals`]).
    pub(super) fn errors_m(&self, scene: &Scene) -> Result<Vec<f64>> {
        let goals = self.assigned_goals(scene)?;
        goals.iter().enumerate().map(|(i, &g)| self.error_to(scene, i, g)).collect()
    }

    /// Per object, its final planar error `(position m, |yaw| rad)` against
    /// its assigned goal.
    pub(super) fn planar_errors(&self, scene: &Scene) -> Result<Vec<(f64, f64)>> {
        let goals = self.assigned_goals(scene)?;
        goals
            .iter()
            .enumerate()
            .map(|(i, &g)| {
                let now = PlanarPose::of(&scene.pose_in_world((i + 1) as u16)?);
                let goal = self.goals[g].0;
                Ok(((now.x_m - goal.x_m).hypot(now.y_m - goal.y_m), wrap(now.yaw_rad - goal.yaw_rad).abs()))
            })
            .collect()
    }

    /// Per object, its tilt from upright (the angle between its `z` axis and
    /// the world's), radians.
    pub(super) fn tilts_rad(&self, scene: &Scene) -> Result<Vec<f64>> {
        (0..self.goals.len())
            .map(|i| {
                let up = scene.pose_in_world((i + 1) as u16)?.rotation * nalgebra::Vector3::z();
                Ok(up.z.clamp(-1.0, 1.0).acos())
            })
            .collect()
    }

    /// The error of the goal `goal` the loop matched for the keypoints
    /// `keypoints_in_world` (flat `x y z`), which are the points
    /// `keypoints_in_object` of objects `instance_of` (see
    /// [`super::report::GoalBelief`]). Keypoints count with their weights in
    /// the goal cost (a match spread over the image counts little, as in the
    /// planner). Each object is judged against the goal, among those it may
    /// take, that its matched points are nearest to. `None` if no keypoint
    /// has a goal point of positive weight.
    pub(super) fn goal_belief(
        &self,
        goal: &super::goal::Goal,
        keypoints_in_world: &[f32],
        keypoints_in_object: &[Point3<f64>],
        instance_of: &[usize],
    ) -> Option<super::report::GoalBelief> {
        use super::planar_fit::PlanarFit;
        let weights = super::goal_floor::keypoint_weights(&goal.cost, instance_of.len());
        let (mut sum_w, mut sum_we) = (0.0f64, 0.0f64);
        let mut per_object = Vec::new();
        for (i, goals) in self.may_take.iter().enumerate() {
            let members: Vec<(usize, [f32; 2], f64)> = (0..instance_of.len())
                .filter_map(|k| match (instance_of[k] == i, goal.targets_xy.get(k).copied().flatten()) {
                    (true, Some(t)) if weights[k] > 0.0 => Some((k, t, f64::from(weights[k]))),
                    _ => None,
                })
                .collect();
            let true_xy = |g: usize, k: usize| {
                let p = self.goal_pose(i, g) * keypoints_in_object[k];
                [p.x, p.y]
            };
            let error = |g: usize, k: usize, t: [f32; 2]| {
                let q = true_xy(g, k);
                (f64::from(t[0]) - q[0]).hypot(f64::from(t[1]) - q[1])
            };
            let weighted = |g: usize| members.iter().map(|&(k, t, w)| w * error(g, k, t)).sum::<f64>();
            let Some(&g) = goals.iter().min_by(|&&a, &&b| weighted(a).total_cmp(&weighted(b))) else { continue };
            if members.is_empty() {
                continue;
            }
            sum_we += weighted(g);
            sum_w += members.iter().map(|m| m.2).sum::<f64>();
            let xy = |k: usize| [keypoints_in_world[3 * k], keypoints_in_world[3 * k + 1]];
            let fit = PlanarFit::weighted(members.iter().map(|&(k, t, w)| (xy(k), t, w as f32)));
            if let Some(fit) = fit {
                let errors: Vec<f64> = members.iter().map(|&(k, _, _)| error(g, k, fit.apply(xy(k)))).collect();
                per_object.push(mean(&errors));
            }
        }
        (sum_w > 0.0).then(|| super::report::GoalBelief {
            keypoint_weighted_mean_m: sum_we / sum_w,
            fit_mean_m: mean(&per_object),
        })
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
