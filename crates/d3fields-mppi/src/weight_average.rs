//! An exponential moving average of the parameters (Polyak averaging with
//! exponential weights, as in `torch.optim.swa_utils` EMA models).
//!
//! After every optimiser step, with decay `β ∈ [0, 1)`:
//! `θ̄ ← β θ̄ + (1 − β) θ`, starting from `θ̄ = θ₀`. After `n` steps the
//! average weighs step `k`'s parameters by `(1 − β) βⁿ⁻ᵏ`, so it follows the
//! last `≈ 1/(1 − β)` steps and smooths the noise that minibatches put into
//! the weights; evaluating and keeping `θ̄` instead of `θ` makes the epoch
//! that validation picks less a matter of where the last minibatches left
//! the weights.

use crate::error::{Error, Result, check_len};

/// The running average `θ̄` of a parameter vector.
#[derive(Clone, Debug)]
pub struct WeightAverage {
    decay: f32,
    average: Vec<f32>,
}

impl WeightAverage {
    /// An average that starts at `initial` and decays by `decay` per update.
    ///
    /// ```
    /// use d3fields_mppi::WeightAverage;
    /// let mut avg = WeightAverage::new(&[0.0], 0.5)?;
    /// avg.update(&[1.0])?;
    /// avg.update(&[1.0])?;
    /// assert!((avg.average()[0] - 0.75).abs() < 1e-7); // 1 − 0.5²
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn new(initial: &[f32], decay: f32) -> Result<Self> {
        if !(0.0..1.0).contains(&decay) {
            return Err(Error::InvalidParameter { name: "decay", reason: format!("must be in [0, 1), got {decay}") });
        }
        Ok(Self { decay, average: initial.to_vec() })
    }

    /// `θ̄ ← β θ̄ + (1 − β) θ`.
    pub fn update(&mut self, theta: &[f32]) -> Result<()> {
        check_len("theta", theta.len(), self.average.len())?;
        let (b, a) = (self.decay, 1.0 - self.decay);
        for (m, x) in self.average.iter_mut().zip(theta) {
            *m = b * *m + a * x;
        }
        Ok(())
    }

    /// `θ̄`.
    pub fn average(&self) -> &[f32] {
        &self.average
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` updates towards a fixed `θ` from `θ₀` leave `βⁿθ₀ + (1 − βⁿ)θ`;
    /// a wrong length or a decay outside `[0, 1)` is an error.
    #[test]
    fn updates_follow_the_closed_form() {
        let (theta0, theta, decay) = ([1.0f32, -2.0, 0.5], [0.0f32, 4.0, 0.5], 0.8f32);
        let mut avg = WeightAverage::new(&theta0, decay).expect("average");
        for n in 1..=20 {
            avg.update(&theta).expect("update");
            let bn = f64::from(decay).powi(n);
            for ((m, a), b) in avg.average().iter().zip(theta0).zip(theta) {
                let want = bn * f64::from(a) + (1.0 - bn) * f64::from(b);
                assert!((f64::from(*m) - want).abs() < 1e-5, "step {n}: {m} vs {want}");
            }
        }
        assert!(avg.update(&[0.0; 2]).is_err());
        for bad in [1.0, 1.5, -0.1, f32::NAN] {
            assert!(WeightAverage::new(&theta0, bad).is_err(), "decay {bad}");
        }
    }
}
