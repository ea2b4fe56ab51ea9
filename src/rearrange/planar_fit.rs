//! The 2D rigid fit of an object's keypoints onto their goal points on the
//! table plane, shared by the push proposals ([`super::planner`]) and the
//! cost floor ([`super::goal_floor`]).
//!
//! For pairs `(p_j, q_j)` (keypoint, goal point; `(x, y)`, metres) with
//! weights `w_j ≥ 0` and weighted centroids `c` and `g`, the weighted
//! least-squares rotation and translation taking the `p` onto the `q`
//! (minimising `Σ_j w_j |R(θ)(p_j − c) + g − q_j|²`) are
//!
//! ```text
//! θ = atan2(Σ_j w_j (p_j − c) × (q_j − g), Σ_j w_j (p_j − c) · (q_j − g)),   t = g − c
//! ```
//!
//! so that `p ↦ g + R(θ)(p − c)`.

/// An object's pairs of keypoint `(x, y)` and goal `(x, y)`, metres.
pub(super) type Pairs = [([f32; 2], [f32; 2])];

/// The least-squares planar rigid motion of a set of pairs (see the module
/// documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct PlanarFit {
    /// The keypoints' centroid `c`.
    pub(super) from: [f32; 2],
    /// The goal points' centroid `g`.
    pub(super) to: [f32; 2],
    /// The rotation `θ`, radians.
    pub(super) rotation: f32,
}

impl PlanarFit {
    /// The fit of `pairs`, every pair weighted alike; `None` for fewer than
    /// 3 pairs.
    pub(super) fn new(pairs: &Pairs) -> Option<Self> {
        Self::weighted(pairs.iter().map(|&(p, q)| (p, q, 1.0)))
    }

    /// The fit of `(p_j, q_j, w_j)`; `None` for fewer than 3 pairs of
    /// positive weight (non-finite or negative weights count as 0).
    pub(super) fn weighted(pairs: impl Iterator<Item = ([f32; 2], [f32; 2], f32)> + Clone) -> Option<Self> {
        let weight = |w: f32| if w.is_finite() && w > 0.0 { w } else { 0.0 };
        let (n, total) = pairs.clone().fold((0usize, 0.0f32), |(n, t), (_, _, w)| {
            let w = weight(w);
            (n + usize::from(w > 0.0), t + w)
        });
        if n < 3 {
            return None;
        }
        // Written so that unit weights give the unweighted sums' exact
        // rounding (`w · p / n` is `p / n` for `w = 1`): the planner's
        // proposals are the same as before weights existed.
        let (c, g) = pairs.clone().fold(([0.0f32; 2], [0.0f32; 2]), |(c, g), (p, q, w)| {
            let w = weight(w);
            ([c[0] + w * p[0] / total, c[1] + w * p[1] / total], [g[0] + w * q[0] / total, g[1] + w * q[1] / total])
        });
        let (cross, dot) = pairs.fold((0.0f32, 0.0f32), |(x, d), (p, q, w)| {
            let w = weight(w);
            let (a, b) = ([w * (p[0] - c[0]), w * (p[1] - c[1])], [q[0] - g[0], q[1] - g[1]]);
            (x + a[0] * b[1] - a[1] * b[0], d + a[0] * b[0] + a[1] * b[1])
        });
        Some(Self { from: c, to: g, rotation: cross.atan2(dot) })
    }

    /// The translation `t = g − c`.
    pub(super) fn translation(&self) -> [f32; 2] {
        [self.to[0] - self.from[0], self.to[1] - self.from[1]]
    }

    /// Where the motion takes the point `p`: `g + R(θ)(p − c)`.
    pub(super) fn apply(&self, p: [f32; 2]) -> [f32; 2] {
        let (s, co) = self.rotation.sin_cos();
        let d = [p[0] - self.from[0], p[1] - self.from[1]];
        [self.to[0] + co * d[0] - s * d[1], self.to[1] + s * d[0] + co * d[1]]
    }
}

/// An M-estimator's weighting of an object's goal matches by how well they
/// agree with its planar rigid motion: iteratively reweighted least squares
/// with Cauchy weights (`robust_weights` in this module has the formula).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustGoal {
    /// The Cauchy constant `c` (2.385: 95 % efficiency on Gaussian residuals).
    pub cauchy_c: f32,
    /// The residual scale's floor, metres: residuals below about this are
    /// never down-weighted (the instances' shape difference, a few mm).
    pub scale_floor_m: f32,
    /// Reweighting passes (0: Eq. 7's weights as they are).
    pub iterations: usize,
    /// After the weighting, move every match onto the object's weighted
    /// rigid fit, `q_j ← fit(p_j)`: the goal the planner aims at is then a
    /// pose of the object, not a set of points no pose reaches. A shared
    /// bias of the matches shrinks into the fit's translation and rotation
    /// instead of pulling each keypoint its own way.
    pub rigid_targets: bool,
}

impl Default for RobustGoal {
    /// `c = 2.385`, a 5 mm floor, 8 passes, the matches left where Eq. 7
    /// puts them.
    fn default() -> Self {
        Self { cauchy_c: 2.385, scale_floor_m: 0.005, iterations: 8, rigid_targets: false }
    }
}

/// Per pair, the factor an M-estimator of the planar rigid motion gives its
/// weight: iteratively reweighted least squares with Cauchy weights
///
/// ```text
/// r_j = |fit(p_j) − q_j|,   s = max(1.4826 · median_j r_j, scale_floor_m),
/// ρ_j = 1 / (1 + (r_j / (c·s))²)
/// ```
///
/// starting from the weighted fit of `pairs` (weights `w_j`) and refitting
/// with `w_j · ρ_j`. Pairs far from the motion most pairs agree on (a
/// keypoint matched to the mirror side of a symmetric object, say) end near
/// 0. `None` if the fit needs more pairs ([`PlanarFit::weighted`]).
pub(super) fn robust_weights(pairs: &[([f32; 2], [f32; 2], f32)], params: &RobustGoal) -> Option<Vec<f32>> {
    let mut rho = vec![1.0f32; pairs.len()];
    for _ in 0..params.iterations {
        let fit = PlanarFit::weighted(pairs.iter().zip(&rho).map(|(&(p, q, w), &r)| (p, q, w * r)))?;
        let residuals: Vec<f32> = pairs
            .iter()
            .map(|&(p, q, _)| {
                let m = fit.apply(p);
                (m[0] - q[0]).hypot(m[1] - q[1])
            })
            .collect();
        let mut sorted: Vec<f32> = residuals.iter().copied().filter(|r| r.is_finite()).collect();
        sorted.sort_by(f32::total_cmp);
        let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
        let scale = params.cauchy_c * (1.4826 * median).max(params.scale_floor_m);
        for (r, res) in rho.iter_mut().zip(&residuals) {
            *r = 1.0 / (1.0 + (res / scale).powi(2));
        }
    }
    Some(rho)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robust_weights_recover_a_motion_that_a_third_of_mirrored_pairs_bias() {
        // A 12 × 6 cm object turned 0.3 rad and moved; a third of its
        // keypoints matched to the mirror point across its long axis.
        let (theta, t) = (0.3f32, [0.08f32, -0.04f32]);
        let (s, c) = theta.sin_cos();
        let motion = |p: [f32; 2]| [c * p[0] - s * p[1] + t[0], s * p[0] + c * p[1] + t[1]];
        let points: Vec<[f32; 2]> =
            (0..30).map(|k| [-0.06 + 0.004 * k as f32, if k % 2 == 0 { 0.02 } else { -0.025 }]).collect();
        let pairs: Vec<([f32; 2], [f32; 2], f32)> = points
            .iter()
            .enumerate()
            .map(|(k, &p)| (p, motion(if k % 3 == 0 { [p[0], -p[1] - 0.01] } else { p }), 1.0))
            .collect();
        let error = |fit: &PlanarFit| {
            points
                .iter()
                .map(|&p| {
                    let (a, b) = (fit.apply(p), motion(p));
                    (a[0] - b[0]).hypot(a[1] - b[1])
                })
                .fold(0.0f32, f32::max)
        };
        let plain = PlanarFit::weighted(pairs.iter().copied()).unwrap();
        let rho = robust_weights(&pairs, &RobustGoal::default()).unwrap();
        let robust = PlanarFit::weighted(pairs.iter().zip(&rho).map(|(&(p, q, w), &r)| (p, q, w * r))).unwrap();
        assert!(error(&plain) > 0.004, "plain {}", error(&plain));
        assert!(error(&robust) < 0.001, "robust {} (plain {})", error(&robust), error(&plain));
        for (k, r) in rho.iter().enumerate() {
            let mirrored = k % 3 == 0 && (points[k][1] + points[k][1] + 0.01).abs() > 0.02;
            if mirrored {
                assert!(*r < 0.1, "pair {k}: {r}");
            } else if k % 3 != 0 {
                assert!(*r > 0.9, "pair {k}: {r}");
            }
        }
        // Too few pairs: no fit, no weights.
        assert!(robust_weights(&pairs[..2], &RobustGoal::default()).is_none());
    }

    #[test]
    fn the_fit_recovers_a_known_motion_and_needs_three_pairs() {
        let (theta, t) = (0.4f32, [0.1f32, -0.05f32]);
        let (s, c) = theta.sin_cos();
        let points = [[0.0f32, 0.0], [0.05, 0.0], [0.0, 0.03], [0.04, 0.04], [-0.02, 0.01]];
        let pairs: Vec<_> =
            points.iter().map(|p| (*p, [c * p[0] - s * p[1] + t[0], s * p[0] + c * p[1] + t[1]])).collect();
        let fit = PlanarFit::new(&pairs).unwrap();
        assert!((fit.rotation - theta).abs() < 1e-5);
        for (p, q) in &pairs {
            let m = fit.apply(*p);
            assert!((m[0] - q[0]).abs() < 1e-6 && (m[1] - q[1]).abs() < 1e-6);
        }
        assert!(PlanarFit::new(&pairs[..2]).is_none());
        // A pair moved far off, weighted 0, changes nothing; weighted 1 it
        // pulls the fit; three weighted pairs are needed.
        let mut off: Vec<_> = pairs.iter().map(|&(p, q)| (p, q, 1.0)).collect();
        off.push(([0.1, 0.1], [1.0, -1.0], 0.0));
        assert_eq!(PlanarFit::weighted(off.iter().copied()), Some(fit));
        off.last_mut().unwrap().2 = 1.0;
        assert!((PlanarFit::weighted(off.iter().copied()).unwrap().rotation - theta).abs() > 1e-2);
        let few = off.iter().enumerate().map(|(k, &(p, q, _))| (p, q, if k < 2 { 1.0 } else { f32::NAN }));
        assert!(PlanarFit::weighted(few).is_none());
    }
}
