//! The Adam optimiser (Kingma & Ba) over a flat parameter vector, with the
//! decoupled weight decay of AdamW (Loshchilov & Hutter) as an option. The
//! tracker and the dynamics model's training (`d3fields-mppi`) both use it.
//!
//! With gradient `g`, step `t`, learning rate `α` and weight decay `λ`:
//!
//! ```text
//! m ← β₁ m + (1 − β₁) g,   v ← β₂ v + (1 − β₂) g²
//! θ ← (1 − α λ) θ − α · m̂ / (√v̂ + ε),   m̂ = m / (1 − β₁ᵗ),  v̂ = v / (1 − β₂ᵗ)
//! ```
//!
//! `λ = 0` (the default) is plain Adam.

use crate::error::{Result, check_len};

/// Adam's hyper-parameters (PyTorch's defaults; the learning rate is an
/// argument of [`Adam::step`] so that schedules can change it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamParams {
    /// β₁, default 0.9.
    pub beta1: f32,
    /// β₂, default 0.999.
    pub beta2: f32,
    /// ε, default 1e-8.
    pub epsilon: f32,
    /// λ, the decoupled weight decay per unit of learning rate (PyTorch's
    /// `AdamW` defaults to 0.01), default 0: plain Adam.
    pub weight_decay: f32,
}

impl Default for AdamParams {
    fn default() -> Self {
        Self { beta1: 0.9, beta2: 0.999, epsilon: 1e-8, weight_decay: 0.0 }
    }
}

/// Adam's state for `n` parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    params: AdamParams,
    m: Vec<f32>,
    v: Vec<f32>,
    t: i32,
}

impl Adam {
    /// Fresh state for `n` parameters.
    ///
    /// ```
    /// use d3fields_core::adam::{Adam, AdamParams};
    /// let mut opt = Adam::new(1, AdamParams::default());
    /// let mut x = [1.0f32];
    /// for _ in 0..500 {
    ///     let g = [2.0 * x[0]]; // ∂(x²)/∂x
    ///     opt.step(&mut x, &g, 0.05)?;
    /// }
    /// assert!(x[0].abs() < 0.05);
    /// # Ok::<(), d3fields_core::Error>(())
    /// ```
    pub fn new(n: usize, params: AdamParams) -> Self {
        Self { params, m: vec![0.0; n], v: vec![0.0; n], t: 0 }
    }

    /// Forgets the moments (start of a new problem of the same size).
    pub fn reset(&mut self) {
        self.m.fill(0.0);
        self.v.fill(0.0);
        self.t = 0;
    }

    /// One step of learning rate `lr` on `theta` with gradient `grad`; both
    /// must have the `n` entries the state was made for.
    pub fn step(&mut self, theta: &mut [f32], grad: &[f32], lr: f32) -> Result<()> {
        check_len("theta", theta.len(), self.m.len())?;
        check_len("grad", grad.len(), self.m.len())?;
        let AdamParams { beta1, beta2, epsilon, weight_decay } = self.params;
        self.t = self.t.saturating_add(1);
        let c1 = 1.0 - beta1.powi(self.t);
        let c2 = 1.0 - beta2.powi(self.t);
        let shrink = 1.0 - lr * weight_decay;
        for (((x, &g), m), v) in theta.iter_mut().zip(grad).zip(&mut self.m).zip(&mut self.v) {
            *m = beta1 * *m + (1.0 - beta1) * g;
            *v = beta2 * *v + (1.0 - beta2) * g * g;
            *x = shrink * *x - lr * (*m / c1) / ((*v / c2).sqrt() + epsilon);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;

    #[test]
    fn weight_decay_is_decoupled_from_the_gradient() {
        let (lr, decay) = (0.1f32, 0.5f32);
        // Zero gradient: Adam's own term is 0, so only the decay acts, θₙ = (1 − αλ)ⁿ θ₀.
        let mut adam = Adam::new(2, AdamParams { weight_decay: decay, ..AdamParams::default() });
        let mut theta = [2.0f32, -3.0];
        for _ in 0..10 {
            adam.step(&mut theta, &[0.0, 0.0], lr).unwrap();
        }
        let shrink = (1.0 - lr * decay).powi(10);
        assert!((theta[0] - 2.0 * shrink).abs() < 1e-6 && (theta[1] + 3.0 * shrink).abs() < 1e-6, "{theta:?}");
        // First step with a gradient: Adam moves by α · sign(g) whatever |g|, and
        // the decay shrinks the old value on top (AdamW, not an L2 term in g).
        let shrink = 1.0 - lr * decay;
        for (decay, expected) in [(0.0f32, [2.0 - lr, -3.0 + lr]), (decay, [2.0 * shrink - lr, -3.0 * shrink + lr])] {
            let mut adam = Adam::new(2, AdamParams { weight_decay: decay, ..AdamParams::default() });
            let mut theta = [2.0f32, -3.0];
            adam.step(&mut theta, &[40.0, -0.01], lr).unwrap();
            assert!(
                (theta[0] - expected[0]).abs() < 1e-5 && (theta[1] - expected[1]).abs() < 1e-5,
                "decay {decay}: {theta:?} vs {expected:?}"
            );
        }
    }

    #[test]
    fn lengths_other_than_the_state_are_errors() {
        let mut adam = Adam::new(3, AdamParams::default());
        let mut theta = [1.0f32; 3];
        assert!(matches!(adam.step(&mut theta[..2], &[0.0; 3], 0.1), Err(Error::Shape { argument: "theta", .. })));
        assert!(matches!(adam.step(&mut theta, &[0.0; 4], 0.1), Err(Error::Shape { argument: "grad", .. })));
        assert_eq!(theta, [1.0; 3]);
    }
}
