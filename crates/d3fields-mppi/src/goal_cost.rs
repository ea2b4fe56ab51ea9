//! The goal cost of the paper (Eq. 8, [`d3fields_core::goal_cost::GoalCost`])
//! as the planner's [`BatchCost`] over keypoint states.
//!
//! The planner's state is a keypoint set of `n` points flattened to `3n`
//! values (as [`crate::PushDynamics`] rolls them out). [`GoalBatchCost`]
//! charges, per sampled trajectory,
//!
//! ```text
//! Σ_t running_weight · c(x_{t+1})  +  terminal_weight · c(x_T)
//! ```
//!
//! where `c` is the reference-camera goal cost (pixels²). With the defaults
//! (`running_weight = 0`, `terminal_weight = 1`) only where the pushes end
//! counts. A state whose cost cannot be evaluated (a wrong length) costs
//! `+∞`, which gives its sample weight zero.

use d3fields_core::goal_cost::GoalCost;

use crate::dynamics::BatchCost;
use crate::error::{Error, Result};

/// [`GoalCost`] as a [`BatchCost`] on flattened keypoint states.
#[derive(Clone, Debug, PartialEq)]
pub struct GoalBatchCost {
    cost: GoalCost,
    running_weight: f32,
    terminal_weight: f32,
}

impl GoalBatchCost {
    /// Wraps `cost` with the weights of the running (every step) and terminal
    /// (last state) terms; both must be finite and non-negative.
    ///
    /// ```
    /// use d3fields_core::goal_cost::{GoalCost, GoalTerm};
    /// use d3fields_core::{Camera, Intrinsics};
    /// use d3fields_mppi::{BatchCost, GoalBatchCost};
    /// let cam = Camera::new(Intrinsics::new(100.0, 100.0, 50.0, 50.0, 100, 100)?, nalgebra::Matrix4::identity())?;
    /// let term = GoalTerm { camera: cam, keypoint_indices: vec![0], goal_px: vec![[50.0, 50.0]], weights: vec![1.0] };
    /// let cost = GoalBatchCost::new(GoalCost::new(1, vec![term])?, 0.0, 1.0)?;
    /// let mut out = [0.0; 2];
    /// cost.terminal(&[0.0, 0.0, 1.0, 0.1, 0.0, 1.0], &mut out); // on the goal; 10 px off
    /// assert_eq!(out[0], 0.0);
    /// assert!((out[1] - 100.0).abs() < 1e-3);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn new(cost: GoalCost, running_weight: f32, terminal_weight: f32) -> Result<Self> {
        for (name, w) in [("running_weight", running_weight), ("terminal_weight", terminal_weight)] {
            if !(w >= 0.0) || !w.is_finite() {
                return Err(Error::InvalidParameter {
                    name,
                    reason: format!("must be finite and non-negative, got {w}"),
                });
            }
        }
        Ok(Self { cost, running_weight, terminal_weight })
    }

    /// The wrapped goal cost.
    pub fn goal_cost(&self) -> &GoalCost {
        &self.cost
    }
    /// The weight of the running term.
    pub fn running_weight(&self) -> f32 {
        self.running_weight
    }
    /// The weight of the terminal term.
    pub fn terminal_weight(&self) -> f32 {
        self.terminal_weight
    }
    /// The state dimension `3n` it expects.
    pub fn state_dim(&self) -> usize {
        3 * self.cost.n_keypoints()
    }

    /// `out[b] = weight · c(states[b])` (one set after another, on the
    /// calling thread: the planner already runs chunks in parallel).
    fn weighted(&self, weight: f32, states: &[f32], out: &mut [f32]) {
        if weight == 0.0 {
            out.fill(0.0);
            return;
        }
        let nx = self.state_dim().max(1);
        for (o, x) in out.iter_mut().zip(states.chunks(nx)) {
            *o = match self.cost.cost(x.as_chunks::<3>().0) {
                Ok(c) if x.len() == nx => weight * c,
                _ => f32::INFINITY,
            };
        }
    }
}

impl BatchCost for GoalBatchCost {
    fn running(&self, states: &[f32], _actions: &[f32], _t: usize, out: &mut [f32]) {
        self.weighted(self.running_weight, states, out);
    }
    fn terminal(&self, states: &[f32], out: &mut [f32]) {
        self.weighted(self.terminal_weight, states, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use d3fields_core::goal_cost::GoalTerm;
    use d3fields_core::{Camera, Intrinsics};
    use nalgebra::Matrix4;

    fn goal(n: usize) -> GoalCost {
        let cam = Camera::new(
            Intrinsics::new(200.0, 150.0, 64.0, 48.0, 128, 96).unwrap(),
            Matrix4::new_translation(&nalgebra::Vector3::new(0.0, 0.0, 1.0)),
        )
        .unwrap();
        let term = GoalTerm {
            camera: cam,
            keypoint_indices: (0..n).collect(),
            goal_px: (0..n).map(|i| [60.0 + i as f32, 40.0 - 2.0 * i as f32]).collect(),
            weights: (0..n).map(|i| 0.5 + i as f32).collect(),
        };
        GoalCost::new(n, vec![term]).unwrap()
    }

    #[test]
    fn weights_the_goal_cost_of_each_set() {
        let g = goal(3);
        let c = GoalBatchCost::new(g.clone(), 0.25, 2.0).unwrap();
        let states: Vec<f32> = (0..2 * 9).map(|i| 0.01 * i as f32 - 0.05).collect();
        let (mut run, mut term) = ([0.0; 2], [0.0; 2]);
        c.running(&states, &[0.0; 8], 0, &mut run);
        c.terminal(&states, &mut term);
        for b in 0..2 {
            let set = states[b * 9..(b + 1) * 9].as_chunks::<3>().0;
            let expected = g.cost(set).unwrap();
            assert!(expected > 0.0);
            assert_eq!(run[b], 0.25 * expected);
            assert_eq!(term[b], 2.0 * expected);
        }
    }

    #[test]
    fn zero_weight_is_zero_and_bad_weights_are_rejected() {
        let c = GoalBatchCost::new(goal(2), 0.0, 1.0).unwrap();
        let mut out = [7.0; 1];
        c.running(&[f32::NAN; 6], &[0.0; 4], 0, &mut out);
        assert_eq!(out, [0.0]);
        assert_eq!(c.state_dim(), 6);
        for (r, t) in [(-1.0, 1.0), (0.0, f32::NAN), (f32::INFINITY, 0.0)] {
            assert!(matches!(GoalBatchCost::new(goal(2), r, t), Err(Error::InvalidParameter { .. })));
        }
    }

    #[test]
    fn a_short_state_costs_infinity() {
        let c = GoalBatchCost::new(goal(2), 1.0, 1.0).unwrap();
        let mut out = [0.0; 2];
        // Two rows of 6 expected, 9 values given: the second row is short.
        c.terminal(&[0.0; 9], &mut out);
        assert!(out[0].is_finite());
        assert_eq!(out[1], f32::INFINITY);
    }

    #[test]
    fn mppi_with_the_goal_cost_moves_keypoints_to_the_goal() {
        use crate::dynamics::FnDynamics;
        use crate::mppi::{Bounds, Mppi, MppiParams};
        use crate::noise::Covariance;
        // A push translates every keypoint by (end − start); the goal is the
        // keypoints' projection after a shift of (+3 cm, −2 cm).
        let n = 3;
        let start: Vec<f32> = (0..n).flat_map(|i| [0.01 * i as f32, 0.02, 0.0]).collect();
        let cam = Camera::new(
            Intrinsics::new(200.0, 200.0, 64.0, 48.0, 128, 96).unwrap(),
            Matrix4::new_translation(&nalgebra::Vector3::new(0.0, 0.0, 1.0)),
        )
        .unwrap();
        let goal_px = start
            .as_chunks::<3>()
            .0
            .iter()
            .map(|p| {
                let (u, v, _) =
                    cam.project(nalgebra::Point3::new((p[0] + 0.03) as f64, (p[1] - 0.02) as f64, p[2] as f64));
                [u as f32, v as f32]
            })
            .collect();
        let term = GoalTerm { camera: cam, keypoint_indices: (0..n).collect(), goal_px, weights: vec![1.0; n] };
        let cost = GoalBatchCost::new(GoalCost::new(n, vec![term]).unwrap(), 0.0, 1.0).unwrap();
        let f = FnDynamics::new(3 * n, 4, |x: &[f32], u: &[f32], next: &mut [f32]| {
            for (p, q) in x.chunks_exact(3).zip(next.chunks_exact_mut(3)) {
                q.copy_from_slice(&[p[0] + u[2] - u[0], p[1] + u[3] - u[1], p[2]]);
            }
        });
        let params = MppiParams {
            samples: 256,
            horizon: 1,
            lambda: 1.0,
            covariance: Covariance::Isotropic(0.02 * 0.02),
            bounds: Some(Bounds { lower: vec![-0.1; 4], upper: vec![0.1; 4] }),
            iterations: 5,
            seed: 3,
            ..Default::default()
        };
        let before = {
            let mut c = [0.0];
            cost.terminal(&start, &mut c);
            c[0]
        };
        let mut mppi = Mppi::new(f, cost.clone(), params).unwrap();
        let u = mppi.command(&start).unwrap().to_vec();
        let moved: Vec<f32> =
            start.chunks_exact(3).flat_map(|p| [p[0] + u[2] - u[0], p[1] + u[3] - u[1], p[2]]).collect();
        let after = {
            let mut c = [0.0];
            cost.terminal(&moved, &mut c);
            c[0]
        };
        assert!(after < 0.05 * before, "goal cost {before} -> {after}");
        assert!(u.iter().all(|v| (-0.1..=0.1).contains(v)));
    }
}
