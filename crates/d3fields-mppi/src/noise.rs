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
use d3fields_core::SimdLevel;
use rand::RngCore;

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

impl Covariance {
    /// `σ² I` from a standard deviation σ (the action's unit), which must be
    /// positive and finite: a negative σ would otherwise square to a valid
    /// variance.
    pub fn from_std(std: f32) -> Result<Self> {
        check_std(std, None)?;
        Ok(Covariance::Isotropic(std * std))
    }

    /// `diag(σ_i²)` from per-component standard deviations, each positive and finite.
    pub fn from_stds(stds: &[f32]) -> Result<Self> {
        for (i, &s) in stds.iter().enumerate() {
            check_std(s, Some(i))?;
        }
        Ok(Covariance::Diagonal(stds.iter().map(|s| s * s).collect()))
    }
}

fn check_std(std: f32, component: Option<usize>) -> Result<()> {
    if std.is_finite() && std > 0.0 {
        return Ok(());
    }
    let at = component.map(|i| format!(" (component {i})")).unwrap_or_default();
    Err(Error::InvalidParameter { name: "noise_std", reason: format!("must be positive and finite, got {std}{at}") })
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
    /// `μ` and the diagonal of `L` (the standard deviations when `Σ` is
    /// diagonal) repeated `S` times (one sequence of draws).
    mean_seq: Vec<f32>,
    std_dev_seq: Vec<f32>,
    /// The instruction set of the standard-normal transform.
    simd: SimdLevel,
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
        let std_dev: Vec<f32> = (0..nu).map(|i| l[i * nu + i] as f32).collect();
        Ok(Self {
            nu,
            horizon,
            support,
            diagonal,
            chol: l.iter().map(|&x| x as f32).collect(),
            mean_seq: mean.repeat(support),
            std_dev_seq: std_dev.repeat(support),
            precision: precision.iter().map(|&x| x as f32).collect(),
            mean,
            interp,
            simd: SimdLevel::detect(),
        })
    }

    /// The sampler with its standard-normal transform at `level`, or the best
    /// level this CPU supports below it ([`SimdLevel::at_most`]). Every level
    /// draws the same values bit for bit; forcing one is for tests and
    /// benchmarks.
    ///
    /// ```
    /// use d3fields_mppi::{Covariance, NoiseSampler, NoiseShape, SimdLevel};
    /// let s = NoiseSampler::new(2, 10, &Covariance::Isotropic(1.0), None, &NoiseShape::Independent)?
    ///     .with_simd(SimdLevel::Scalar);
    /// assert_eq!(s.simd(), SimdLevel::Scalar);
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn with_simd(mut self, level: SimdLevel) -> Self {
        self.simd = SimdLevel::at_most(level);
        self
    }
    /// The instruction set the sampler runs at (detected by
    /// [`NoiseSampler::new`]).
    pub fn simd(&self) -> SimdLevel {
        self.simd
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
    /// The number of standard normals one sequence needs: `S·nu`.
    fn normals_per_sequence(&self) -> usize {
        self.support * self.nu
    }

    /// Scratch memory for [`NoiseSampler::sample_batch`] of up to `max_sequences`.
    ///
    /// ```
    /// use d3fields_mppi::{Covariance, NoiseSampler, NoiseShape, PlannerRng};
    /// use rand::SeedableRng;
    /// let s = NoiseSampler::new(2, 5, &Covariance::Isotropic(1.0), None, &NoiseShape::Independent)?;
    /// let mut scratch = s.scratch(3);
    /// let mut out = vec![0.0; 3 * 5 * 2];
    /// s.sample_batch(&mut PlannerRng::seed_from_u64(0), 3, &mut scratch, &mut out);
    /// assert!(out.iter().all(|x| x.is_finite() && *x != 0.0));
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn scratch(&self, max_sequences: usize) -> NoiseScratch {
        let n = (max_sequences * self.normals_per_sequence()).div_ceil(2) * 2;
        NoiseScratch { bits: vec![0; n / 2], z: vec![0.0; n], max_sequences }
    }

    /// `θ = μ + L z` for every `nu`-row of `z` (whole sequences of `S` rows), in place.
    fn transform(&self, z: &mut [f32]) {
        let nu = self.nu;
        if self.diagonal {
            // `μ` and the standard deviations repeated over one sequence, so the
            // loop runs over whole sequences (the same `m + sd·z` per entry).
            let (mean, sd) = (&self.mean_seq, &self.std_dev_seq);
            for seq in z.chunks_exact_mut(mean.len()) {
                for ((r, m), sd) in seq.iter_mut().zip(mean).zip(sd) {
                    *r = m + sd * *r;
                }
            }
            return;
        }
        // Row i needs z_0..z_i: overwritten from the top.
        for row in z.chunks_exact_mut(nu) {
            for i in (0..nu).rev() {
                let mut acc = self.mean[i];
                for k in 0..=i {
                    acc += self.chol[i * nu + k] * row[k];
                }
                row[i] = acc;
            }
        }
    }

    /// Draws `sequences` noise sequences `ε ∈ R^{T×nu}` into `out` (row-major
    /// `sequences × T × nu`). `out.len()` must be `sequences·T·nu` and
    /// `sequences` at most the scratch's `max_sequences` (the planner sizes
    /// them once); otherwise nothing is drawn.
    pub fn sample_batch<R: RngCore + ?Sized>(
        &self,
        rng: &mut R,
        sequences: usize,
        scratch: &mut NoiseScratch,
        out: &mut [f32],
    ) {
        self.sample_batch_with(
            |bits| {
                for b in bits.iter_mut() {
                    *b = rng.next_u64();
                }
            },
            sequences,
            scratch,
            out,
        );
    }

    /// [`NoiseSampler::sample_batch`] with the 64-bit draws written by `fill`
    /// (which must give what `next_u64` would, in order).
    pub(crate) fn sample_batch_with(
        &self,
        fill: impl FnOnce(&mut [u64]),
        sequences: usize,
        scratch: &mut NoiseScratch,
        out: &mut [f32],
    ) {
        let (nu, s, t) = (self.nu, self.support, self.horizon);
        if sequences > scratch.max_sequences || out.len() != sequences * t * nu {
            return;
        }
        let count = (sequences * s * nu).div_ceil(2) * 2;
        // Independent noise with an even count: draw straight into `out` (the
        // same values as through the scratch, without the copy).
        let direct = self.interp.is_empty() && count == out.len();
        let bits = &mut scratch.bits[..count / 2];
        fill(bits);
        if direct {
            normals_from_bits(self.simd, bits, out);
            self.transform(out);
            return;
        }
        normals_from_bits(self.simd, bits, &mut scratch.z[..count]);
        let z = &mut scratch.z[..sequences * s * nu];
        self.transform(z);
        if self.interp.is_empty() {
            out.copy_from_slice(z);
            return;
        }
        for (theta, seq) in z.chunks_exact(s * nu).zip(out.chunks_exact_mut(t * nu)) {
            for (ti, row) in seq.chunks_exact_mut(nu).enumerate() {
                row.fill(0.0);
                let h = &self.interp[ti * s..(ti + 1) * s];
                for (j, &hj) in h.iter().enumerate() {
                    for i in 0..nu {
                        row[i] += hj * theta[j * nu + i];
                    }
                }
            }
        }
    }
}

/// Scratch memory of [`NoiseSampler::sample_batch`].
#[derive(Clone, Debug)]
pub struct NoiseScratch {
    bits: Vec<u64>,
    z: Vec<f32>,
    max_sequences: usize,
}

/// Fills `out` (even length, `2·bits.len()`) with standard normal draws by a
/// vectorisable Box–Muller transform: each 64-bit draw gives `u ∈ [2⁻²⁴, 1]`
/// (24 bits), `f ∈ [0, 1)` (24 bits) and two sign bits, and
/// `(z₁, z₂) = (±r cos φ, ±r sin φ)`, `r = √(−2 ln u)`, `φ = f·π/2` — the
/// random signs reflect `φ` into all four quadrants. `ln`, `sin` and `cos` are
/// polynomials accurate to about 4·10⁻⁶; `|z| ≤ 5.77` (the tail beyond has
/// probability 8·10⁻⁹). Runs at [`SimdLevel::detect`] (every level gives
/// the same values).
pub fn standard_normals<R: RngCore + ?Sized>(rng: &mut R, bits: &mut [u64], out: &mut [f32]) {
    for b in bits.iter_mut() {
        *b = rng.next_u64();
    }
    normals_from_bits(SimdLevel::detect(), bits, out);
}

/// The transform of [`standard_normals`] from given 64-bit draws, at `simd`
/// (a level this CPU supports).
fn normals_from_bits(simd: SimdLevel, bits: &[u64], out: &mut [f32]) {
    let half = bits.len().min(out.len() / 2);
    let (lo, hi) = out.split_at_mut(half);
    let bits = &bits[..half];
    match simd {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a level above `Scalar` was detected on this CPU (every level
        // that reaches here went through `SimdLevel::at_most` or `detect`).
        SimdLevel::Avx512 => unsafe { box_muller_avx512(bits, lo, hi) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        SimdLevel::Avx2 => unsafe { box_muller_avx2(bits, lo, hi) },
        _ => box_muller(bits, lo, hi),
    }
}

/// [`box_muller`] compiled with AVX-512F enabled.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn box_muller_avx512(bits: &[u64], lo: &mut [f32], hi: &mut [f32]) {
    box_muller(bits, lo, hi);
}

/// [`box_muller`] compiled with AVX2 and FMA enabled.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn box_muller_avx2(bits: &[u64], lo: &mut [f32], hi: &mut [f32]) {
    box_muller(bits, lo, hi);
}

/// The transform of [`standard_normals`], written so that it vectorises:
/// the scalar fallback, and the body of every level's build (the same
/// operations; Rust never contracts them into fused multiply-adds, so every
/// level gives the same bits).
#[inline(always)]
fn box_muller(bits: &[u64], lo: &mut [f32], hi: &mut [f32]) {
    const LN2: f32 = std::f32::consts::LN_2;
    const SCALE: f32 = 1.0 / 16_777_216.0;
    for ((&b, z1), z2) in bits.iter().zip(lo.iter_mut()).zip(hi.iter_mut()) {
        let (w0, w1) = (b as u32, (b >> 32) as u32);
        let u = ((w0 & 0xff_ffff) as i32 as f32 + 1.0) * SCALE;
        let f = ((w1 >> 8) as i32 as f32) * SCALE;
        // ln u = e ln 2 + ln m, m ∈ [1, 2), ln m = 2 atanh((m − 1)/(m + 1)).
        let ub = u.to_bits();
        let e = ((ub >> 23) & 0xff) as i32 - 127;
        let m = f32::from_bits((ub & 0x7f_ffff) | 0x3f80_0000);
        let t = (m - 1.0) / (m + 1.0);
        let t2 = t * t;
        let ln_m = 2.0 * t * (1.0 + t2 * (1.0 / 3.0 + t2 * (0.2 + t2 * (1.0 / 7.0 + t2 * (1.0 / 9.0)))));
        let ln_u = e as f32 * LN2 + ln_m;
        let r = (-2.0 * ln_u).max(0.0).sqrt();
        let x = f * std::f32::consts::FRAC_PI_2;
        let x2 = x * x;
        let sin = x
            * (1.0
                - x2 * (1.0 / 6.0) * (1.0 - x2 * (1.0 / 20.0) * (1.0 - x2 * (1.0 / 42.0) * (1.0 - x2 * (1.0 / 72.0)))));
        let cos = 1.0
            - x2 * 0.5
                * (1.0
                    - x2 * (1.0 / 12.0)
                        * (1.0 - x2 * (1.0 / 30.0) * (1.0 - x2 * (1.0 / 56.0) * (1.0 - x2 * (1.0 / 90.0)))));
        // Random signs from bits 24 and 25 of the low word.
        let s1 = f32::from_bits(r.to_bits() | ((w0 >> 24) & 1) << 31);
        let s2 = f32::from_bits(r.to_bits() | ((w0 >> 25) & 1) << 31);
        *z1 = s1 * cos;
        *z2 = s2 * sin;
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
