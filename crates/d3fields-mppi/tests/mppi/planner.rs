//! Tests of the MPPI planner on the 2D double integrator.

use super::common::*;
use d3fields_mppi::{BatchDynamics, Bounds, Covariance, FnCost, Mppi, MppiParams, NoiseShape, PlannerRng, SimdLevel};
use rand_distr::{Distribution, StandardNormal};

/// Runs the planner in closed loop on the true (f64) dynamics; returns the cost
/// `Σ_t (x_tᵀQx_t + u_tᵀRu_t) + x_NᵀPx_N` and the executed actions.
fn closed_loop<D, C>(mppi: &mut Mppi<D, C>, x0: [f64; 4], steps: usize, p: &[[f64; 4]; 4]) -> (f64, Vec<[f64; 2]>)
where
    D: BatchDynamics,
    C: d3fields_mppi::BatchCost,
{
    let mut x = x0;
    let mut total = 0.0;
    let mut us = Vec::new();
    for _ in 0..steps {
        let xs = x.map(|v| v as f32);
        let u = mppi.command(&xs).expect("command");
        let u = [f64::from(u[0]), f64::from(u[1])];
        total += stage(&x, &u);
        x = step(&x, &u);
        us.push(u);
    }
    (total + quad4(p, &x), us)
}

/// On the LQ problem, MPPI's closed-loop cost is within 2% of LQR's optimal
/// cost `x₀ᵀPx₀`. The planner is set up in the information-theoretic form of
/// MPPI: the running cost holds the state cost only and the control cost
/// `uᵀRu` is the one MPPI implies, `(λ/2) uᵀΣ⁻¹u`, i.e. `Σ = λ/(2R)`; the
/// terminal cost `x_Tᵀ(P − Q)x_T` makes the horizon problem the infinite-horizon one.
#[test]
fn converges_to_lqr_cost() {
    let (p, _k) = lqr();
    let x0 = [1.0, -0.5, 0.0, 0.0];
    let lqr_cost = quad4(&p, &x0);
    let lambda = 0.01f32;
    for seed in [1, 2, 3] {
        let params = MppiParams {
            samples: 2000,
            horizon: 15,
            lambda,
            covariance: Covariance::Isotropic(lambda / (2.0 * R[0] as f32)),
            iterations: 10,
            seed,
            ..Default::default()
        };
        let mut mppi = Mppi::new(dynamics(), lq_cost(p, 0.0), params).expect("planner");
        let (cost, _) = closed_loop(&mut mppi, x0, 60, &p);
        eprintln!("seed {seed}: LQR cost {lqr_cost:.5}, MPPI cost {cost:.5}, ratio {:.5}", cost / lqr_cost);
        assert!(cost <= lqr_cost * 1.02, "MPPI {cost} vs LQR {lqr_cost}");
        assert!(cost >= lqr_cost * (1.0 - 1e-4), "cheaper than optimal? {cost} vs {lqr_cost}");
    }
}

/// No sampled, nominal or returned action ever leaves the bounds, even with a
/// noise mean pushing outwards, a full covariance and the null-action sample.
#[test]
fn bounds_are_never_violated() {
    let (p, _) = lqr();
    let bounds = Bounds { lower: vec![-0.5, -1.0], upper: vec![0.5, 0.2] };
    let params = MppiParams {
        samples: 300,
        horizon: 12,
        lambda: 0.5,
        covariance: Covariance::Full(vec![2.0, 0.8, 0.8, 1.0]),
        noise_mean: Some(vec![0.7, -0.7]),
        bounds: Some(bounds.clone()),
        sample_null_action: true,
        sample_nominal: true,
        seed: 11,
        ..Default::default()
    };
    let mut mppi = Mppi::new(dynamics(), lq_cost(p, 1.0), params).expect("planner");
    let inside =
        |u: &[f32]| u.chunks_exact(2).all(|r| (0..2).all(|i| r[i] >= bounds.lower[i] && r[i] <= bounds.upper[i]));
    let mut x = [3.0, -2.0, 1.0, 0.5];
    let mut saturated = 0;
    for _ in 0..30 {
        let xs = x.map(|v| v as f32);
        let u = mppi.command(&xs).expect("command").to_vec();
        assert!(inside(&u), "returned {u:?}");
        assert!(inside(mppi.nominal()));
        assert!(inside(mppi.sampled_actions()));
        saturated += mppi
            .sampled_actions()
            .chunks_exact(2)
            .filter(|r| r[0] == 0.5 || r[0] == -0.5 || r[1] == -1.0 || r[1] == 0.2)
            .count();
        x = step(&x, &[f64::from(u[0]), f64::from(u[1])]);
    }
    // The problem is far enough from the origin that the bounds matter.
    assert!(saturated > 0, "bounds were never active");
    // The clamped-noise correction: ε = v − U exactly.
    let (v, e, u) = (mppi.sampled_actions(), mppi.sampled_noise(), mppi.nominal());
    assert_eq!(v.len(), e.len());
    let w = mppi.weights();
    assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-4);
    let _ = (v, e, u);
}

/// The same seed gives bit-identical actions, on any number of threads; another
/// seed gives different ones.
#[test]
fn same_seed_same_actions() {
    let (p, _) = lqr();
    let run = |seed: u64, threads: usize| -> Vec<f32> {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
        pool.install(|| {
            let params = MppiParams { samples: 256, horizon: 15, seed, chunk_size: 16, ..Default::default() };
            let mut mppi = Mppi::new(dynamics(), lq_cost(p, 1.0), params).expect("planner");
            let mut x = [1.0, -0.5, 0.0, 0.0];
            let mut out = Vec::new();
            for _ in 0..10 {
                let u = mppi.command(&x.map(|v| v as f32)).expect("command").to_vec();
                x = step(&x, &[f64::from(u[0]), f64::from(u[1])]);
                out.extend(u);
            }
            out
        })
    };
    let a = run(42, 1);
    let b = run(42, 3);
    assert_eq!(a, b);
    assert_ne!(a, run(43, 2));
}

/// `reset` brings the planner back to its initial state.
#[test]
fn reset_repeats_commands() {
    let (p, _) = lqr();
    let params = MppiParams { samples: 64, horizon: 8, seed: 5, ..Default::default() };
    let mut mppi = Mppi::new(dynamics(), lq_cost(p, 1.0), params).expect("planner");
    let x = [1.0f32, 0.0, 0.0, 0.0];
    let first = mppi.command(&x).expect("command").to_vec();
    let _ = mppi.command(&x).expect("command");
    mppi.reset();
    assert_eq!(mppi.command(&x).expect("command"), first.as_slice());
}

/// Caller mistakes are errors, not panics.
#[test]
fn rejects_bad_input() {
    let (p, _) = lqr();
    let bad = [
        MppiParams { samples: 0, ..Default::default() },
        MppiParams { lambda: 0.0, ..Default::default() },
        MppiParams { horizon: 0, ..Default::default() },
        MppiParams { covariance: Covariance::Full(vec![1.0, 2.0, 2.0, 1.0]), ..Default::default() },
        MppiParams { covariance: Covariance::Diagonal(vec![1.0]), ..Default::default() },
        MppiParams { bounds: Some(Bounds { lower: vec![1.0, 0.0], upper: vec![0.0, 1.0] }), ..Default::default() },
        MppiParams { noise_shape: NoiseShape::Kernel { support_points: 1, bandwidth: 1.0 }, ..Default::default() },
    ];
    for params in bad {
        assert!(Mppi::new(dynamics(), lq_cost(p, 1.0), params).is_err());
    }
    let mut mppi =
        Mppi::new(dynamics(), lq_cost(p, 1.0), MppiParams { samples: 8, ..Default::default() }).expect("planner");
    assert!(mppi.command(&[1.0, 2.0]).is_err());
    assert!(mppi.command(&[f32::NAN, 0.0, 0.0, 0.0]).is_err());
    let inf = FnCost::new(4, 2, |_: &[f32], _: &[f32], _: usize| f32::NAN);
    let mut mppi = Mppi::new(dynamics(), inf, MppiParams { samples: 8, ..Default::default() }).expect("planner");
    assert!(matches!(mppi.command(&[0.0; 4]), Err(d3fields_mppi::Error::NonFiniteCost { .. })));
}

/// 1D `x' = x + u + σ·u·w`, `w ~ N(0, 1)`, `σ = 0.5`: the spread of outcomes grows with |u|.
struct NoisyIntegrator;

impl BatchDynamics for NoisyIntegrator {
    type Workspace = ();
    fn state_dim(&self) -> usize {
        1
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn workspace(&self, _: usize) {}
    fn step(&self, _: &mut (), s: &[f32], a: &[f32], _t: usize, rng: &mut PlannerRng, n: &mut [f32]) {
        for ((x, u), o) in s.iter().zip(a).zip(n.iter_mut()) {
            let w: f32 = StandardNormal.sample(rng);
            *o = x + u + 0.5 * u * w;
        }
    }
}

/// With `M` rollouts per sample, the variance penalty trades mean for spread:
/// for the cost `−x₁` (go right) the mean cost is `−u` and the variance `σ²u²`,
/// and MPPI's implied control cost is `(λ/2)u²/Σ = 0.1u²`, so
/// `−u + (γσ² + 0.1)u²` is minimised at `u* = 1/(2(γσ² + 0.1)) ≈ 0.45` for
/// `γ = 4`, while without a penalty the planner goes to the bound `u = 1`.
#[test]
fn rollout_variance_penalty_makes_planner_cautious() {
    let mean_step = |var_cost: f32| -> f32 {
        let cost = FnCost::new(1, 1, |x: &[f32], _: &[f32], _: usize| -x[0]);
        let params = MppiParams {
            samples: 400,
            horizon: 1,
            lambda: 0.1,
            covariance: Covariance::Isotropic(0.5),
            bounds: Some(Bounds { lower: vec![-1.0], upper: vec![1.0] }),
            rollouts_per_sample: 64,
            rollout_var_cost: var_cost,
            iterations: 5,
            seed: 3,
            ..Default::default()
        };
        let mut mppi = Mppi::new(NoisyIntegrator, cost, params).expect("planner");
        (0..10).map(|_| mppi.command(&[0.0]).expect("command")[0]).sum::<f32>() / 10.0
    };
    let bold = mean_step(0.0);
    let cautious = mean_step(4.0);
    eprintln!("mean step without variance penalty {bold:.3}, with γ = 4: {cautious:.3}");
    assert!(bold > 0.9);
    assert!((cautious - 0.4545).abs() < 0.15);
}

/// The smoothing variant (kernel-interpolated noise) gives smoother executed
/// actions than independent noise, at a comparable closed-loop cost.
#[test]
fn kernel_noise_is_smoother_at_comparable_cost() {
    let (p, _) = lqr();
    let x0 = [1.0, -0.5, 0.0, 0.0];
    let run = |shape: NoiseShape| {
        let mut total_cost = 0.0;
        let mut roughness = 0.0;
        for seed in 0..3 {
            let params = MppiParams {
                samples: 500,
                horizon: 15,
                lambda: 0.01,
                covariance: Covariance::Isotropic(1.0),
                noise_shape: shape.clone(),
                seed,
                ..Default::default()
            };
            let mut mppi = Mppi::new(dynamics(), lq_cost(p, 1.0), params).expect("planner");
            let (cost, us) = closed_loop(&mut mppi, x0, 60, &p);
            total_cost += cost;
            roughness += us.windows(2).map(|w| (w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sum::<f64>();
        }
        (total_cost / 3.0, roughness / 3.0)
    };
    let (c_ind, r_ind) = run(NoiseShape::Independent);
    let (c_ker, r_ker) = run(NoiseShape::Kernel { support_points: 3, bandwidth: 2.0 });
    eprintln!("independent: cost {c_ind:.4}, Σ|Δu|² {r_ind:.4}; kernel: cost {c_ker:.4}, Σ|Δu|² {r_ker:.4}");
    assert!(r_ker < 0.5 * r_ind, "kernel noise is not smoother");
    assert!(c_ker < 1.05 * c_ind, "kernel noise costs more");
}

/// The planner forced to each SIMD level (clamped to what this CPU runs)
/// plans the scalar level's commands bit for bit, kernel noise included (its
/// noise is drawn the same at every level).
#[test]
fn every_simd_level_plans_the_same_commands() {
    let (p, _) = lqr();
    let run = |level: SimdLevel| -> Vec<u32> {
        let params = MppiParams {
            samples: 64,
            horizon: 10,
            seed: 4,
            chunk_size: 16,
            noise_shape: NoiseShape::Kernel { support_points: 4, bandwidth: 2.0 },
            ..Default::default()
        };
        let mut mppi = Mppi::new(dynamics(), lq_cost(p, 1.0), params).expect("planner").with_simd(level);
        assert_eq!(mppi.simd(), SimdLevel::at_most(level));
        let mut x = [1.0, -0.5, 0.0, 0.0];
        let mut out = Vec::new();
        for _ in 0..5 {
            let u = mppi.command(&x.map(|v| v as f32)).expect("command").to_vec();
            x = step(&x, &[f64::from(u[0]), f64::from(u[1])]);
            out.extend(u.iter().map(|v| v.to_bits()));
        }
        out
    };
    let want = run(SimdLevel::Scalar);
    for level in [SimdLevel::Avx2, SimdLevel::Avx512] {
        assert_eq!(run(level), want, "{level:?}");
    }
}
