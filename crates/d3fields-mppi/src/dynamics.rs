//! The traits a planner needs from a model: batched dynamics and batched costs,
//! with closure adapters for the per-sample case.
//!
//! All batches are row-major: `B` states of dimension `nx` are one slice of
//! length `B·nx`, `B` actions of dimension `nu` one slice of length `B·nu`.

/// The random-number generator handed to rollouts (seeded by the planner).
pub type PlannerRng = rand_pcg::Pcg64Mcg;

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
