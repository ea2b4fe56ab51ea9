//! Model predictive path integral control (MPPI), the whole loop in one file.
//!
//! Given the current state `x₀`, a nominal action sequence `U ∈ R^{T×nu}`, and
//! the planner's [`BatchDynamics`] `f` and [`BatchCost`] `(c, φ)`, one
//! [`Mppi::command`] does, for `iterations` rounds:
//!
//! 1. **Sample** `K` noise sequences `ε_k ~ N(μ, Σ)` ([`NoiseSampler`]), form the
//!    perturbed actions `v_k = clamp(U + ε_k)` and keep the *clamped* noise
//!    `ε_k ← v_k − U` (so clipping is not penalised). Optionally sample `K−1`
//!    is the null action `v = 0` and the next one the nominal `v = U`.
//! 2. **Roll out** each `v_k` `M` times from `x₀`
//!    (`x_{t+1} = f(x_t, v_{k,t}, t)`), in parallel chunks of samples, and
//!    score it with
//!
//!    `S_k = mean_m(C_{k,m}) + γ · var_m(C_{k,m}) + λ Σ_t U_tᵀ Σ⁻¹ ε_{k,t}`,
//!    `C_{k,m} = Σ_t c(x_{t+1}, v_{k,t}, t) + φ(x_T)`,
//!
//!    where `γ` is `rollout_var_cost` (only meaningful for stochastic dynamics).
//! 3. **Weight** the samples `w_k = exp(−(S_k − min S)/λ) / η`,
//!    `η = Σ_k exp(−(S_k − min S)/λ)` (non-finite costs get weight zero).
//! 4. **Update** `U ← clamp(U + Σ_k w_k ε_k)`.
//!
//! It then returns `U_0` and warm-starts the next call by shifting
//! `U_t ← U_{t+1}`, `U_{T−1} ← u_init`.
//!
//! Every random draw comes from a generator seeded by `(seed, iteration,
//! chunk)`, so results are identical for the same seed whatever the number of
//! threads. All buffers are made in [`Mppi::new`]; `command` allocates nothing.

use crate::dynamics::{BatchCost, BatchDynamics, BlockRng};
use crate::error::{Error, Result, check_len};
use crate::noise::{Covariance, NoiseSampler, NoiseScratch, NoiseShape};
use d3fields_core::SimdLevel;
use d3fields_core::limits;

/// The most samples `K` (and rollouts per sample `M`) a planner takes: 2¹⁶,
/// far above the hundreds to thousands MPPI uses, below what the batched
/// dynamics' workspaces would need to exhaust memory.
pub const MAX_SAMPLES: usize = 1 << 16;

/// The longest horizon `T` a planner takes.
pub const MAX_HORIZON: usize = 1 << 10;

/// The most refinement rounds one [`Mppi::command`] takes (2¹⁶; MPPI uses
/// one to a few dozen). Each round checks for an interrupt, so this bounds a
/// typo's run time, not memory.
pub const MAX_ITERATIONS: usize = 1 << 16;

/// Box bounds `lower ≤ u ≤ upper` on every action component.
#[derive(Clone, Debug, PartialEq)]
pub struct Bounds {
    /// Lower bounds, one per action component.
    pub lower: Vec<f32>,
    /// Upper bounds, one per action component.
    pub upper: Vec<f32>,
}

/// The planner's parameters (pytorch_mppi names in brackets).
#[derive(Clone, Debug, PartialEq)]
pub struct MppiParams {
    /// Number of samples `K` (`num_samples`), at most [`MAX_SAMPLES`].
    pub samples: usize,
    /// Horizon `T` (`horizon`), at most [`MAX_HORIZON`].
    pub horizon: usize,
    /// Temperature `λ > 0` (`lambda_`).
    pub lambda: f32,
    /// Noise covariance `Σ` (`noise_sigma`).
    pub covariance: Covariance,
    /// Noise mean `μ`; zero when `None` (`noise_mu`).
    pub noise_mean: Option<Vec<f32>>,
    /// Independent or kernel-smoothed noise along the horizon.
    pub noise_shape: NoiseShape,
    /// Action bounds (`u_min`, `u_max`).
    pub bounds: Option<Bounds>,
    /// The action appended when shifting; zero when `None` (`u_init`).
    pub u_init: Option<Vec<f32>>,
    /// Rollouts `M` per sample (`rollout_samples`).
    pub rollouts_per_sample: usize,
    /// Weight `γ ≥ 0` of the variance of the `M` rollout costs (`rollout_var_cost`).
    pub rollout_var_cost: f32,
    /// Make sample `K−1` the null action `v = 0` (`sample_null_action`).
    pub sample_null_action: bool,
    /// Make one more sample the unperturbed nominal `v = U`.
    pub sample_nominal: bool,
    /// Sample-and-update rounds per `command` (1 in pytorch_mppi), at most
    /// [`MAX_ITERATIONS`].
    pub iterations: usize,
    /// Samples per parallel task; results do not depend on the thread count,
    /// but do depend on this (it decides how random streams are split).
    pub chunk_size: usize,
    /// Seed of every random draw.
    pub seed: u64,
}

impl Default for MppiParams {
    fn default() -> Self {
        Self {
            samples: 500,
            horizon: 15,
            lambda: 1.0,
            covariance: Covariance::default(),
            noise_mean: None,
            noise_shape: NoiseShape::Independent,
            bounds: None,
            u_init: None,
            rollouts_per_sample: 1,
            rollout_var_cost: 0.0,
            sample_null_action: false,
            sample_nominal: false,
            iterations: 1,
            chunk_size: 32,
            seed: 0,
        }
    }
}

/// Per-task scratch memory, made once.
struct Chunk<W> {
    workspace: W,
    noise_scratch: NoiseScratch,
    states: Vec<f32>,
    next: Vec<f32>,
    /// The chunk's perturbed actions time-major (`T × n × nu`), so that one
    /// step's actions are contiguous.
    actions_by_time: Vec<f32>,
    /// One step's actions with every sample's row repeated `M` times (only
    /// used when `M > 1`).
    actions: Vec<f32>,
    step_cost: Vec<f32>,
    rollout_cost: Vec<f32>,
}

/// Read-only data shared by the parallel tasks of one round.
struct Round<'a, D, C> {
    dynamics: &'a D,
    cost: &'a C,
    noise: &'a NoiseSampler,
    nominal: &'a [f32],
    action_cost_weights: &'a [f32],
    lower: &'a [f32],
    upper: &'a [f32],
    state: &'a [f32],
    params: &'a MppiParams,
    iteration: u64,
    nx: usize,
    nu: usize,
}

/// The MPPI planner (see the module docs for the algorithm).
pub struct Mppi<D: BatchDynamics, C: BatchCost> {
    dynamics: D,
    cost: C,
    params: MppiParams,
    noise: NoiseSampler,
    nx: usize,
    nu: usize,
    u_init: Vec<f32>,
    nominal: Vec<f32>,
    noise_buf: Vec<f32>,
    perturbed: Vec<f32>,
    costs: Vec<f32>,
    weights: Vec<f32>,
    chunks: Vec<Chunk<D::Workspace>>,
    action: Vec<f32>,
    /// `λ Σ⁻¹ U_t` for every `t` (row-major `T × nu`), so `λ U_tᵀΣ⁻¹ε_t = g_t·ε_t`.
    action_cost_weights: Vec<f32>,
    /// Bounds repeated over the horizon (`T·nu` each), ±∞ when unbounded.
    lower: Vec<f32>,
    upper: Vec<f32>,
    iteration: u64,
}

/// SplitMix64 finaliser, used to derive independent seeds.
fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn invalid(name: &'static str, reason: impl Into<String>) -> Error {
    Error::InvalidParameter { name, reason: reason.into() }
}

impl<D: BatchDynamics, C: BatchCost> Mppi<D, C> {
    /// Makes a planner; the nominal sequence starts at `u_init` everywhere.
    ///
    /// ```
    /// use d3fields_mppi::{FnCost, FnDynamics, Mppi, MppiParams};
    /// // Drive a 1D integrator x' = x + u to zero.
    /// let f = FnDynamics::new(1, 1, |x: &[f32], u: &[f32], n: &mut [f32]| n[0] = x[0] + u[0]);
    /// let c = FnCost::new(1, 1, |x: &[f32], u: &[f32], _t: usize| x[0] * x[0] + 0.1 * u[0] * u[0]);
    /// let mut mppi = Mppi::new(f, c, MppiParams { samples: 100, horizon: 10, ..Default::default() })?;
    /// let u = mppi.command(&[1.0])?;
    /// assert!(u[0] < 0.0);
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn new(dynamics: D, cost: C, params: MppiParams) -> Result<Self> {
        let (nx, nu) = (dynamics.state_dim(), dynamics.action_dim());
        let p = &params;
        if nx == 0 {
            return Err(invalid("state_dim", "must be at least 1"));
        }
        if p.samples == 0 {
            return Err(invalid("samples", "must be at least 1"));
        }
        if p.samples < 1 + usize::from(p.sample_null_action) + usize::from(p.sample_nominal) {
            return Err(invalid("samples", "too few for the null and nominal samples"));
        }
        limits::check_count("samples", p.samples, MAX_SAMPLES, "MAX_SAMPLES")?;
        limits::check_count("horizon", p.horizon, MAX_HORIZON, "MAX_HORIZON")?;
        limits::check_count("rollouts_per_sample", p.rollouts_per_sample, MAX_SAMPLES, "MAX_SAMPLES")?;
        // The sampled sequences (K × T × nu) and the rollout states (K × M × nx, twice).
        limits::buffer_len(
            "samples",
            "the sampled action sequences (samples × horizon × actions)",
            &[p.samples, p.horizon, nu],
            4,
        )?;
        limits::buffer_len(
            "samples",
            "the rollout states (samples × rollouts × state)",
            &[2 * p.samples, p.rollouts_per_sample, nx],
            4,
        )?;
        if !(p.lambda > 0.0) || !p.lambda.is_finite() {
            return Err(invalid("lambda", format!("must be positive and finite, got {}", p.lambda)));
        }
        if p.rollouts_per_sample == 0 {
            return Err(invalid("rollouts_per_sample", "must be at least 1"));
        }
        if !(p.rollout_var_cost >= 0.0) || !p.rollout_var_cost.is_finite() {
            return Err(invalid("rollout_var_cost", "must be non-negative and finite"));
        }
        if p.iterations > MAX_ITERATIONS {
            return Err(invalid(
                "iterations",
                format!("{} is more than the limit {MAX_ITERATIONS} (MAX_ITERATIONS)", p.iterations),
            ));
        }
        if p.iterations == 0 {
            return Err(invalid("iterations", "must be at least 1"));
        }
        if p.chunk_size == 0 {
            return Err(invalid("chunk_size", "must be at least 1"));
        }
        let noise = NoiseSampler::new(nu, p.horizon, &p.covariance, p.noise_mean.as_deref(), &p.noise_shape)?;
        if let Some(b) = &p.bounds {
            check_len("bounds.lower", b.lower.len(), nu)?;
            check_len("bounds.upper", b.upper.len(), nu)?;
            if b.lower.iter().zip(&b.upper).any(|(l, u)| !(l <= u)) {
                return Err(invalid("bounds", "need lower ≤ upper (and no NaN)"));
            }
        }
        let u_init = match &p.u_init {
            Some(u) => {
                check_len("u_init", u.len(), nu)?;
                if let Some(i) = u.iter().position(|x| !x.is_finite()) {
                    return Err(invalid("u_init", format!("component {i} is {}, not finite", u[i])));
                }
                if let Some(b) = &p.bounds
                    && u.iter().zip(b.lower.iter().zip(&b.upper)).any(|(x, (l, h))| x < l || x > h)
                {
                    return Err(invalid("u_init", "outside the bounds"));
                }
                u.clone()
            }
            None => {
                let mut u = vec![0.0f32; nu];
                if let Some(b) = &p.bounds {
                    for i in 0..nu {
                        u[i] = u[i].clamp(b.lower[i], b.upper[i]);
                    }
                }
                u
            }
        };
        let (k, t, m) = (p.samples, p.horizon, p.rollouts_per_sample);
        let n_chunks = k.div_ceil(p.chunk_size);
        let rows = p.chunk_size.min(k) * m;
        let chunks = (0..n_chunks)
            .map(|_| Chunk {
                workspace: dynamics.workspace(rows),
                noise_scratch: noise.scratch(p.chunk_size.min(k)),
                states: vec![0.0; rows * nx],
                next: vec![0.0; rows * nx],
                actions_by_time: vec![0.0; p.chunk_size.min(k) * t * nu],
                actions: vec![0.0; if m > 1 { rows * nu } else { 0 }],
                step_cost: vec![0.0; rows],
                rollout_cost: vec![0.0; rows],
            })
            .collect();
        let nominal = u_init.repeat(t);
        let (lower, upper) = match &p.bounds {
            Some(b) => (b.lower.repeat(t), b.upper.repeat(t)),
            None => (vec![f32::NEG_INFINITY; t * nu], vec![f32::INFINITY; t * nu]),
        };
        Ok(Self {
            action_cost_weights: vec![0.0; t * nu],
            lower,
            upper,
            dynamics,
            cost,
            noise,
            nx,
            nu,
            u_init,
            nominal,
            noise_buf: vec![0.0; k * t * nu],
            perturbed: vec![0.0; k * t * nu],
            costs: vec![0.0; k],
            weights: vec![0.0; k],
            chunks,
            action: vec![0.0; nu],
            iteration: 0,
            params,
        })
    }

    /// The planner with its exploration noise drawn at SIMD `level`, or the
    /// best level this CPU supports below it ([`NoiseSampler::with_simd`]);
    /// every level draws the same noise bit for bit. The dynamics' own
    /// kernels are set on the dynamics (e.g. [`crate::PropNet::with_simd`]).
    ///
    /// ```
    /// use d3fields_mppi::{FnCost, FnDynamics, Mppi, MppiParams, SimdLevel};
    /// let f = FnDynamics::new(1, 1, |x: &[f32], u: &[f32], n: &mut [f32]| n[0] = x[0] + u[0]);
    /// let c = FnCost::new(1, 1, |x: &[f32], _u: &[f32], _t: usize| x[0] * x[0]);
    /// let mppi = Mppi::new(f, c, MppiParams::default())?.with_simd(SimdLevel::Scalar);
    /// assert_eq!(mppi.simd(), SimdLevel::Scalar);
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn with_simd(mut self, level: SimdLevel) -> Self {
        self.noise = self.noise.with_simd(level);
        self
    }
    /// The SIMD level of the exploration noise.
    pub fn simd(&self) -> SimdLevel {
        self.noise.simd()
    }

    /// Plans from `state` and returns the first action of the improved nominal
    /// sequence, then shifts the sequence for the next call (warm start).
    pub fn command(&mut self, state: &[f32]) -> Result<&[f32]> {
        check_len("state", state.len(), self.nx)?;
        if state.iter().any(|x| !x.is_finite()) {
            return Err(invalid("state", "must be finite"));
        }
        for _ in 0..self.params.iterations {
            d3fields_core::interrupt::check()?;
            self.improve(state)?;
        }
        let nu = self.nu;
        self.action.copy_from_slice(&self.nominal[..nu]);
        self.nominal.copy_within(nu.., 0);
        let t = self.params.horizon;
        self.nominal[(t - 1) * nu..].copy_from_slice(&self.u_init);
        Ok(&self.action)
    }

    /// One sample–rollout–weight–update round (steps 1–4 of the module docs).
    fn improve(&mut self, state: &[f32]) -> Result<()> {
        let (nu, t) = (self.nu, self.params.horizon);
        let chunk = self.params.chunk_size;
        let precision = self.noise.precision();
        for (g, u) in self.action_cost_weights.chunks_exact_mut(nu).zip(self.nominal.chunks_exact(nu)) {
            for a in 0..nu {
                g[a] = self.params.lambda * (0..nu).map(|b| precision[a * nu + b] * u[b]).sum::<f32>();
            }
        }
        let round = Round {
            dynamics: &self.dynamics,
            cost: &self.cost,
            noise: &self.noise,
            nominal: &self.nominal,
            action_cost_weights: &self.action_cost_weights,
            lower: &self.lower,
            upper: &self.upper,
            state,
            params: &self.params,
            iteration: self.iteration,
            nx: self.nx,
            nu,
        };
        // Split the chunks into one contiguous group per thread; the calling
        // thread runs the first group itself (no hand-off to the pool for it,
        // and no hand-off at all on one thread), the others are spawned.
        let n_chunks = self.chunks.len();
        let threads = rayon::current_num_threads().clamp(1, n_chunks.max(1));
        let per_group = n_chunks.div_ceil(threads);
        let round = &round;
        let run = move |first: usize,
                        eps: &mut [f32],
                        pert: &mut [f32],
                        costs: &mut [f32],
                        chunks: &mut [Chunk<D::Workspace>]| {
            let len = chunk * t * nu;
            let parts =
                eps.chunks_mut(len).zip(pert.chunks_mut(len)).zip(costs.chunks_mut(chunk)).zip(chunks.iter_mut());
            for (i, (((e, p), c), scratch)) in parts.enumerate() {
                round.rollout_chunk(first + i, e, p, c, scratch);
            }
        };
        let (mut eps, mut pert, mut costs, mut chunks) =
            (&mut self.noise_buf[..], &mut self.perturbed[..], &mut self.costs[..], &mut self.chunks[..]);
        if threads == 1 {
            run(0, eps, pert, costs, chunks);
        } else {
            rayon::in_place_scope(|scope| {
                let mut first = 0;
                let mut own = None;
                for g in 0..threads {
                    let n_c = per_group.min(chunks.len());
                    let n_s = (n_c * chunk).min(costs.len());
                    let (ch, ct) = std::mem::take(&mut chunks).split_at_mut(n_c);
                    let (eh, et) = std::mem::take(&mut eps).split_at_mut(n_s * t * nu);
                    let (ph, pt) = std::mem::take(&mut pert).split_at_mut(n_s * t * nu);
                    let (cth, ctt) = std::mem::take(&mut costs).split_at_mut(n_s);
                    (chunks, eps, pert, costs) = (ct, et, pt, ctt);
                    let start = first;
                    first += n_c;
                    if g == 0 {
                        own = Some((start, eh, ph, cth, ch));
                    } else if n_c > 0 {
                        scope.spawn(move |_| run(start, eh, ph, cth, ch));
                    }
                }
                if let Some((start, eh, ph, cth, ch)) = own {
                    run(start, eh, ph, cth, ch);
                }
            });
        }
        self.iteration += 1;

        // Weights w_k = exp(−(S_k − min S)/λ)/η.
        let lambda = self.params.lambda;
        let min = self.costs.iter().copied().filter(|c| c.is_finite()).fold(f32::INFINITY, f32::min);
        if !min.is_finite() {
            return Err(Error::NonFiniteCost { samples: self.params.samples });
        }
        let mut eta = 0.0f64;
        for (w, &c) in self.weights.iter_mut().zip(&self.costs) {
            *w = if c.is_finite() { (-(c - min) / lambda).exp() } else { 0.0 };
            eta += f64::from(*w);
        }
        let inv_eta = (1.0 / eta) as f32;
        // U ← clamp(U + Σ_k w_k ε_k).
        let len = t * nu;
        for (w, eps) in self.weights.iter_mut().zip(self.noise_buf.chunks_exact(len)) {
            *w *= inv_eta;
            if *w > 0.0 {
                for (u, e) in self.nominal.iter_mut().zip(eps) {
                    *u += *w * e;
                }
            }
        }
        if let Some(b) = &self.params.bounds {
            for row in self.nominal.chunks_exact_mut(nu) {
                for i in 0..nu {
                    row[i] = row[i].clamp(b.lower[i], b.upper[i]);
                }
            }
        }
        Ok(())
    }

    /// The current nominal sequence `U` (row-major `T × nu`).
    pub fn nominal(&self) -> &[f32] {
        &self.nominal
    }

    /// Replaces the nominal sequence (clamped to the bounds).
    pub fn set_nominal(&mut self, nominal: &[f32]) -> Result<()> {
        check_len("nominal", nominal.len(), self.nominal.len())?;
        if nominal.iter().any(|x| !x.is_finite()) {
            return Err(invalid("nominal", "must be finite"));
        }
        self.nominal.copy_from_slice(nominal);
        if let Some(b) = &self.params.bounds {
            let nu = self.nu;
            for row in self.nominal.chunks_exact_mut(nu) {
                for i in 0..nu {
                    row[i] = row[i].clamp(b.lower[i], b.upper[i]);
                }
            }
        }
        Ok(())
    }

    /// Resets the nominal sequence to `u_init` and the random streams to their
    /// start, so the next commands repeat those of a fresh planner.
    pub fn reset(&mut self) {
        for row in self.nominal.chunks_exact_mut(self.nu) {
            row.copy_from_slice(&self.u_init);
        }
        self.iteration = 0;
    }

    /// The perturbed action sequences `v_k` of the last round (row-major `K × T × nu`).
    pub fn sampled_actions(&self) -> &[f32] {
        &self.perturbed
    }
    /// The clamped noise `ε_k = v_k − U` of the last round (row-major `K × T × nu`).
    pub fn sampled_noise(&self) -> &[f32] {
        &self.noise_buf
    }
    /// The sample costs `S_k` of the last round.
    pub fn costs(&self) -> &[f32] {
        &self.costs
    }
    /// The normalised weights `w_k` of the last round.
    pub fn weights(&self) -> &[f32] {
        &self.weights
    }
    /// The parameters.
    pub fn params(&self) -> &MppiParams {
        &self.params
    }
    /// The dynamics.
    pub fn dynamics(&self) -> &D {
        &self.dynamics
    }
    /// The cost.
    pub fn cost(&self) -> &C {
        &self.cost
    }
}

impl<D: BatchDynamics, C: BatchCost> Round<'_, D, C> {
    /// Samples, rolls out and scores the samples of chunk `index`.
    fn rollout_chunk(
        &self,
        index: usize,
        eps: &mut [f32],
        pert: &mut [f32],
        costs: &mut [f32],
        scratch: &mut Chunk<D::Workspace>,
    ) {
        let (nx, nu) = (self.nx, self.nu);
        let p = self.params;
        let (k_total, t_len, m) = (p.samples, p.horizon, p.rollouts_per_sample);
        let len = t_len * nu;
        let first = index * p.chunk_size;
        let n = costs.len();
        let seed = splitmix(p.seed ^ splitmix(self.iteration.wrapping_add(splitmix(index as u64))));
        let mut block_rng = BlockRng::seed_from_u64(seed);
        let null_index = if p.sample_null_action { Some(k_total - 1) } else { None };
        let nominal_index = if p.sample_nominal { Some(k_total - 1 - usize::from(p.sample_null_action)) } else { None };

        // 1. Sample, clamp, and keep the clamped noise.
        // The same draws as `sample_batch(&mut PlannerRng::seed_from_u64(seed), ..)`.
        self.noise.sample_batch_with(|bits| block_rng.fill(bits), n, &mut scratch.noise_scratch, eps);
        let mut rng = block_rng.into_rng();
        for i in 0..n {
            let k = first + i;
            let e = &mut eps[i * len..(i + 1) * len];
            let v = &mut pert[i * len..(i + 1) * len];
            let bounds = self.lower.iter().zip(self.upper);
            if Some(k) == null_index || Some(k) == nominal_index {
                if Some(k) == null_index {
                    v.fill(0.0);
                } else {
                    v.copy_from_slice(self.nominal);
                }
                for (((vj, ej), (lo, hi)), uj) in v.iter_mut().zip(e.iter_mut()).zip(bounds).zip(self.nominal) {
                    let x = vj.max(*lo).min(*hi);
                    *vj = x;
                    *ej = x - uj;
                }
            } else {
                // v = clamp(U + ε), ε ← v − U, element-wise (vectorises).
                for (((vj, ej), (lo, hi)), uj) in v.iter_mut().zip(e.iter_mut()).zip(bounds).zip(self.nominal) {
                    let x = (uj + *ej).max(*lo).min(*hi);
                    *vj = x;
                    *ej = x - uj;
                }
            }
        }
        // The action cost λ Σ_t U_tᵀ Σ⁻¹ ε_t = Σ_j g_j ε_j, summed in order j
        // for each sample; LANES samples at a time so that their sums are
        // independent chains (same additions, same order as one at a time).
        action_costs(&eps[..n * len], self.action_cost_weights, costs);
        // The same actions time-major, so each step reads one contiguous block.
        time_major(&pert[..n * len], n, nu, &mut scratch.actions_by_time[..n * len]);

        // 2. Roll out every sample M times.
        let rows = n * m;
        let states = &mut scratch.states[..rows * nx];
        for row in states.chunks_exact_mut(nx) {
            for (x, x0) in row.iter_mut().zip(self.state) {
                *x = *x0;
            }
        }
        scratch.rollout_cost[..rows].fill(0.0);
        for t in 0..t_len {
            let step_actions = &scratch.actions_by_time[t * n * nu..(t + 1) * n * nu];
            let actions: &[f32] = if m == 1 {
                step_actions
            } else {
                let actions = &mut scratch.actions[..rows * nu];
                for (u, rep) in step_actions.chunks_exact(nu).zip(actions.chunks_exact_mut(m * nu)) {
                    for row in rep.chunks_exact_mut(nu) {
                        row.copy_from_slice(u);
                    }
                }
                &scratch.actions[..rows * nu]
            };
            self.dynamics.step(
                &mut scratch.workspace,
                &scratch.states[..rows * nx],
                actions,
                t,
                &mut rng,
                &mut scratch.next[..rows * nx],
            );
            self.cost.running(&scratch.next[..rows * nx], actions, t, &mut scratch.step_cost[..rows]);
            for (acc, c) in scratch.rollout_cost[..rows].iter_mut().zip(&scratch.step_cost[..rows]) {
                *acc += c;
            }
            std::mem::swap(&mut scratch.states, &mut scratch.next);
        }
        self.cost.terminal(&scratch.states[..rows * nx], &mut scratch.step_cost[..rows]);
        for (acc, c) in scratch.rollout_cost[..rows].iter_mut().zip(&scratch.step_cost[..rows]) {
            *acc += c;
        }

        // Mean and variance over the M rollouts of each sample.
        for (i, cost) in costs.iter_mut().enumerate() {
            let rc = &scratch.rollout_cost[i * m..(i + 1) * m];
            let mean = rc.iter().sum::<f32>() / m as f32;
            let mut total = *cost + mean;
            if m > 1 && p.rollout_var_cost > 0.0 {
                let var = rc.iter().map(|c| (c - mean) * (c - mean)).sum::<f32>() / m as f32;
                total += p.rollout_var_cost * var;
            }
            *cost = if total.is_nan() { f32::INFINITY } else { total };
        }
    }
}

/// `costs[i] = Σ_j g_j ε_{i,j}` for the rows `ε_i` of `eps` (row length
/// `g.len()`), each sum taken in the order `j = 0, 1, …` from `0.0`.
/// `LANES` rows run side by side so that their (serial) sums overlap.
fn action_costs(eps: &[f32], g: &[f32], costs: &mut [f32]) {
    const LANES: usize = 8;
    let len = g.len();
    if len == 0 {
        costs.fill(0.0);
        return;
    }
    let mut blocks = eps.chunks_exact(LANES * len);
    let mut out = costs.chunks_exact_mut(LANES);
    for (block, out) in (&mut blocks).zip(&mut out) {
        let mut acc = [0.0f32; LANES];
        for (j, gj) in g.iter().enumerate() {
            for (l, a) in acc.iter_mut().enumerate() {
                *a += gj * block[l * len + j];
            }
        }
        out.copy_from_slice(&acc);
    }
    for (row, c) in blocks.remainder().chunks_exact(len).zip(out.into_remainder()) {
        let mut acc = 0.0f32;
        for (gj, ej) in g.iter().zip(row) {
            acc += gj * ej;
        }
        *c = acc;
    }
}

/// Reorders `n` sequences of `T` rows of width `nu` (row-major `n × T × nu`)
/// into `T × n × nu` in `out`; the common small widths get a fixed-size copy.
fn time_major(seqs: &[f32], n: usize, nu: usize, out: &mut [f32]) {
    match nu {
        1 => time_major_fixed::<1>(seqs, n, out),
        2 => time_major_fixed::<2>(seqs, n, out),
        3 => time_major_fixed::<3>(seqs, n, out),
        4 => time_major_fixed::<4>(seqs, n, out),
        _ => {
            let len = seqs.len().checked_div(n).unwrap_or(0);
            for (i, seq) in seqs.chunks_exact(len.max(1)).enumerate() {
                for (t, src) in seq.chunks_exact(nu.max(1)).enumerate() {
                    out[(t * n + i) * nu..(t * n + i + 1) * nu].copy_from_slice(src);
                }
            }
        }
    }
}

fn time_major_fixed<const NU: usize>(seqs: &[f32], n: usize, out: &mut [f32]) {
    let (seqs, _) = seqs.as_chunks::<NU>();
    let (out, _) = out.as_chunks_mut::<NU>();
    let t_len = seqs.len().checked_div(n).unwrap_or(0);
    for (i, seq) in seqs.chunks_exact(t_len.max(1)).enumerate() {
        for (t, src) in seq.iter().enumerate() {
            out[t * n + i] = *src;
        }
    }
}
