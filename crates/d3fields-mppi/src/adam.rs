//! The Adam optimiser (Kingma & Ba) over a flat parameter vector.
//!
//! With gradient `g`, step `t` and learning rate `α`:
//! `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
//! `θ ← θ − α (m/(1−β₁ᵗ)) / (√(v/(1−β₂ᵗ)) + ε)`.

use crate::error::{Result, check_len};

/// Adam's hyper-parameters (PyTorch defaults except the learning rate, which
/// [`Adam::step`] takes so schedules can change it).
#[derive(Clone, Debug, PartialEq)]
pub struct AdamParams {
    /// `β₁`, default 0.9.
    pub beta1: f32,
    /// `β₂`, default 0.999.
    pub beta2: f32,
    /// `ε`, default 1e-8.
    pub eps: f32,
}

impl Default for AdamParams {
    fn default() -> Self {
        Self { beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

/// Adam's state for `n` parameters.
#[derive(Clone, Debug)]
pub struct Adam {
    params: AdamParams,
    m: Vec<f32>,
    v: Vec<f32>,
    t: i32,
}

impl Adam {
    /// State for `n` parameters.
    ///
    /// ```
    /// use d3fields_mppi::{Adam, AdamParams};
    /// let mut adam = Adam::new(1, AdamParams::default());
    /// let mut x = [1.0f32];
    /// for _ in 0..200 {
    ///     let g = [2.0 * x[0]]; // d/dx x²
    ///     adam.step(&mut x, &g, 0.05)?;
    /// }
    /// assert!(x[0].abs() < 0.05);
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn new(n: usize, params: AdamParams) -> Self {
        Self { params, m: vec![0.0; n], v: vec![0.0; n], t: 0 }
    }

    /// One update of `theta` with gradient `grads` at learning rate `lr`.
    pub fn step(&mut self, theta: &mut [f32], grads: &[f32], lr: f32) -> Result<()> {
        check_len("theta", theta.len(), self.m.len())?;
        check_len("grads", grads.len(), self.m.len())?;
        self.t = self.t.saturating_add(1);
        let AdamParams { beta1, beta2, eps } = self.params;
        let c1 = 1.0 - beta1.powi(self.t);
        let c2 = 1.0 - beta2.powi(self.t);
        for (((x, g), m), v) in theta.iter_mut().zip(grads).zip(&mut self.m).zip(&mut self.v) {
            *m = beta1 * *m + (1.0 - beta1) * g;
            *v = beta2 * *v + (1.0 - beta2) * g * g;
            *x -= lr * (*m / c1) / ((*v / c2).sqrt() + eps);
        }
        Ok(())
    }
}
