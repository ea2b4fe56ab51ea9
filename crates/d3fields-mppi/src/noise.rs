//! Exploration noise for MPPI: Gaussian `ε ~ N(μ, Σ)` with a full (Cholesky
//! factor) or diagonal covariance, either independent at every step of the
//! horizon or smoothed by kernel interpolation between support points.
//!
//! Independent noise draws `ε_t = μ + L z_t`, `z_t ~ N(0, I)`, with `Σ = L Lᵀ`
//! for every `t < T`.
//!
//! Kernel noise (the *smoothing variant*, after KMPPI) draws `S < T` support
//! values `θ_j = μ + L z_j` at times `s_j = j (T−1)/(S−1)` and interpolates them
//! with a Gaussian kernel `k(a, b) = exp(−(a − b)² / (2h²))`:
//!
//! `ε_t = Σ_j H_{tj} θ_j`, `H = K_{TS} K_{SS}⁻¹`,
//!
//! so `ε` passes through every `θ_j` and varies smoothly in between.

use crate::error::{Error, Result};
use rand::Rng;
use rand_distr::StandardNormal;

/// The covariance `Σ` of the exploration noise (one action step).
#[derive(Clone, Debug, PartialEq)]
pub enum Covariance {
    /// `Σ = σ² I`; the value is the variance `σ²`.
    Isotropic(f32),
    /// `Σ = diag(v)`; the values are the variances.
    Diagonal(Vec<f32>),
    /// A full symmetric positive-definite `nu × nu` matrix, row-major.
    Full(Vec<f32>),
}

impl Default for Covariance {
    fn default() -> Self {
        Covariance::Isotropic(1.0)
    }
}

/// How the noise varies along the horizon.
#[derive(Clone, Debug, PartialEq, Default)]
pub enum NoiseShape {
    /// Independent draws at every step (classic MPPI).
    #[default]
    Independent,
    /// Kernel interpolation between `support_points` independent draws with an
    /// RBF kernel of bandwidth `bandwidth` (in time steps).
    Kernel {
        /// The number `S` of support points, `2 ≤ S ≤ T`.
        support_points: usize,
        /// The kernel bandwidth `h` in time steps, `> 0`.
        bandwidth: f32,
    },
}

/// Draws noise sequences `ε ∈ R^{T×nu}` (see the module docs).
#[derive(Clone, Debug)]
pub struct NoiseSampler {
    nu: usize,
    horizon: usize,
    support: usize,
    diagonal: bool,
    /// Lower Cholesky factor `L` (row-major `nu × nu`).
    chol: Vec<f32>,
    /// `Σ⁻¹` (row-major `nu × nu`).
    precision: Vec<f32>,
    mean: Vec<f32>,
    /// `H` (row-major `T × S`); empty for independent noise.
    interp: Vec<f32>,
}

/// Lower Cholesky factor of a row-major SPD matrix, in f64; `None` if not SPD.
fn cholesky(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= l[i * n + k] * l[j * n + k];
            }
            if i == j {
                if !(s > 0.0) || !s.is_finite() {
                    return None;
                }
                l[i * n + i] = s.sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    Some(l)
}

/// Solves `L Lᵀ x = b` in place.
fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

/// The inverse of an SPD matrix from its Cholesky factor.
fn spd_inverse(l: &[f64], n: usize) -> Vec<f64> {
    let mut inv = vec![0.0; n * n];
    let mut col = vec![0.0; n];
    for j in 0..n {
        col.fill(0.0);
        col[j] = 1.0;
        cholesky_solve(l, n, &mut col);
        for i in 0..n {
            inv[i * n + j] = col[i];
        }
    }
    inv
}

impl NoiseSampler {
    /// Builds a sampler for actions of dimension `action_dim` over `horizon`
    /// steps. `mean` defaults to zero.
    ///
    /// ```
    /// use d3fields_mppi::{Covariance, NoiseSampler, NoiseShape};
    /// let s = NoiseSampler::new(2, 10, &Covariance::Diagonal(vec![1.0, 4.0]), None, &NoiseShape::Independent)?;
    /// assert_eq!(s.precision(), &[1.0, 0.0, 0.0, 0.25]);
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn new(
        action_dim: usize,
        horizon: usize,
        covariance: &Covariance,
        mean: Option<&[f32]>,
        shape: &NoiseShape,
    ) -> Result<Self> {
        let nu = action_dim;
        if nu == 0 {
            return Err(Error::InvalidParameter { name: "action_dim", reason: "must be at least 1".into() });
        }
        if horizon == 0 {
            return Err(Error::InvalidParameter { name: "horizon", reason: "must be at least 1".into() });
        }
        let (sigma, diagonal): (Vec<f64>, bool) = match covariance {
            Covariance::Isotropic(v) => {
                let mut s = vec![0.0; nu * nu];
                for i in 0..nu {
                    s[i * nu + i] = f64::from(*v);
                }
                (s, true)
            }
            Covariance::Diagonal(d) => {
                crate::error::check_len("covariance", d.len(), nu)?;
                let mut s = vec![0.0; nu * nu];
                for i in 0..nu {
                    s[i * nu + i] = f64::from(d[i]);
                }
                (s, true)
            }
            Covariance::Full(m) => {
                crate::error::check_len("covariance", m.len(), nu * nu)?;
                for i in 0..nu {
                    for j in 0..i {
                        let (a, b) = (m[i * nu + j], m[j * nu + i]);
                        if (a - b).abs() > 1e-6 * (a.abs() + b.abs()).max(1e-12) {
                            return Err(Error::NotPositiveDefinite { name: "covariance" });
                        }
                    }
                }
                (m.iter().map(|&x| f64::from(x)).collect(), false)
            }
        };
        let l = cholesky(&sigma, nu).ok_or(Error::NotPositiveDefinite { name: "covariance" })?;
        let precision = spd_inverse(&l, nu);
        let mean = match mean {
            Some(m) => {
                crate::error::check_len("noise_mean", m.len(), nu)?;
                if m.iter().any(|x| !x.is_finite()) {
                    return Err(Error::InvalidParameter { name: "noise_mean", reason: "must be finite".into() });
                }
                m.to_vec()
            }
            None => vec![0.0; nu],
        };
        let (support, interp) = match shape {
            NoiseShape::Independent => (horizon, Vec::new()),
            NoiseShape::Kernel { support_points, bandwidth } => {
                let s = *support_points;
                if s < 2 || s > horizon {
                    return Err(Error::InvalidParameter {
                        name: "support_points",
                        reason: format!("must be in 2..={horizon}, got {s}"),
                    });
                }
                if !(*bandwidth > 0.0) || !bandwidth.is_finite() {
                    return Err(Error::InvalidParameter { name: "bandwidth", reason: "must be positive".into() });
                }
                (s, kernel_interpolation(horizon, s, f64::from(*bandwidth)))
            }
        };
        Ok(Self {
            nu,
            horizon,
            support,
            diagonal,
            chol: l.iter().map(|&x| x as f32).collect(),
            precision: precision.iter().map(|&x| x as f32).collect(),
            mean,
            interp,
        })
    }

    /// The action dimension `nu`.
    pub fn action_dim(&self) -> usize {
        self.nu
    }
    /// The horizon `T`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
    /// `Σ⁻¹`, row-major `nu × nu`.
    pub fn precision(&self) -> &[f32] {
        &self.precision
    }
    /// The noise mean `μ`.
    pub fn mean(&self) -> &[f32] {
        &self.mean
    }
    /// The scratch length [`NoiseSampler::sample`] needs: `S·nu` (0 for
    /// independent noise).
    pub fn scratch_len(&self) -> usize {
        if self.interp.is_empty() { 0 } else { self.support * self.nu }
    }

    /// Draws `θ = μ + L z` into `out` (length a multiple of `nu`).
    #[inline]
    fn draw_gaussian<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [f32]) {
        let nu = self.nu;
        if self.diagonal {
            for row in out.chunks_exact_mut(nu) {
                for i in 0..nu {
                    let z: f32 = rng.sample(StandardNormal);
                    row[i] = self.mean[i] + self.chol[i * nu + i] * z;
                }
            }
        } else {
            for row in out.chunks_exact_mut(nu) {
                for r in row.iter_mut() {
                    *r = rng.sample(StandardNormal);
                }
                // In place from the last component down: L is lower-triangular,
                // so component i needs z_0..z_i, which are not yet overwritten.
                for i in (0..nu).rev() {
                    let mut s = self.mean[i];
                    for k in 0..=i {
                        s += self.chol[i * nu + k] * row[k];
                    }
                    row[i] = s;
                }
            }
        }
    }

    /// Draws one sequence `ε ∈ R^{T×nu}` into `out` (row-major, length `T·nu`),
    /// using `scratch` (length [`NoiseSampler::scratch_len`]). Lengths are
    /// the caller's responsibility (the planner sizes them once).
    #[inline]
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R, scratch: &mut [f32], out: &mut [f32]) {
        if self.interp.is_empty() {
            self.draw_gaussian(rng, out);
            return;
        }
        let (nu, s) = (self.nu, self.support);
        let theta = &mut scratch[..s * nu];
        self.draw_gaussian(rng, theta);
        for (t, row) in out.chunks_exact_mut(nu).enumerate() {
            row.fill(0.0);
            let h = &self.interp[t * s..(t + 1) * s];
            for (j, &hj) in h.iter().enumerate() {
                for i in 0..nu {
                    row[i] += hj * theta[j * nu + i];
                }
            }
        }
    }
}

/// `H = K_{TS} K_{SS}⁻¹` for an RBF kernel (row-major `T × S`).
fn kernel_interpolation(horizon: usize, support: usize, bandwidth: f64) -> Vec<f32> {
    let span = (horizon - 1) as f64;
    let times: Vec<f64> = (0..support).map(|j| j as f64 * span / (support - 1) as f64).collect();
    let k = |a: f64, b: f64| (-(a - b) * (a - b) / (2.0 * bandwidth * bandwidth)).exp();
    let mut kss = vec![0.0; support * support];
    for i in 0..support {
        for j in 0..support {
            kss[i * support + j] = k(times[i], times[j]) + if i == j { 1e-8 } else { 0.0 };
        }
    }
    // Cholesky of a kernel matrix always exists with the jitter above unless
    // it is badly conditioned; fall back to linear interpolation then.
    let Some(l) = cholesky(&kss, support) else {
        return linear_interpolation(horizon, &times);
    };
    let mut h = vec![0.0f32; horizon * support];
    let mut row = vec![0.0; support];
    for t in 0..horizon {
        for j in 0..support {
            row[j] = k(t as f64, times[j]);
        }
        cholesky_solve(&l, support, &mut row);
        for j in 0..support {
            h[t * support + j] = row[j] as f32;
        }
    }
    h
}

/// Piecewise-linear interpolation weights between support `times`.
fn linear_interpolation(horizon: usize, times: &[f64]) -> Vec<f32> {
    let s = times.len();
    let mut h = vec![0.0f32; horizon * s];
    for t in 0..horizon {
        let x = t as f64;
        let j = times.iter().rposition(|&st| st <= x).unwrap_or(0).min(s - 2);
        let a = ((x - times[j]) / (times[j + 1] - times[j])).clamp(0.0, 1.0);
        h[t * s + j] = (1.0 - a) as f32;
        h[t * s + j + 1] = a as f32;
    }
    h
}
