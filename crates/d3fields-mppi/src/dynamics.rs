//! The traits a planner needs from a model: batched dynamics and batched costs,
//! with closure adapters for the per-sample case.
//!
//! All batches are row-major: `B` states of dimension `nx` are one slice of
//! length `B·nx`, `B` actions of dimension `nu` one slice of length `B·nu`.

/// The random-number generator handed to rollouts (seeded by the planner).
pub type PlannerRng = rand_pcg::Pcg64Mcg;

/// [`PlannerRng`] with its state in view, for drawing many values at once:
/// the same stream as `PlannerRng::seed_from_u64(seed)` (PCG-64 MCG, XSL-RR
/// output), computed four draws at a time from jumped-ahead states so the
/// 128-bit multiplications overlap.
pub(crate) struct BlockRng {
    state: u128,
}

/// The multiplier of `rand_pcg`'s `Mcg128Xsl64` and its powers.
const MCG_MUL: u128 = 0x2360_ED05_1FC6_5DA4_4385_DF64_9FCC_F645;
const MCG_MUL2: u128 = MCG_MUL.wrapping_mul(MCG_MUL);
const MCG_MUL3: u128 = MCG_MUL2.wrapping_mul(MCG_MUL);
const MCG_MUL4: u128 = MCG_MUL2.wrapping_mul(MCG_MUL2);

#[inline(always)]
fn xsl_rr(state: u128) -> u64 {
    let rot = (state >> 122) as u32;
    (((state >> 64) as u64) ^ (state as u64)).rotate_right(rot)
}

impl BlockRng {
    /// The state `rand_core`'s default `seed_from_u64` gives `Mcg128Xsl64`:
    /// four PCG-32 outputs as the little-endian bytes of the 128-bit state,
    /// low bit set.
    pub(crate) fn seed_from_u64(mut seed: u64) -> Self {
        let mut pcg32 = || {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(11_634_580_027_462_260_723);
            let s = seed;
            let xorshifted = (((s >> 18) ^ s) >> 27) as u32;
            xorshifted.rotate_right((s >> 59) as u32)
        };
        let mut state = 0u128;
        for i in 0..4 {
            state |= u128::from(pcg32()) << (32 * i);
        }
        Self { state: state | 1 }
    }

    /// Fills `out` with the next `out.len()` draws (`next_u64` in turn).
    pub(crate) fn fill(&mut self, out: &mut [u64]) {
        let mut blocks = out.chunks_exact_mut(4);
        let s = self.state;
        let (mut s0, mut s1, mut s2, mut s3) =
            (s.wrapping_mul(MCG_MUL), s.wrapping_mul(MCG_MUL2), s.wrapping_mul(MCG_MUL3), s.wrapping_mul(MCG_MUL4));
        let mut last = s;
        for b in &mut blocks {
            b[0] = xsl_rr(s0);
            b[1] = xsl_rr(s1);
            b[2] = xsl_rr(s2);
            b[3] = xsl_rr(s3);
            last = s3;
            s0 = s0.wrapping_mul(MCG_MUL4);
            s1 = s1.wrapping_mul(MCG_MUL4);
            s2 = s2.wrapping_mul(MCG_MUL4);
            s3 = s3.wrapping_mul(MCG_MUL4);
        }
        let mut state = last;
        for b in blocks.into_remainder() {
            state = state.wrapping_mul(MCG_MUL);
            *b = xsl_rr(state);
        }
        self.state = state;
    }

    /// The generator continuing from here.
    pub(crate) fn into_rng(self) -> PlannerRng {
        PlannerRng::new(self.state)
    }
}

/// Batched discrete-time dynamics `x_{t+1} = f(x_t, u_t, t)` applied to `B`
/// independent rows at once. `B` varies between calls (the planner splits its
/// samples into chunks and runs chunks in parallel).
pub trait BatchDynamics: Sync {
    /// Scratch memory for one concurrent caller, made once and reused for every
    /// call (so stepping allocates nothing).
    type Workspace: Send;

    /// The state dimension `nx`.
    fn state_dim(&self) -> usize;
    /// The action dimension `nu`.
    fn action_dim(&self) -> usize;
    /// Makes a workspace good for batches of up to `max_batch` rows.
    fn workspace(&self, max_batch: usize) -> Self::Workspace;
    /// Advances `B = states.len() / nx` rows: `next[b] = f(states[b], actions[b], t)`.
    /// The planner guarantees `states.len() = next.len() = B·nx` and
    /// `actions.len() = B·nu`, `B ≤ max_batch`. Stochastic dynamics draw from `rng`.
    fn step(
        &self,
        workspace: &mut Self::Workspace,
        states: &[f32],
        actions: &[f32],
        t: usize,
        rng: &mut PlannerRng,
        next: &mut [f32],
    );
}

/// Batched costs: a running cost `c(x_{t+1}, u_t, t)` charged after each step on
/// the state it reaches, and a terminal cost `φ(x_T)`.
pub trait BatchCost: Sync {
    /// Writes `out[b] = c(states[b], actions[b], t)` for the `B = out.len()` rows.
    fn running(&self, states: &[f32], actions: &[f32], t: usize, out: &mut [f32]);
    /// Writes `out[b] = φ(states[b])`; zero by default.
    fn terminal(&self, states: &[f32], out: &mut [f32]) {
        let _ = states;
        out.fill(0.0);
    }
}

/// Deterministic per-sample dynamics from a closure `f(x, u, next)`.
#[derive(Clone, Debug)]
pub struct FnDynamics<F> {
    state_dim: usize,
    action_dim: usize,
    f: F,
}

impl<F> FnDynamics<F>
where
    F: Fn(&[f32], &[f32], &mut [f32]) + Sync,
{
    /// Wraps `f(x, u, next)` for states of dimension `state_dim` and actions of
    /// dimension `action_dim`.
    ///
    /// ```
    /// use d3fields_mppi::{BatchDynamics, FnDynamics};
    /// // x' = x + u in one dimension.
    /// let f = FnDynamics::new(1, 1, |x: &[f32], u: &[f32], n: &mut [f32]| n[0] = x[0] + u[0]);
    /// assert_eq!(f.state_dim(), 1);
    /// ```
    pub fn new(state_dim: usize, action_dim: usize, f: F) -> Self {
        Self { state_dim, action_dim, f }
    }
}

impl<F> BatchDynamics for FnDynamics<F>
where
    F: Fn(&[f32], &[f32], &mut [f32]) + Sync,
{
    type Workspace = ();

    fn state_dim(&self) -> usize {
        self.state_dim
    }
    fn action_dim(&self) -> usize {
        self.action_dim
    }
    fn workspace(&self, _max_batch: usize) -> Self::Workspace {}
    #[inline]
    fn step(
        &self,
        _workspace: &mut (),
        states: &[f32],
        actions: &[f32],
        _t: usize,
        _rng: &mut PlannerRng,
        next: &mut [f32],
    ) {
        let (nx, nu) = (self.state_dim.max(1), self.action_dim.max(1));
        for ((x, u), n) in states.chunks_exact(nx).zip(actions.chunks_exact(nu)).zip(next.chunks_exact_mut(nx)) {
            (self.f)(x, u, n);
        }
    }
}

/// The terminal cost used when none is given: zero.
pub type NoTerminal = fn(&[f32]) -> f32;

fn zero_terminal(_: &[f32]) -> f32 {
    0.0
}

/// Per-sample costs from closures: `running(x_{t+1}, u_t, t)` and
/// `terminal(x_T)`.
#[derive(Clone, Debug)]
pub struct FnCost<R, P = NoTerminal> {
    state_dim: usize,
    action_dim: usize,
    running: R,
    terminal: P,
}

impl<R> FnCost<R, NoTerminal>
where
    R: Fn(&[f32], &[f32], usize) -> f32 + Sync,
{
    /// Wraps a running cost `running(x, u, t)`; the terminal cost is zero until
    /// [`FnCost::with_terminal`] sets one.
    ///
    /// ```
    /// use d3fields_mppi::{BatchCost, FnCost};
    /// let c = FnCost::new(1, 1, |x: &[f32], u: &[f32], _t: usize| x[0] * x[0] + u[0] * u[0])
    ///     .with_terminal(|x: &[f32]| 10.0 * x[0] * x[0]);
    /// let mut out = [0.0; 2];
    /// c.running(&[1.0, 2.0], &[0.0, 1.0], 0, &mut out);
    /// assert_eq!(out, [1.0, 5.0]);
    /// ```
    pub fn new(state_dim: usize, action_dim: usize, running: R) -> Self {
        Self { state_dim, action_dim, running, terminal: zero_terminal }
    }
}

impl<R, P> FnCost<R, P> {
    /// Replaces the terminal cost by `terminal(x_T)`.
    pub fn with_terminal<P2>(self, terminal: P2) -> FnCost<R, P2>
    where
        P2: Fn(&[f32]) -> f32 + Sync,
    {
        FnCost { state_dim: self.state_dim, action_dim: self.action_dim, running: self.running, terminal }
    }
}

impl<R, P> BatchCost for FnCost<R, P>
where
    R: Fn(&[f32], &[f32], usize) -> f32 + Sync,
    P: Fn(&[f32]) -> f32 + Sync,
{
    #[inline]
    fn running(&self, states: &[f32], actions: &[f32], t: usize, out: &mut [f32]) {
        let (nx, nu) = (self.state_dim.max(1), self.action_dim.max(1));
        for ((x, u), o) in states.chunks_exact(nx).zip(actions.chunks_exact(nu)).zip(out.iter_mut()) {
            *o = (self.running)(x, u, t);
        }
    }
    #[inline]
    fn terminal(&self, states: &[f32], out: &mut [f32]) {
        let nx = self.state_dim.max(1);
        for (x, o) in states.chunks_exact(nx).zip(out.iter_mut()) {
            *o = (self.terminal)(x);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngCore, SeedableRng};

    /// `BlockRng` gives `PlannerRng`'s stream and hands over its state.
    #[test]
    fn block_rng_matches_planner_rng() {
        for seed in [0u64, 1, 7, 0xdead_beef, u64::MAX] {
            for n in [0usize, 1, 3, 4, 5, 17, 960] {
                let mut want = PlannerRng::seed_from_u64(seed);
                let expected: Vec<u64> = (0..n + 5).map(|_| want.next_u64()).collect();
                let mut block = BlockRng::seed_from_u64(seed);
                let mut got = vec![0u64; n];
                block.fill(&mut got);
                let mut rest = block.into_rng();
                got.extend((0..5).map(|_| rest.next_u64()));
                assert_eq!(got, expected, "seed {seed}, n {n}");
            }
        }
    }
}
