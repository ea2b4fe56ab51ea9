//! Choosing one push: proposals from the goal, then MPPI through a dynamics
//! model (the learned keypoint dynamics or the simulator itself).
//!
//! The state is the concatenated keypoints `s ∈ ℝ^{N×3}` (world, metres), the
//! action one push `u = [sx, sy, ex, ey]` on the table plane. The cost of a
//! push is
//!
//! ```text
//! J(u) = c_goal(f(s, u))                                  (Eq. 8, pixels², mean over keypoints)
//!      + w_clear · Σ_i max(0, r_clear − sd_i(sx, sy))² / r_clear²   (start not on an object)
//!      + w_len · max(0, ‖e − s‖ − L_max)² / L_max²                     (push length)
//! ```
//!
//! (+ `w` per earlier push within 1.5 cm that moved nothing), where `sd_i` is
//! the signed distance to the convex hull of object `i`'s keypoints on the
//! table, and `w_clear = w_len = w = penalty · c_goal(s)`, so the penalties are on the
//! scale of the current goal cost. Proposals: for each constrained object, the
//! 2D rigid fit of its keypoints onto their goal points gives a translation
//! `t`; pushes along `t`'s direction rotated by `{0, ±30°, ±60°}`, at lateral
//! offsets `{0, ±0.4, ±0.8}` of the object's half width, starting
//! `r_clear` behind the object and travelling `{½, 1} · ‖t‖` past first
//! contact. All proposals are rolled out; the best seeds the MPPI nominal
//! (horizon one push, temperature `λ = λ_rel · J_best`), and the best of the
//! proposals and the MPPI result is returned.

use std::time::Instant;

use d3fields_core::goal_cost::GoalCost;
use d3fields_core::goal_region::GoalRegion;
use d3fields_mppi::{BatchCost, BatchDynamics, Bounds, Covariance, Mppi, MppiParams, PlannerRng};
use rand::SeedableRng;

use super::avoidance::Avoidance;
use super::hull::{convex_hull, signed_distance};
use super::object_count::object_count;
use super::planar_fit::PlanarFit;
use crate::error::{Error, Result};

/// Half width of the band a pusher of radius 1 cm sweeps, with 1 cm for the
/// keypoints' spacing, metres.
const PUSHER_BAND_M: f32 = 0.02;

/// Settings of the push planner.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerParams {
    /// MPPI samples K per iteration.
    pub samples: usize,
    /// MPPI iterations per push.
    pub iterations: usize,
    /// Exploration noise σ of each push coordinate, metres.
    pub sigma_m: f32,
    /// Temperature relative to the best proposal's cost.
    pub lambda_rel: f32,
    /// The longest push `L_max`, metres.
    pub max_push_m: f32,
    /// The start's clearance `r_clear` from every keypoint, metres: from the
    /// pusher's centre, or for a paddle from its face's centre line.
    pub clearance_m: f32,
    /// The pusher's radius (a rod's, or half a paddle's thickness), for
    /// checking that a plan touches an object (`contact.rs`), metres.
    pub pusher_radius_m: f32,
    /// Half the length of a paddle's centre line, held across the push
    /// (`w/2 − r` for a paddle `w` wide and `2r` thick), metres; 0 (the
    /// default) for a round rod.
    pub pusher_half_width_m: f32,
    /// Penalty weight relative to the current cost.
    pub penalty: f32,
    /// Reachable push area `[[x_min, x_max], [y_min, y_max]]`, metres.
    pub push_area_m: [[f32; 2]; 2],
    /// Directions (degrees from the rigid fit's translation) of the proposals.
    pub proposal_angles_deg: Vec<f32>,
    /// Lateral offsets of the proposals, fractions of the half width.
    pub proposal_offsets: Vec<f32>,
    /// Travel past contact of the proposals, fractions of `‖t‖`.
    pub proposal_travel: Vec<f32>,
    /// Rows per batched dynamics call.
    pub chunk_size: usize,
    /// Seed of the MPPI noise.
    pub seed: u64,
}

impl Default for PlannerParams {
    fn default() -> Self {
        Self {
            samples: 128,
            iterations: 2,
            sigma_m: 0.015,
            lambda_rel: 0.05,
            max_push_m: 0.2,
            clearance_m: 0.025,
            pusher_radius_m: sim_rapier::GEN3_PUSHER_RADIUS_M as f32,
            pusher_half_width_m: 0.0,
            penalty: 4.0,
            push_area_m: [[-0.4, 0.16], [-0.32, 0.32]],
            proposal_angles_deg: vec![0.0, -30.0, 30.0, -60.0, 60.0],
            proposal_offsets: vec![0.0, -0.4, 0.4, -0.8, 0.8],
            proposal_travel: vec![0.5, 1.0],
            chunk_size: 16,
            seed: 0,
        }
    }
}

impl PlannerParams {
    /// Settings for the simulator oracle, whose every rollout is a full
    /// simulated push (~0.2 s): 8 samples, one iteration, 9 translation
    /// proposals, one rollout per task.
    ///
    /// ```
    /// let p = d3fields::rearrange::PlannerParams::default().for_simulator();
    /// assert_eq!((p.samples, p.chunk_size), (8, 1));
    /// ```
    pub fn for_simulator(self) -> Self {
        Self {
            samples: 8,
            iterations: 1,
            proposal_angles_deg: vec![0.0, -30.0, 30.0],
            proposal_offsets: vec![0.0, -0.5, 0.5],
            proposal_travel: vec![1.0],
            chunk_size: 1,
            ..self
        }
    }
}

/// A cost of a keypoint set that a plan minimises: the goal image's Eq. 8
/// ([`GoalCost`]) or a goal region ([`GoalRegion`]), pixels².
pub trait KeypointCost: Sync {
    /// The keypoint count the cost is defined for (`None`: any).
    fn n_keypoints(&self) -> Option<usize>;
    /// The cost of `keypoints_in_world`.
    fn cost(&self, keypoints_in_world: &[[f32; 3]]) -> Result<f32>;
}

impl KeypointCost for GoalCost {
    fn n_keypoints(&self) -> Option<usize> {
        Some(GoalCost::n_keypoints(self))
    }
    fn cost(&self, keypoints_in_world: &[[f32; 3]]) -> Result<f32> {
        Ok(GoalCost::cost(self, keypoints_in_world)?)
    }
}

impl KeypointCost for GoalRegion {
    fn n_keypoints(&self) -> Option<usize> {
        None
    }
    fn cost(&self, keypoints_in_world: &[[f32; 3]]) -> Result<f32> {
        Ok(GoalRegion::cost(self, keypoints_in_world)?)
    }
}

/// The push cost `J` above as a batched cost over one-push rollouts.
#[derive(Clone)]
pub struct PushCost<'a> {
    goal: &'a dyn KeypointCost,
    state_len: usize,
    hulls: Vec<Vec<[f32; 2]>>,
    avoid: &'a Avoidance,
    weight: f32,
    clearance_m: f32,
    half_width_m: f32,
    max_push_m: f32,
}

impl<'a> PushCost<'a> {
    /// The cost of pushes applied to `keypoints` (`N × 3`, world; keypoint `j`
    /// on object `instance_of[j]`), with penalties weighted
    /// `penalty · c_goal(keypoints)`. The start's clearance is measured to the
    /// convex hull of each object's keypoints on the table plane; pushes
    /// that are tabu in `avoid`, or start or end where the arm is presumed
    /// not to reach ([`Avoidance`]), are penalised too.
    pub fn new(
        goal: &'a dyn KeypointCost,
        keypoints: &[f32],
        instance_of: &[usize],
        avoid: &'a Avoidance,
        params: &PlannerParams,
    ) -> Result<Self> {
        let (rows, rest) = keypoints.as_chunks::<3>();
        if !rest.is_empty()
            || rows.is_empty()
            || goal.n_keypoints().is_some_and(|n| n != rows.len())
            || instance_of.len() != rows.len()
        {
            return Err(Error::InvalidArgument {
                argument: "keypoints",
                reason: format!(
                    "{} values and {} instance ids for a goal over {:?} keypoints × 3",
                    keypoints.len(),
                    instance_of.len(),
                    goal.n_keypoints()
                ),
            });
        }
        let current = goal.cost(rows)?;
        let objects = object_count(instance_of);
        let hulls = (0..objects)
            .map(|o| {
                convex_hull(rows.iter().zip(instance_of).filter(|(_, i)| **i == o).map(|(p, _)| [p[0], p[1]]).collect())
            })
            .collect();
        Ok(Self {
            goal,
            state_len: keypoints.len(),
            hulls,
            avoid,
            weight: params.penalty * current.max(1.0),
            clearance_m: params.clearance_m,
            half_width_m: params.pusher_half_width_m,
            max_push_m: params.max_push_m,
        })
    }

    /// The penalty terms of push `u = [sx, sy, ex, ey]`.
    pub fn penalty(&self, u: &[f32]) -> f32 {
        let r = self.clearance_m;
        let clear: f32 = self
            .hulls
            .iter()
            .map(|h| {
                let d = self.start_distance(h, u);
                if d < r { ((r - d) / r).powi(2) } else { 0.0 }
            })
            .sum();
        let len = (u[2] - u[0]).hypot(u[3] - u[1]);
        let over = ((len - self.max_push_m).max(0.0) / self.max_push_m).powi(2);
        let tabu = self.avoid.tabu_hits(u) as f32;
        let unreachable = self.avoid.unreachable_ends(u) as f32;
        self.weight * (clear + over + tabu + unreachable)
    }
}

impl PushCost<'_> {
    /// The distance from the pusher at the start of `u` to `hull`: from its
    /// centre for a rod; for a paddle, the least over points at most 1 cm
    /// apart along its centre line, across the push.
    fn start_distance(&self, hull: &[[f32; 2]], u: &[f32]) -> f32 {
        let h = self.half_width_m;
        if h <= 0.0 {
            return signed_distance(hull, [u[0], u[1]]);
        }
        let (dx, dy) = (u[2] - u[0], u[3] - u[1]);
        let len = dx.hypot(dy);
        let across = if len > 1e-9 { [-dy / len, dx / len] } else { [0.0, 1.0] };
        let pieces = (2.0 * h / 0.01).ceil().max(1.0) as usize;
        (0..=pieces)
            .map(|k| {
                let t = -h + 2.0 * h * k as f32 / pieces as f32;
                signed_distance(hull, [u[0] + t * across[0], u[1] + t * across[1]])
            })
            .fold(f32::INFINITY, f32::min)
    }
}

impl BatchCost for PushCost<'_> {
    fn running(&self, states: &[f32], actions: &[f32], _t: usize, out: &mut [f32]) {
        for ((x, u), o) in states.chunks_exact(self.state_len).zip(actions.chunks_exact(4)).zip(out.iter_mut()) {
            let (rows, _) = x.as_chunks::<3>();
            // A failed evaluation (non-finite keypoints) makes the sample worthless.
            *o = self.goal.cost(rows).map_or(f32::INFINITY, |c| c + self.penalty(u));
        }
    }
}

/// A borrowed model as [`BatchDynamics`], so one model serves many plans.
#[derive(Debug, Clone, Copy)]
pub struct Borrowed<'a, D>(pub &'a D);

impl<D: BatchDynamics> BatchDynamics for Borrowed<'_, D> {
    type Workspace = D::Workspace;
    fn state_dim(&self) -> usize {
        self.0.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.0.action_dim()
    }
    fn workspace(&self, max_batch: usize) -> D::Workspace {
        self.0.workspace(max_batch)
    }
    fn step(
        &self,
        ws: &mut D::Workspace,
        states: &[f32],
        actions: &[f32],
        t: usize,
        rng: &mut PlannerRng,
        next: &mut [f32],
    ) {
        self.0.step(ws, states, actions, t, rng, next)
    }
}

/// One planned push.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedPush {
    /// `[sx, sy, ex, ey]`, world, metres.
    pub push: [f32; 4],
    /// The model's predicted cost `J` after it.
    pub predicted_cost: f32,
    /// The goal cost before it.
    pub current_cost: f32,
    /// Every push the planner rolled out (proposals, then MPPI's last samples).
    pub considered: Vec<[f32; 4]>,
    /// Wall-clock planning time, seconds.
    pub planning_s: f64,
}

/// Proposal pushes for the objects whose keypoints (`keypoints`, `N × 3`;
/// `instance_of[j]` = object of keypoint `j`) have goal points `targets_xy`.
pub fn proposals(
    keypoints: &[f32],
    instance_of: &[usize],
    targets_xy: &[Option<[f32; 2]>],
    params: &PlannerParams,
) -> Vec<[f32; 4]> {
    let objects = object_count(instance_of);
    let mut out = Vec::new();
    for object in 0..objects {
        let pairs: Vec<([f32; 2], [f32; 2])> = (0..instance_of.len())
            .filter(|&j| instance_of[j] == object)
            .filter_map(|j| targets_xy[j].map(|g| ([keypoints[3 * j], keypoints[3 * j + 1]], g)))
            .collect();
        let Some(fit) = PlanarFit::new(&pairs) else {
            continue;
        };
        let (c, t, rotation) = (fit.from, fit.translation(), fit.rotation);
        let dist = t[0].hypot(t[1]);
        // Translation pushes: along t, rotated and offset sideways (which also turns).
        if dist > 0.005 {
            let base = t[1].atan2(t[0]);
            for &angle in &params.proposal_angles_deg {
                let theta = base + angle.to_radians();
                let (dir, perp) = ([theta.cos(), theta.sin()], [-theta.sin(), theta.cos()]);
                let (mut along_min, mut lat_lo, mut lat_hi) = (f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY);
                for (p, _) in &pairs {
                    let q = [p[0] - c[0], p[1] - c[1]];
                    along_min = along_min.min(q[0] * dir[0] + q[1] * dir[1]);
                    let lat = q[0] * perp[0] + q[1] * perp[1];
                    lat_lo = lat_lo.min(lat);
                    lat_hi = lat_hi.max(lat);
                }
                let (mid, half) = ((lat_lo + lat_hi) / 2.0, (lat_hi - lat_lo) / 2.0);
                for &offset in &params.proposal_offsets {
                    let b = mid + offset * half;
                    let back = along_min - params.clearance_m - 0.01;
                    let start = [c[0] + dir[0] * back + perp[0] * b, c[1] + dir[1] * back + perp[1] * b];
                    // The first keypoint within the pusher's band at offset `b`.
                    let contact = pairs
                        .iter()
                        .map(|(p, _)| [p[0] - c[0], p[1] - c[1]])
                        .filter(|q| (q[0] * perp[0] + q[1] * perp[1] - b).abs() < PUSHER_BAND_M)
                        .map(|q| q[0] * dir[0] + q[1] * dir[1])
                        .fold(f32::INFINITY, f32::min);
                    let contact = if contact.is_finite() { contact } else { along_min };
                    for &travel in &params.proposal_travel {
                        // The pusher meets the object after `contact − back`.
                        let len = ((contact - back) + travel * dist.max(0.02)).min(params.max_push_m);
                        let end = [start[0] + dir[0] * len, start[1] + dir[1] * len];
                        out.push(clamp_push([start[0], start[1], end[0], end[1]], params));
                    }
                }
            }
        }
        // Rotation pushes: at both ends of both principal axes, perpendicular
        // to the axis in the sense of the residual rotation.
        if rotation.abs() > 2f32.to_radians() {
            let axis = principal_angle(&pairs, c);
            for a in [axis, axis + std::f32::consts::FRAC_PI_2] {
                let e = [a.cos(), a.sin()];
                let (lo, hi) = pairs.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), (p, _)| {
                    let s = (p[0] - c[0]) * e[0] + (p[1] - c[1]) * e[1];
                    (lo.min(s), hi.max(s))
                });
                for lever in [0.8 * hi, 0.8 * lo] {
                    // Velocity of the point c + lever·e under rotation: sign·ẑ × (lever·e).
                    let sign = rotation.signum() * lever.signum();
                    let dir = [-e[1] * sign, e[0] * sign];
                    let at = [c[0] + e[0] * lever, c[1] + e[1] * lever];
                    // The object's extent behind `at` along −dir.
                    let behind = pairs
                        .iter()
                        .filter(|(p, _)| ((p[0] - at[0]) * e[0] + (p[1] - at[1]) * e[1]).abs() < PUSHER_BAND_M)
                        .map(|(p, _)| (p[0] - at[0]) * dir[0] + (p[1] - at[1]) * dir[1])
                        .fold(0.0f32, f32::min);
                    let back = behind - params.clearance_m - 0.01;
                    let start = [at[0] + dir[0] * back, at[1] + dir[1] * back];
                    for &travel in &params.proposal_travel {
                        let arc = (rotation.abs() * lever.abs() * travel).max(0.01);
                        let len = (-back + arc).min(params.max_push_m);
                        out.push(clamp_push(
                            [start[0], start[1], start[0] + dir[0] * len, start[1] + dir[1] * len],
                            params,
                        ));
                    }
                }
            }
        }
    }
    out
}

/// The angle of the first principal axis of the points around `c`.
fn principal_angle(pairs: &[([f32; 2], [f32; 2])], c: [f32; 2]) -> f32 {
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for (p, _) in pairs {
        let (x, y) = (p[0] - c[0], p[1] - c[1]);
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
    }
    0.5 * (2.0 * sxy).atan2(sxx - syy) + std::f32::consts::FRAC_PI_2
}

/// Proposal pushes that sweep debris into a goal region (centre
/// `centre_xy`, radius `radius_m`, on the table): from up to
/// `anchors` keypoints outside the region, spread by farthest-point
/// sampling, pushes toward the centre at lateral offsets `{0, ±b}` with
/// `b = max(PUSHER_BAND_M, r_p) + h/2` for a rod of radius `r_p =
/// pusher_radius_m` (a paddle: its half thickness, with `h` =
/// [`PlannerParams::pusher_half_width_m`]), starting `r_clear` behind the
/// keypoint and ending with the pusher's centre at the region's centre,
/// `r_p` short of it (so the pieces in front of it stop at the centre) or
/// `½ · radius` short.
pub fn debris_proposals(
    keypoints: &[f32],
    centre_xy: [f32; 2],
    radius_m: f32,
    pusher_radius_m: f32,
    anchors: usize,
    params: &PlannerParams,
) -> Vec<[f32; 4]> {
    let (rows, _) = keypoints.as_chunks::<3>();
    let far = |q: &[f32; 2]| (q[0] - centre_xy[0]).hypot(q[1] - centre_xy[1]);
    let outside: Vec<[f32; 2]> = rows.iter().map(|p| [p[0], p[1]]).filter(|q| far(q) > radius_m).collect();
    // Farthest-point sampling, from the keypoint farthest from the centre.
    let mut chosen: Vec<[f32; 2]> = Vec::new();
    let mut gap: Vec<f32> = vec![f32::INFINITY; outside.len()];
    let mut next = outside.iter().enumerate().max_by(|a, b| far(a.1).total_cmp(&far(b.1))).map(|(i, _)| i);
    while let Some(i) = next {
        if chosen.len() >= anchors {
            break;
        }
        let a = outside[i];
        chosen.push(a);
        for (g, q) in gap.iter_mut().zip(&outside) {
            *g = g.min((q[0] - a[0]).hypot(q[1] - a[1]));
        }
        next = gap.iter().enumerate().filter(|(_, g)| **g > 0.01).max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, _)| i);
    }
    let mut out = Vec::new();
    for a in chosen {
        let (dx, dy) = (centre_xy[0] - a[0], centre_xy[1] - a[1]);
        let d = dx.hypot(dy).max(1e-6);
        let (dir, perp) = ([dx / d, dy / d], [-dy / d, dx / d]);
        let band = PUSHER_BAND_M.max(pusher_radius_m) + 0.5 * params.pusher_half_width_m;
        for offset in [0.0, -band, band] {
            let back = params.clearance_m;
            let start = [a[0] - dir[0] * back + perp[0] * offset, a[1] - dir[1] * back + perp[1] * offset];
            for short in [0.0, pusher_radius_m, 0.5 * radius_m] {
                let len = (back + d - short).clamp(0.02, params.max_push_m);
                out.push(clamp_push([start[0], start[1], start[0] + dir[0] * len, start[1] + dir[1] * len], params));
            }
        }
    }
    out
}

fn clamp_push(u: [f32; 4], params: &PlannerParams) -> [f32; 4] {
    let [[x0, x1], [y0, y1]] = params.push_area_m;
    [u[0].clamp(x0, x1), u[1].clamp(y0, y1), u[2].clamp(x0, x1), u[3].clamp(y0, y1)]
}

/// Rolls `pushes` out from `keypoints` with `dynamics` and returns `J` of each.
pub fn evaluate<D: BatchDynamics>(
    dynamics: &D,
    cost: &PushCost<'_>,
    keypoints: &[f32],
    pushes: &[[f32; 4]],
    chunk_size: usize,
) -> Vec<f32> {
    use rayon::prelude::*;
    let nx = keypoints.len();
    pushes
        .par_chunks(chunk_size.max(1))
        .flat_map_iter(|chunk| {
            let mut ws = dynamics.workspace(chunk.len());
            let states: Vec<f32> = keypoints.iter().copied().cycle().take(nx * chunk.len()).collect();
            let actions: Vec<f32> = chunk.iter().flatten().copied().collect();
            let mut next = vec![0.0; states.len()];
            let mut rng = PlannerRng::seed_from_u64(0);
            dynamics.step(&mut ws, &states, &actions, 0, &mut rng, &mut next);
            let mut out = vec![0.0; chunk.len()];
            cost.running(&next, &actions, 0, &mut out);
            out
        })
        .collect()
}

/// Plans one push from `keypoints` (`N × 3`; keypoint `j` on object
/// `instance_of[j]`, whose hull the push must start clear of) toward `goal`,
/// starting from `proposals` ([`proposals`] or [`debris_proposals`]).
///
/// `avoid` lists pushes that were executed and moved nothing, so the model
/// was wrong about them, and places the arm failed to reach; pushes near
/// them are penalised.
pub fn plan_push<D: BatchDynamics>(
    dynamics: &D,
    goal: &dyn KeypointCost,
    keypoints: &[f32],
    instance_of: &[usize],
    proposals: Vec<[f32; 4]>,
    avoid: &Avoidance,
    params: &PlannerParams,
) -> Result<PlannedPush> {
    let started = Instant::now();
    if dynamics.state_dim() != keypoints.len() || dynamics.action_dim() != 4 {
        return Err(Error::InvalidArgument {
            argument: "dynamics",
            reason: format!(
                "state/action dims {}/{} for {} keypoint values and 4-value pushes",
                dynamics.state_dim(),
                dynamics.action_dim(),
                keypoints.len()
            ),
        });
    }
    if instance_of.len() * 3 != keypoints.len() {
        return Err(Error::InvalidArgument { argument: "instance_of", reason: "need one entry per keypoint".into() });
    }
    let cost = PushCost::new(goal, keypoints, instance_of, avoid, params)?;
    let (rows, _) = keypoints.as_chunks::<3>();
    let current_cost = goal.cost(rows)?;
    let mut considered = proposals;
    if considered.is_empty() {
        return Err(Error::InvalidArgument {
            argument: "proposals",
            reason: "no push to start from (no object has goal points to push toward?)".into(),
        });
    }
    let costs = evaluate(dynamics, &cost, keypoints, &considered, params.chunk_size);
    let (best, best_cost) = argmin(&costs);
    let mut chosen = (considered[best], best_cost);
    if params.samples > 0 && params.iterations > 0 {
        let [[x0, x1], [y0, y1]] = params.push_area_m;
        let mppi_params = MppiParams {
            samples: params.samples,
            horizon: 1,
            lambda: (params.lambda_rel * best_cost).max(1e-3),
            covariance: Covariance::Isotropic(params.sigma_m * params.sigma_m),
            bounds: Some(Bounds { lower: vec![x0, y0, x0, y0], upper: vec![x1, y1, x1, y1] }),
            iterations: params.iterations,
            sample_nominal: true,
            chunk_size: params.chunk_size,
            seed: params.seed,
            ..MppiParams::default()
        };
        let mut mppi = Mppi::new(Borrowed(dynamics), cost.clone(), mppi_params)?;
        mppi.set_nominal(&considered[best])?;
        let u: [f32; 4] = mppi
            .command(keypoints)?
            .try_into()
            .map_err(|_| Error::InvalidArgument { argument: "dynamics", reason: "action is not 4 values".into() })?;
        considered.extend(mppi.sampled_actions().as_chunks::<4>().0.iter().copied());
        let c = evaluate(dynamics, &cost, keypoints, &[u], 1)[0];
        if c < chosen.1 {
            chosen = (u, c);
        }
    }
    Ok(PlannedPush {
        push: chosen.0,
        predicted_cost: chosen.1,
        current_cost,
        considered,
        planning_s: started.elapsed().as_secs_f64(),
    })
}

fn argmin(v: &[f32]) -> (usize, f32) {
    v.iter().copied().enumerate().fold((0, f32::INFINITY), |(bi, bc), (i, c)| if c < bc { (i, c) } else { (bi, bc) })
}
