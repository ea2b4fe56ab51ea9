//! The goal cost that perception alone leaves (issue 39: "a goal-reached
//! test that knows the noise").
//!
//! The goal points come from Eq. 7's correspondences, which are only
//! approximately right: matched across instances, quantised to the goal
//! image's patches, spread over faces the goal image does not show. Pushes
//! move each object rigidly on the table, so the part of Eq. 8's cost that no
//! planar rigid motion of the objects removes is a floor no push can go
//! below:
//!
//! ```text
//! c_floor = min over (θ_i, t_i) of c_goal({ T_{o(j)} s_j }_j),   T_i = (θ_i, t_i) about object i's centroid
//! ```
//!
//! (pixels², mean over keypoints as Eq. 8; objects with fewer than 3 goal
//! points stay where they are). The minimum is searched from the weighted
//! planar fit ([`PlanarFit::weighted`], Eq. 8's weights) of each object's
//! keypoints onto their goal points on the table, by gradient descent on
//! the pixel cost itself (`∂c/∂t_i = Σ_j ∂c/∂s_j`, `∂c/∂θ_i = Σ_j (s_j −
//! c_i) × ∂c/∂s_j`, the rotation scaled by the object's radius, backtracking
//! steps); the result is never above the cost now (no motion is one
//! candidate). It is an upper bound on the true minimum, tight when the
//! descent finds it. Near the goal the cost is `c_floor + δ²` for a residual
//! offset `δ` (pixels) from the best pose, so the loop stops when
//! `c − c_floor ≤ floor_margin_px²`, a margin about the tracker's own error
//! ([`super::RearrangeParams::goal_reached`]; or, as before, when
//! `c ≤ stop_rms_px²`).

use d3fields_core::goal_cost::GoalCost;

use super::goal::Goal;
use super::object_count::object_count;
use super::planar_fit::PlanarFit;
use crate::error::Result;

/// Gradient steps of the descent from the weighted fit.
const DESCENT_STEPS: usize = 40;

/// The cost floor `c_floor` (see the module documentation) of `goal` for
/// `keypoints_in_world` (`N × 3`, flattened; keypoint `j` on object
/// `object_of[j]`).
pub(super) fn cost_floor(goal: &Goal, keypoints_in_world: &[f32], object_of: &[usize]) -> Result<f32> {
    let rows = keypoints_in_world.as_chunks::<3>().0;
    let cost_now = goal.cost.cost(rows)?;
    let weights = keypoint_weights(&goal.cost, rows.len());
    let objects = object_count(object_of);
    let fits: Vec<Option<PlanarFit>> = (0..objects)
        .map(|o| {
            let pairs =
                rows.iter().zip(object_of).zip(&goal.targets_xy).zip(&weights).filter_map(move |(((p, &i), g), &w)| {
                    match (i == o, g) {
                        (true, Some(g)) => Some(([p[0], p[1]], *g, w)),
                        _ => None,
                    }
                });
            PlanarFit::weighted(pairs)
        })
        .collect();
    let fitted: Vec<[f32; 3]> = rows
        .iter()
        .zip(object_of)
        .map(|(p, &o)| match fits.get(o).copied().flatten() {
            Some(fit) => {
                let [x, y] = fit.apply([p[0], p[1]]);
                [x, y, p[2]]
            }
            None => *p,
        })
        .collect();
    let movable: Vec<bool> = (0..objects).map(|o| fits[o].is_some()).collect();
    let descended = descend(&goal.cost, fitted, object_of, &movable)?;
    Ok(descended.min(cost_now))
}

/// Per keypoint, its summed weight in the goal's terms.
pub(super) fn keypoint_weights(cost: &GoalCost, n: usize) -> Vec<f32> {
    let mut weights = vec![0.0f32; n];
    for term in cost.terms() {
        for (&j, &w) in term.keypoint_indices.iter().zip(&term.weights) {
            if let Some(slot) = weights.get_mut(j) {
                *slot += w;
            }
        }
    }
    weights
}

/// The least cost found by [`DESCENT_STEPS`] backtracking gradient steps
/// over the planar motions of the `movable` objects, starting at `points`.
fn descend(cost: &GoalCost, mut points: Vec<[f32; 3]>, object_of: &[usize], movable: &[bool]) -> Result<f32> {
    let objects = movable.len();
    let mut grad = vec![[0.0f32; 3]; points.len()];
    let mut current = cost.cost_and_gradient(&points, &mut grad)?;
    // A first step that moves the keypoints about 1 cm.
    let mut step: Option<f32> = None;
    for _ in 0..DESCENT_STEPS {
        // Per object: its centroid, radius and the gradient in (t_x, t_y,
        // arc length θ·r) about the centroid.
        let mut centroid = vec![([0.0f32; 2], 0usize); objects];
        for (p, &o) in points.iter().zip(object_of) {
            centroid[o].0[0] += p[0];
            centroid[o].0[1] += p[1];
            centroid[o].1 += 1;
        }
        let centroid: Vec<[f32; 2]> = centroid
            .iter()
            .map(|(c, n)| if *n > 0 { [c[0] / *n as f32, c[1] / *n as f32] } else { [0.0; 2] })
            .collect();
        let mut radius2 = vec![(0.0f32, 0usize); objects];
        let mut g = vec![[0.0f32; 3]; objects];
        for ((p, gp), &o) in points.iter().zip(&grad).zip(object_of) {
            let d = [p[0] - centroid[o][0], p[1] - centroid[o][1]];
            radius2[o].0 += d[0] * d[0] + d[1] * d[1];
            radius2[o].1 += 1;
            g[o][0] += gp[0];
            g[o][1] += gp[1];
            g[o][2] += d[0] * gp[1] - d[1] * gp[0];
        }
        let radius: Vec<f32> =
            radius2.iter().map(|(s, n)| if *n > 0 { (s / *n as f32).sqrt().max(1e-3) } else { 1.0 }).collect();
        for o in 0..objects {
            if movable[o] {
                g[o][2] /= radius[o];
            } else {
                g[o] = [0.0; 3];
            }
        }
        let norm = g.iter().flatten().map(|x| x * x).sum::<f32>().sqrt();
        if !norm.is_finite() || norm == 0.0 {
            break;
        }
        let mut alpha = step.unwrap_or(0.01 / norm);
        let mut accepted = false;
        for _ in 0..20 {
            let trial: Vec<[f32; 3]> = points
                .iter()
                .zip(object_of)
                .map(|(p, &o)| {
                    let [tx, ty, arc] = g[o].map(|x| -alpha * x);
                    let (s, c) = (arc / radius[o]).sin_cos();
                    let d = [p[0] - centroid[o][0], p[1] - centroid[o][1]];
                    [centroid[o][0] + tx + c * d[0] - s * d[1], centroid[o][1] + ty + s * d[0] + c * d[1], p[2]]
                })
                .collect();
            let mut trial_grad = vec![[0.0f32; 3]; points.len()];
            let c = cost.cost_and_gradient(&trial, &mut trial_grad)?;
            if c < current {
                (points, grad, current) = (trial, trial_grad, c);
                accepted = true;
                break;
            }
            alpha *= 0.5;
        }
        if !accepted {
            break;
        }
        step = Some(2.0 * alpha);
    }
    Ok(current)
}

#[cfg(test)]
mod tests {
    use d3fields_core::goal_cost::{GoalCost, GoalTerm};

    use super::*;
    use crate::rearrange::goal::reference_camera;

    /// A goal over two objects' keypoints (`N × 3`): object 0's goal points
    /// are its keypoints moved by a planar rotation and translation, plus
    /// per-keypoint pixel offsets `noise_px`, weighted `weights` (summing to
    /// 1); object 1 has no goal.
    fn moved_goal(
        keypoints: &[[f32; 3]],
        object_of: &[usize],
        noise_px: &[[f32; 2]],
        weights: &[f32],
    ) -> (Goal, Vec<[f32; 3]>) {
        let camera = reference_camera().unwrap();
        let (s, c) = 0.5f32.sin_cos();
        let truth: Vec<[f32; 3]> = keypoints
            .iter()
            .zip(object_of)
            .map(|(p, &o)| if o == 0 { [c * p[0] - s * p[1] + 0.1, s * p[0] + c * p[1] - 0.05, p[2]] } else { *p })
            .collect();
        let constrained: Vec<usize> = (0..keypoints.len()).filter(|&j| object_of[j] == 0).collect();
        let goal_px: Vec<[f32; 2]> = constrained
            .iter()
            .zip(noise_px)
            .map(|(&j, e)| {
                let p = truth[j];
                let (u, v, _) = camera.project(nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
                [u as f32 + e[0], v as f32 + e[1]]
            })
            .collect();
        let targets_xy = (0..keypoints.len())
            .map(|j| {
                constrained.iter().position(|&k| k == j).and_then(|i| {
                    camera
                        .pixel_on_plane_z(goal_px[i][0] as f64, goal_px[i][1] as f64, keypoints[j][2] as f64)
                        .map(|q| [q.x as f32, q.y as f32])
                })
            })
            .collect();
        let term = GoalTerm { camera, keypoint_indices: constrained, goal_px, weights: weights.to_vec() };
        (Goal { cost: GoalCost::new(keypoints.len(), vec![term]).unwrap(), targets_xy }, truth)
    }

    const KEYPOINTS: [[f32; 3]; 8] = [
        [-0.2, -0.1, 0.03],
        [-0.15, -0.1, 0.03],
        [-0.2, -0.05, 0.03],
        [-0.16, -0.04, 0.03],
        [-0.18, -0.08, 0.03],
        [0.1, 0.1, 0.03],
        [0.12, 0.1, 0.03],
        [0.1, 0.12, 0.03],
    ];
    const OBJECT_OF: [usize; 8] = [0, 0, 0, 0, 0, 1, 1, 1];

    #[test]
    fn exact_goal_points_leave_no_floor_and_an_unconstrained_object_stays() {
        let (goal, _) = moved_goal(&KEYPOINTS, &OBJECT_OF, &[[0.0; 2]; 5], &[0.2; 5]);
        let flat: Vec<f32> = KEYPOINTS.iter().flatten().copied().collect();
        let cost = goal.cost.cost(&KEYPOINTS).unwrap();
        let floor = cost_floor(&goal, &flat, &OBJECT_OF).unwrap();
        assert!(cost > 1000.0 && floor < 1e-2, "cost {cost}, floor {floor}");
    }

    /// With offsets on the goal points, the true pose costs their mean
    /// square; no rigid motion does better (top-down camera, one height:
    /// pixels are an affine map of the table, so the planar fit is the
    /// least-squares optimum), and offsets that are not a rigid motion
    /// cannot be removed by one.
    #[test]
    fn offsets_no_rigid_motion_removes_are_the_floor() {
        let noise = [[6.0, -3.0], [-4.0, 5.0], [2.0, 7.0], [-5.0, -6.0], [1.0, -3.0]];
        let (goal, truth) = moved_goal(&KEYPOINTS, &OBJECT_OF, &noise, &[0.2; 5]);
        let flat: Vec<f32> = KEYPOINTS.iter().flatten().copied().collect();
        let at_truth = goal.cost.cost(&truth).unwrap();
        let expected = noise.iter().map(|e| e[0] * e[0] + e[1] * e[1]).sum::<f32>() / 5.0;
        assert!((at_truth - expected).abs() < 0.05 * expected, "{at_truth} against {expected}");
        let floor = cost_floor(&goal, &flat, &OBJECT_OF).unwrap();
        assert!(floor <= at_truth * 1.001 && floor > 0.5 * at_truth, "floor {floor}, at the true pose {at_truth}");
    }

    /// A keypoint whose match is spread (a face the goal image does not
    /// show) weighs little in Eq. 8 but is far off: the unweighted fit on
    /// the table follows it and costs more than the true pose; the floor
    /// weights it as the cost does and descends on the cost, so it stays at
    /// or below the true pose's cost.
    #[test]
    fn a_far_keypoint_of_little_weight_does_not_lift_the_floor() {
        let noise = [[2.0, -1.0], [-1.0, 2.0], [1.0, 1.0], [-2.0, -1.0], [60.0, -45.0]];
        let weights = [0.2475, 0.2475, 0.2475, 0.2475, 0.01];
        let (goal, truth) = moved_goal(&KEYPOINTS, &OBJECT_OF, &noise, &weights);
        let flat: Vec<f32> = KEYPOINTS.iter().flatten().copied().collect();
        let at_truth = goal.cost.cost(&truth).unwrap();
        let pairs: Vec<_> =
            KEYPOINTS[..5].iter().zip(&goal.targets_xy).map(|(p, g)| ([p[0], p[1]], g.unwrap())).collect();
        let unweighted = PlanarFit::new(&pairs).unwrap();
        let mut moved = KEYPOINTS;
        for p in &mut moved[..5] {
            let [x, y] = unweighted.apply([p[0], p[1]]);
            (p[0], p[1]) = (x, y);
        }
        let at_unweighted = goal.cost.cost(&moved).unwrap();
        let floor = cost_floor(&goal, &flat, &OBJECT_OF).unwrap();
        assert!(at_unweighted > 1.5 * at_truth, "the unweighted fit costs {at_unweighted}, the true pose {at_truth}");
        assert!(floor <= at_truth * 1.001 && floor > 0.5 * at_truth, "floor {floor}, at the true pose {at_truth}");
    }
}
