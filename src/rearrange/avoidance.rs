//! What earlier attempts of an episode taught the planner to avoid: pushes
//! the model was wrong about (tabu) and places the arm could not reach.
//!
//! A push `u = [sx, sy, ex, ey]` is *tabu* when it lies within 1.5 cm, in
//! every coordinate, of a push that was executed and changed nothing.
//!
//! Where the arm cannot reach is learned from failures: once the IK finds no
//! solution for a waypoint over the table point `q`, a push whose start or
//! end `p` lies within `r` = [`UNREACHABLE_RADIUS_M`] of `q`, `‖p − q‖ < r`,
//! is penalised. No wider rule is assumed: the Gen3 fails both far from its
//! base (the outer edge of its reach) and close to it (the inner edge), so
//! "beyond on the same bearing" would be wrong for half the failures
//! (measured: a failure 22 cm from the base, extended outward, blocked the
//! pushes `push_multi` seed 18 needed). Before any failure nothing is
//! penalised, so the planner's choices are those of an episode that never
//! met the edge of the reach.

/// The radius `r` around a point the arm failed to reach, metres.
pub const UNREACHABLE_RADIUS_M: f32 = 0.03;

/// Pushes and places an episode's planner avoids (see the module docs).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Avoidance {
    /// Pushes that were executed and changed nothing.
    pub tabu: Vec<[f32; 4]>,
    /// Table-plane points under waypoints the arm failed to reach, metres.
    pub unreachable_xy: Vec<[f32; 2]>,
}

impl Avoidance {
    /// Nothing to avoid yet.
    ///
    /// ```
    /// use d3fields::rearrange::Avoidance;
    /// let mut a = Avoidance::new();
    /// assert!(!a.presumed_unreachable([0.2, 0.0]));
    /// a.unreachable_xy.push([0.2, 0.0]);
    /// assert!(a.presumed_unreachable([0.22, 0.01]) && !a.presumed_unreachable([0.2, 0.04]));
    /// assert_eq!(a.unreachable_ends(&[0.0, 0.0, 0.21, 0.0]), 1);
    /// ```
    pub fn new() -> Self {
        Self::default()
    }

    /// How many tabu pushes `u` is close to.
    pub fn tabu_hits(&self, u: &[f32]) -> usize {
        self.tabu.iter().filter(|t| t.iter().zip(u).all(|(a, b)| (a - b).abs() < 0.015)).count()
    }

    /// Whether the table point `p` is presumed out of the arm's reach.
    pub fn presumed_unreachable(&self, p: [f32; 2]) -> bool {
        self.unreachable_xy.iter().any(|q| (p[0] - q[0]).hypot(p[1] - q[1]) < UNREACHABLE_RADIUS_M)
    }

    /// How many of push `u`'s two ends are presumed unreachable.
    pub fn unreachable_ends(&self, u: &[f32]) -> usize {
        if self.unreachable_xy.is_empty() || u.len() < 4 {
            return 0;
        }
        [[u[0], u[1]], [u[2], u[3]]].into_iter().filter(|&p| self.presumed_unreachable(p)).count()
    }
}
