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

#[cfg(test)]
mod tests {
    use super::*;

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
