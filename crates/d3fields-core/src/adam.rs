//! The Adam optimiser over a flat parameter vector.
//!
//! ```text
//! m ← β₁ m + (1 − β₁) g,   v ← β₂ v + (1 − β₂) g²
//! θ ← θ − lr · m̂ / (√v̂ + ε),   m̂ = m / (1 − β₁ᵗ),  v̂ = v / (1 − β₂ᵗ)
//! ```

/// Adam's hyper-parameters (the usual defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamParams {
    /// β₁.
    pub beta1: f32,
    /// β₂.
    pub beta2: f32,
    /// ε.
    pub epsilon: f32,
}

impl Default for AdamParams {
    fn default() -> Self {
        Self { beta1: 0.9, beta2: 0.999, epsilon: 1e-8 }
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
    ///     opt.step(&mut x, &g, 0.05);
    /// }
    /// assert!(x[0].abs() < 0.05);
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

    /// One step of learning rate `lr` on `theta` with gradient `grad`.
    pub fn step(&mut self, theta: &mut [f32], grad: &[f32], lr: f32) {
        let AdamParams { beta1, beta2, epsilon } = self.params;
        self.t = self.t.saturating_add(1);
        let c1 = 1.0 - beta1.powi(self.t);
        let c2 = 1.0 - beta2.powi(self.t);
        for (((x, &g), m), v) in theta.iter_mut().zip(grad).zip(&mut self.m).zip(&mut self.v) {
            *m = beta1 * *m + (1.0 - beta1) * g;
            *v = beta2 * *v + (1.0 - beta2) * g * g;
            *x -= lr * (*m / c1) / ((*v / c2).sqrt() + epsilon);
        }
    }
}
