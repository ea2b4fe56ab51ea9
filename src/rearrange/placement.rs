//! Planning a pick-and-place: the grasp from an object's keypoints, the
//! support under a place pose, and MPPI over the place pose against the goal
//! cost (Eq. 8).
//!
//! **Grasp.** With the object's keypoints `p_i` (world), top height
//! `z_top = max z_i`: the TCP closes at the centroid (top view) of the
//! keypoints within 3 cm of the top, `grasp_depth` below `z_top`, with the
//! tool's `x` along the principal axis of all keypoints' top-view positions,
//! so the fingers close across the object's narrow side.
//!
//! **Dynamics of a grasped object.** It moves rigidly with the gripper: a
//! place action `u = (x, y, ψ)` (the TCP's place position and its turn about
//! `z`) maps every keypoint of the object by
//!
//! ```text
//! p'_xy = R(ψ) (p_xy − g_xy) + (x, y),     p'_z = p_z + s(p'_xy) − s₀,
//! ```
//!
//! with `g` the grasp, `s₀` the support height under the object now and
//! `s(·)` the highest observed surface under the moved footprint (the
//! [`SupportMap`], built from the views' depth without the object's and the
//! arm's pixels), so an object can be set onto a pad or another object. The
//! other objects' keypoints stay.
//!
//! **Cost.** Eq. 8 over all keypoints, plus a penalty where the support
//! under the footprint varies by more than `max_support_step_m` (the object
//! would rest tilted on something, or inside another object), and one for a
//! place TCP outside the box the arm reaches (`reach_xy_m`). MPPI samples
//! `u = u₀ + δ` around the rigid fit `u₀` of the keypoints onto their goal
//! points (Eq. 7), so the control cost keeps the plan near it.

use d3fields_core::goal_cost::GoalCost;
use d3fields_mppi::{Bounds, Covariance, FnDynamics, Mppi, MppiParams};
use nalgebra::{Matrix2, SymmetricEigen, Vector2};

use super::goal::Goal;
use super::params::PickPlaceTaskParams;
use super::perception::Perceived;
use crate::error::Result;

/// Keypoints within this of the top height choose where the TCP closes, metres.
const TOP_BAND_M: f32 = 0.03;

/// The lowest TCP height a grasp closes at, metres.
const MIN_GRASP_HEIGHT_M: f64 = 0.012;

/// The support is taken this far below an object's lowest keypoint, metres.
const SUPPORT_BELOW_LOWEST_M: f32 = 0.004;

/// The penalty of an uneven support, pixels² per metre of step.
const SUPPORT_STEP_PENALTY: f32 = 1e6;

/// Where the TCP closes on an object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Grasp {
    /// TCP position, world, metres.
    pub(super) tcp_m: [f64; 3],
    /// The tool `x` axis' yaw, radians.
    pub(super) yaw_rad: f64,
}

/// The grasp of an object from its keypoints (see the module documentation).
pub(super) fn grasp_from_keypoints(points: &[[f32; 3]], params: &PickPlaceTaskParams) -> Option<Grasp> {
    let z_top = points.iter().map(|p| p[2]).fold(f32::NEG_INFINITY, f32::max);
    let top: Vec<&[f32; 3]> = points.iter().filter(|p| p[2] >= z_top - TOP_BAND_M).collect();
    if top.is_empty() || !z_top.is_finite() {
        return None;
    }
    let centre = |set: &[&[f32; 3]]| {
        let n = set.len() as f64;
        set.iter().fold(Vector2::zeros(), |acc, p| acc + Vector2::new(p[0] as f64, p[1] as f64)) / n
    };
    let c_top = centre(&top);
    let all: Vec<&[f32; 3]> = points.iter().collect();
    let c_all = centre(&all);
    let cov = all.iter().fold(Matrix2::zeros(), |acc, p| {
        let d = Vector2::new(p[0] as f64, p[1] as f64) - c_all;
        acc + d * d.transpose()
    });
    let eig = SymmetricEigen::new(cov);
    let major = if eig.eigenvalues[0] >= eig.eigenvalues[1] { 0 } else { 1 };
    let axis = eig.eigenvectors.column(major);
    let z = (z_top as f64 - params.grasp_depth_m).max(MIN_GRASP_HEIGHT_M);
    Some(Grasp { tcp_m: [c_top.x, c_top.y, z], yaw_rad: axis[1].atan2(axis[0]) })
}

/// The highest observed surface per top-view cell, world frame.
#[derive(Debug, Clone)]
pub(super) struct SupportMap {
    origin_xy_m: [f32; 2],
    cell_m: f32,
    cols: usize,
    rows: usize,
    /// Per cell, the highest back-projected reading, metres (NaN: not seen).
    heights_m: Vec<f32>,
}

impl SupportMap {
    /// Cell edge, metres.
    const CELL_M: f32 = 0.01;

    /// The map over `bounds_xy_m` from every view's readings, leaving out
    /// pixels labelled `exclude` (the object to move) or `robot`.
    pub(super) fn from_observation(obs: &Perceived, exclude: u16, robot: u16, bounds_xy_m: [[f32; 2]; 2]) -> Self {
        let cell_m = Self::CELL_M;
        let cols = (((bounds_xy_m[0][1] - bounds_xy_m[0][0]) / cell_m).ceil().max(1.0)) as usize;
        let rows = (((bounds_xy_m[1][1] - bounds_xy_m[1][0]) / cell_m).ceil().max(1.0)) as usize;
        let mut map = Self {
            origin_xy_m: [bounds_xy_m[0][0], bounds_xy_m[1][0]],
            cell_m,
            cols,
            rows,
            heights_m: vec![f32::NAN; cols * rows],
        };
        for (view, labels) in obs.field.views().iter().zip(&obs.labels) {
            let to_world = view.camera().pixel_to_world();
            let width = view.camera().intrinsics().width;
            for (idx, (&z, &l)) in view.depth_m().iter().zip(labels).enumerate() {
                if !(z.is_finite() && z > 0.0) || l == exclude || l == robot {
                    continue;
                }
                let p = to_world((idx % width) as f64, (idx / width) as f64, z as f64);
                if let Some(cell) = map.cell(p.x as f32, p.y as f32) {
                    let h = &mut map.heights_m[cell];
                    *h = if h.is_nan() { p.z as f32 } else { h.max(p.z as f32) };
                }
            }
        }
        map
    }

    fn cell(&self, x: f32, y: f32) -> Option<usize> {
        let c = ((x - self.origin_xy_m[0]) / self.cell_m).floor();
        let r = ((y - self.origin_xy_m[1]) / self.cell_m).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.cols && (r as usize) < self.rows)
            .then(|| r as usize * self.cols + c as usize)
    }

    /// The support under the top-view points `xy` and how uneven it is,
    /// metres: over the cells seen under them, the 75th percentile of the
    /// heights (robust to a neighbour's edge pixels falling into a cell) and
    /// the spread between the 90th and the 10th. Cells nobody saw (under an
    /// object that hides them) do not count; with none seen, the table.
    pub(super) fn under(&self, xy: impl Iterator<Item = [f32; 2]>) -> (f32, f32) {
        let mut seen: Vec<f32> =
            xy.filter_map(|p| self.cell(p[0], p[1])).map(|c| self.heights_m[c]).filter(|h| !h.is_nan()).collect();
        if seen.is_empty() {
            return (0.0, 0.0);
        }
        seen.sort_unstable_by(f32::total_cmp);
        let at = |q: f32| seen[((seen.len() - 1) as f32 * q).round() as usize];
        (at(0.75).max(0.0), at(0.9) - at(0.1))
    }
}

/// A planned placement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Placement {
    /// The TCP's place position `(x, y)` and turn `ψ`.
    pub(super) action: [f32; 3],
    /// The TCP's place height, metres.
    pub(super) tcp_z_m: f64,
    /// The predicted goal cost after it.
    pub(super) predicted_cost: f32,
    /// The grasp's top-view position `g_xy`, metres.
    grasp_xy: [f32; 2],
    /// How far the executed place lowers or lifts the object: the TCP's
    /// place height less its grasp height and the release clearance, metres.
    lift_m: f32,
}

impl Placement {
    /// `state` with the keypoints `range` moved as the executed place moves
    /// them: `R(ψ)(p_xy − g_xy) + (x, y)` and `p_z + lift_m`; the other
    /// keypoints stay.
    pub(super) fn predict(&self, state: &[f32], range: std::ops::Range<usize>) -> Vec<f32> {
        let mut next = state.to_vec();
        turn_about_grasp(state, range.clone(), self.grasp_xy, self.action, &mut next);
        for k in range {
            next[3 * k + 2] = state[3 * k + 2] + self.lift_m;
        }
        next
    }
}

/// `next_xy = R(ψ) (p_xy − g_xy) + (x, y)` for the keypoints `range` of
/// `state`, `u = (x, y, ψ)`; leaves everything else in `next` as it is.
fn turn_about_grasp(state: &[f32], range: std::ops::Range<usize>, grasp_xy: [f32; 2], u: [f32; 3], next: &mut [f32]) {
    let (s, c) = u[2].sin_cos();
    for k in range {
        let (dx, dy) = (state[3 * k] - grasp_xy[0], state[3 * k + 1] - grasp_xy[1]);
        next[3 * k] = c * dx - s * dy + u[0];
        next[3 * k + 1] = s * dx + c * dy + u[1];
    }
}

/// Everything that decides where one keypoint set goes under a place action.
struct Rigid<'a> {
    range: std::ops::Range<usize>,
    grasp_xy: [f32; 2],
    support_now_m: f32,
    support: &'a SupportMap,
}

impl Rigid<'_> {
    /// `next` = `state` with the object's keypoints moved by `u`; returns the
    /// support step under them.
    fn apply(&self, state: &[f32], u: [f32; 3], next: &mut [f32]) -> (f32, f32) {
        next.copy_from_slice(state);
        turn_about_grasp(state, self.range.clone(), self.grasp_xy, u, next);
        let (hi, step) = self.support_under(next);
        for k in self.range.clone() {
            next[3 * k + 2] = state[3 * k + 2] + hi - self.support_now_m;
        }
        (hi, step)
    }

    /// The support under the object's keypoints in `moved` (already moved
    /// in the top view) and its step.
    fn support_under(&self, moved: &[f32]) -> (f32, f32) {
        let (hi, lo) = self.support.under(self.range.clone().map(|k| [moved[3 * k], moved[3 * k + 1]]));
        (hi, hi - lo)
    }
}

/// Plans where to put object `range` of `state` (concatenated keypoints,
/// `N × 3`), grasped at `grasp`, under the goal `goal`.
pub(super) fn plan_placement(
    state: &[f32],
    range: std::ops::Range<usize>,
    grasp: &Grasp,
    goal: &Goal,
    support: &SupportMap,
    params: &PickPlaceTaskParams,
    seed: u64,
) -> Result<Option<Placement>> {
    let points: Vec<[f32; 3]> = range.clone().map(|k| [state[3 * k], state[3 * k + 1], state[3 * k + 2]]).collect();
    // What the object rests on now: just below its lowest keypoint (the
    // cells under it are hidden by the object itself).
    let lowest = points.iter().map(|p| p[2]).fold(f32::INFINITY, f32::min);
    let support_now_m = (lowest - SUPPORT_BELOW_LOWEST_M).max(0.0);
    let rigid = Rigid {
        range: range.clone(),
        grasp_xy: [grasp.tcp_m[0] as f32, grasp.tcp_m[1] as f32],
        support_now_m,
        support,
    };
    let Some(u0) = rigid_guess(&points, &goal.targets_xy[range.clone()], rigid.grasp_xy) else {
        return Ok(None);
    };
    let cost = PlaceCost {
        goal: &goal.cost,
        rigid: &rigid,
        u0,
        state_dim: state.len(),
        penalty_step_m: params.max_support_step_m,
        reach: params.reach_xy_m,
    };
    let mut next = vec![0.0f32; state.len()];
    let (_, step0) = rigid.apply(state, u0, &mut next);
    let cost0 = cost.of(&next, step0, u0);

    let dynamics = FnDynamics::new(state.len(), 3, |x: &[f32], d: &[f32], out: &mut [f32]| {
        let u = [u0[0] + d[0], u0[1] + d[1], u0[2] + d[2]];
        rigid.apply(x, u, out);
    });
    let sigma = params.sigma;
    let mppi_params = MppiParams {
        samples: params.samples,
        horizon: 1,
        lambda: (0.05 * cost0).max(1.0),
        covariance: Covariance::Diagonal(sigma.iter().map(|s| s * s).collect()),
        bounds: Some(Bounds {
            lower: vec![-0.15, -0.15, -std::f32::consts::PI],
            upper: vec![0.15, 0.15, std::f32::consts::PI],
        }),
        sample_nominal: true,
        iterations: params.iterations,
        seed,
        ..MppiParams::default()
    };
    let mut mppi = Mppi::new(dynamics, cost, mppi_params)?;
    let delta = mppi.command(state)?.to_vec();
    let u = [u0[0] + delta[0], u0[1] + delta[1], u0[2] + delta[2]];
    let (hi, step) = rigid.apply(state, u, &mut next);
    let cost_u = cost.of(&next, step, u);
    let (action, predicted_cost, support_after) = if cost_u <= cost0 {
        (u, cost_u, hi)
    } else {
        let (hi0, _) = rigid.apply(state, u0, &mut next);
        (u0, cost0, hi0)
    };
    let tcp_z_m =
        (grasp.tcp_m[2] + (support_after - support_now_m) as f64 + params.release_clearance_m).max(MIN_GRASP_HEIGHT_M);
    let lift_m = (tcp_z_m - grasp.tcp_m[2] - params.release_clearance_m) as f32;
    Ok(Some(Placement { action, tcp_z_m, predicted_cost, grasp_xy: rigid.grasp_xy, lift_m }))
}

/// The cost of one sampled place action: Eq. 8, the support penalty and the
/// reach penalty.
#[derive(Clone, Copy)]
struct PlaceCost<'a> {
    goal: &'a GoalCost,
    rigid: &'a Rigid<'a>,
    u0: [f32; 3],
    /// The length of a state, `3 N`.
    state_dim: usize,
    penalty_step_m: f32,
    reach: [[f32; 2]; 2],
}

impl PlaceCost<'_> {
    /// The cost of the keypoints `next` after the place `u` with the support step `step`.
    fn of(&self, next: &[f32], step: f32, u: [f32; 3]) -> f32 {
        let c = self.goal.cost(next.as_chunks::<3>().0).unwrap_or(f32::INFINITY);
        c + SUPPORT_STEP_PENALTY * (step - self.penalty_step_m).max(0.0) + out_of_reach(u, &self.reach)
    }
}

/// The penalty of a place TCP outside the box the arm reaches, pixels² per
/// metre outside.
fn out_of_reach(u: [f32; 3], reach: &[[f32; 2]; 2]) -> f32 {
    let outside = |v: f32, [lo, hi]: [f32; 2]| (lo - v).max(0.0) + (v - hi).max(0.0);
    SUPPORT_STEP_PENALTY * (outside(u[0], reach[0]) + outside(u[1], reach[1]))
}

impl d3fields_mppi::BatchCost for PlaceCost<'_> {
    /// `states` are the keypoints the dynamics already moved: the support
    /// step is read under them, not moved again.
    fn running(&self, states: &[f32], actions: &[f32], _t: usize, out: &mut [f32]) {
        let n = self.state_dim;
        for ((o, s), d) in out.iter_mut().zip(states.chunks_exact(n)).zip(actions.chunks_exact(3)) {
            let u = [self.u0[0] + d[0], self.u0[1] + d[1], self.u0[2] + d[2]];
            let (_, step) = self.rigid.support_under(s);
            *o = self.of(s, step, u);
        }
    }
}

/// The place action that best maps the keypoints onto their goal points in
/// the top view (a 2D rigid fit about the grasp), if at least 3 keypoints
/// have one.
fn rigid_guess(points: &[[f32; 3]], targets: &[Option<[f32; 2]>], grasp_xy: [f32; 2]) -> Option<[f32; 3]> {
    let pairs: Vec<([f64; 2], [f64; 2])> = points
        .iter()
        .zip(targets)
        .filter_map(|(p, t)| t.map(|t| ([p[0] as f64, p[1] as f64], [t[0] as f64, t[1] as f64])))
        .collect();
    if pairs.len() < 3 {
        return None;
    }
    let n = pairs.len() as f64;
    let (mut mp, mut mq) = ([0.0f64; 2], [0.0f64; 2]);
    for (p, q) in &pairs {
        for a in 0..2 {
            mp[a] += p[a] / n;
            mq[a] += q[a] / n;
        }
    }
    let (mut sc, mut ss) = (0.0, 0.0);
    for (p, q) in &pairs {
        let (a, b) = ([p[0] - mp[0], p[1] - mp[1]], [q[0] - mq[0], q[1] - mq[1]]);
        sc += a[0] * b[0] + a[1] * b[1];
        ss += a[0] * b[1] - a[1] * b[0];
    }
    let psi = ss.atan2(sc);
    // The grasp point moves with the object: g' = R(ψ)(g − p̄) + q̄.
    let (s, c) = psi.sin_cos();
    let (gx, gy) = (grasp_xy[0] as f64 - mp[0], grasp_xy[1] as f64 - mp[1]);
    Some([(c * gx - s * gy + mq[0]) as f32, (s * gx + c * gy + mq[1]) as f32, psi as f32])
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a panic is a failed test

    use d3fields_core::goal_cost::GoalTerm;
    use d3fields_mppi::BatchCost;

    use super::super::goal::reference_camera;
    use super::*;

    #[test]
    fn the_sampled_place_cost_reads_the_support_under_the_moved_keypoints() {
        // The table, with a 2 cm pad over x ∈ [0, 0.05) m.
        let (cols, rows) = (40, 40);
        let support = SupportMap {
            origin_xy_m: [-0.2, -0.2],
            cell_m: 0.01,
            cols,
            rows,
            heights_m: (0..cols * rows).map(|i| if (20..25).contains(&(i % cols)) { 0.02 } else { 0.0 }).collect(),
        };
        let state = [
            -0.07, 0.0, 0.02, -0.05, 0.02, 0.03, -0.03, 0.0, 0.02, -0.05, -0.02, 0.01, //
            0.1, 0.1, 0.02, 0.12, 0.1, 0.02,
        ];
        let rigid = Rigid { range: 0..4, grasp_xy: [-0.05, 0.0], support_now_m: 0.006, support: &support };
        let term = GoalTerm {
            camera: reference_camera().unwrap(),
            keypoint_indices: (0..6).collect(),
            goal_px: (0..6).map(|k| [300.0 + 10.0 * k as f32, 240.0]).collect(),
            weights: vec![1.0 / 6.0; 6],
        };
        let goal = GoalCost::new(6, vec![term]).unwrap();
        let cost = PlaceCost {
            goal: &goal,
            rigid: &rigid,
            u0: [-0.05, 0.0, 0.0],
            state_dim: state.len(),
            penalty_step_m: 0.012,
            reach: [[-0.3, 0.1], [-0.26, 0.26]],
        };
        // Stay, onto the pad, across its edge, turned, and out of reach.
        let actions: Vec<f32> =
            [[0.0, 0.0, 0.0], [0.075, 0.0, 0.0], [0.05, 0.01, 0.5], [0.06, 0.0, 1.0], [0.3, 0.35, 0.0]].concat();
        let mut states = vec![0.0f32; 5 * state.len()];
        for (next, d) in states.chunks_exact_mut(state.len()).zip(actions.chunks_exact(3)) {
            rigid.apply(&state, [-0.05 + d[0], d[1], d[2]], next);
        }
        let mut out = [0.0f32; 5];
        cost.running(&states, &actions, 0, &mut out);
        // Each sample afresh: moved from the start, its step as `apply` gives it.
        let mut penalised = 0;
        for (b, d) in actions.chunks_exact(3).enumerate() {
            let u = [-0.05 + d[0], d[1], d[2]];
            let mut next = vec![0.0f32; state.len()];
            let (_, step) = rigid.apply(&state, u, &mut next);
            let c = goal.cost(next.as_chunks::<3>().0).unwrap();
            let expected = c + SUPPORT_STEP_PENALTY * (step - 0.012).max(0.0) + out_of_reach(u, &cost.reach);
            assert_eq!(out[b], expected, "sample {b}");
            penalised += usize::from(expected > c + 1.0);
        }
        assert_eq!(penalised, 2, "the pad and the out-of-reach place are penalised");
    }

    #[test]
    fn a_placement_predicts_the_rigid_turn_about_the_grasp_and_the_lift() {
        // Object 0: four keypoints around the grasp (0.1, 0); object 1: two
        // keypoints elsewhere that must stay.
        let state = [
            0.12, 0.0, 0.02, 0.1, 0.03, 0.04, 0.08, 0.0, 0.02, 0.1, -0.03, 0.0, //
            -0.2, 0.1, 0.05, -0.2, 0.15, 0.05,
        ];
        let placement = Placement {
            action: [-0.1, 0.2, std::f32::consts::FRAC_PI_2],
            tcp_z_m: 0.0,
            predicted_cost: 0.0,
            grasp_xy: [0.1, 0.0],
            lift_m: 0.05,
        };
        let next = placement.predict(&state, 0..4);
        // A quarter turn maps (dx, dy) about the grasp to (−dy, dx), then to
        // the place position; every height rises by the lift.
        let expected = [
            -0.1, 0.22, 0.07, -0.13, 0.2, 0.09, -0.1, 0.18, 0.07, -0.07, 0.2, 0.05, //
            -0.2, 0.1, 0.05, -0.2, 0.15, 0.05,
        ];
        for (k, (a, e)) in next.iter().zip(&expected).enumerate() {
            assert!((a - e).abs() < 1e-6, "coordinate {k}: {a} vs {e}");
        }
    }
}
