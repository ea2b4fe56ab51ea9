//! Shared test problems: the 2D double integrator and its LQR solution.

use d3fields_mppi::{FnCost, FnDynamics};

/// Time step of the double integrator.
pub const DT: f64 = 0.1;
/// State cost diagonal.
pub const Q: [f64; 4] = [1.0, 1.0, 0.1, 0.1];
/// Control cost diagonal.
pub const R: [f64; 2] = [0.05, 0.05];

/// `A` and `B` of `x' = A x + B u` for `x = (p, v) ∈ R⁴`, `u ∈ R²`.
pub fn ab() -> ([[f64; 4]; 4], [[f64; 2]; 4]) {
    let mut a = [[0.0; 4]; 4];
    for (i, row) in a.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    a[0][2] = DT;
    a[1][3] = DT;
    let mut b = [[0.0; 2]; 4];
    b[0][0] = 0.5 * DT * DT;
    b[1][1] = 0.5 * DT * DT;
    b[2][0] = DT;
    b[3][1] = DT;
    (a, b)
}

/// A closure step `(x, u, x_next)` as [`FnDynamics`] takes it.
pub trait StepFn: Fn(&[f32], &[f32], &mut [f32]) + Sync + Clone {}
impl<F: Fn(&[f32], &[f32], &mut [f32]) + Sync + Clone> StepFn for F {}

/// A closure stage cost `(x, u, t)` as [`FnCost`] takes it.
pub trait StageFn: Fn(&[f32], &[f32], usize) -> f32 + Sync + Clone {}
impl<F: Fn(&[f32], &[f32], usize) -> f32 + Sync + Clone> StageFn for F {}

/// A closure terminal cost `(x)` as [`FnCost`] takes it.
pub trait TerminalFn: Fn(&[f32]) -> f32 + Sync + Clone {}
impl<F: Fn(&[f32]) -> f32 + Sync + Clone> TerminalFn for F {}

/// The double integrator as closure dynamics.
pub fn dynamics() -> FnDynamics<impl StepFn> {
    let dt = DT as f32;
    FnDynamics::new(4, 2, move |x: &[f32], u: &[f32], n: &mut [f32]| {
        n[0] = x[0] + dt * x[2] + 0.5 * dt * dt * u[0];
        n[1] = x[1] + dt * x[3] + 0.5 * dt * dt * u[1];
        n[2] = x[2] + dt * u[0];
        n[3] = x[3] + dt * u[1];
    })
}

/// `xᵀ M x` for a 4×4 matrix.
pub fn quad4(m: &[[f64; 4]; 4], x: &[f64; 4]) -> f64 {
    let mut s = 0.0;
    for i in 0..4 {
        for j in 0..4 {
            s += x[i] * m[i][j] * x[j];
        }
    }
    s
}

/// Stage cost `xᵀQx + uᵀRu` in f64.
pub fn stage(x: &[f64; 4], u: &[f64; 2]) -> f64 {
    (0..4).map(|i| Q[i] * x[i] * x[i]).sum::<f64>() + (0..2).map(|i| R[i] * u[i] * u[i]).sum::<f64>()
}

/// One step of the true dynamics in f64.
pub fn step(x: &[f64; 4], u: &[f64; 2]) -> [f64; 4] {
    let (a, b) = ab();
    let mut n = [0.0; 4];
    for i in 0..4 {
        n[i] = (0..4).map(|j| a[i][j] * x[j]).sum::<f64>() + (0..2).map(|j| b[i][j] * u[j]).sum::<f64>();
    }
    n
}

/// The discrete algebraic Riccati solution `P` and gain `K` (`u = −K x`), by
/// value iteration.
pub fn lqr() -> ([[f64; 4]; 4], [[f64; 4]; 2]) {
    let (a, b) = ab();
    let mut p = [[0.0; 4]; 4];
    for i in 0..4 {
        p[i][i] = Q[i];
    }
    let mut k = [[0.0; 4]; 2];
    for _ in 0..20_000 {
        // K = (R + BᵀPB)⁻¹ BᵀPA
        let mut pb = [[0.0; 2]; 4];
        let mut pa = [[0.0; 4]; 4];
        for i in 0..4 {
            for j in 0..2 {
                pb[i][j] = (0..4).map(|l| p[i][l] * b[l][j]).sum();
            }
            for j in 0..4 {
                pa[i][j] = (0..4).map(|l| p[i][l] * a[l][j]).sum();
            }
        }
        let mut s = [[0.0; 2]; 2];
        let mut g = [[0.0; 4]; 2];
        for i in 0..2 {
            for j in 0..2 {
                s[i][j] = (0..4).map(|l| b[l][i] * pb[l][j]).sum::<f64>() + if i == j { R[i] } else { 0.0 };
            }
            for j in 0..4 {
                g[i][j] = (0..4).map(|l| b[l][i] * pa[l][j]).sum();
            }
        }
        let det = s[0][0] * s[1][1] - s[0][1] * s[1][0];
        let inv = [[s[1][1] / det, -s[0][1] / det], [-s[1][0] / det, s[0][0] / det]];
        for i in 0..2 {
            for j in 0..4 {
                k[i][j] = inv[i][0] * g[0][j] + inv[i][1] * g[1][j];
            }
        }
        // P = Q + Aᵀ P (A − B K)
        let mut abk = a;
        for i in 0..4 {
            for j in 0..4 {
                abk[i][j] -= b[i][0] * k[0][j] + b[i][1] * k[1][j];
            }
        }
        let mut np = [[0.0; 4]; 4];
        for i in 0..4 {
            for j in 0..4 {
                np[i][j] = (0..4).map(|l| a[l][i] * (0..4).map(|m| p[l][m] * abk[m][j]).sum::<f64>()).sum::<f64>()
                    + if i == j { Q[i] } else { 0.0 };
            }
        }
        p = np;
    }
    (p, k)
}

/// The quadratic cost with the terminal cost `xᵀ(P − Q)x`, so the horizon
/// problem equals the infinite-horizon one.
pub fn lq_cost(p: [[f64; 4]; 4], control_weight: f32) -> FnCost<impl StageFn, impl TerminalFn> {
    let q = Q.map(|v| v as f32);
    let r = R.map(|v| v as f32 * control_weight);
    let mut pq = [[0.0f32; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            pq[i][j] = (p[i][j] - if i == j { Q[i] } else { 0.0 }) as f32;
        }
    }
    FnCost::new(4, 2, move |x: &[f32], u: &[f32], _t: usize| {
        q[0] * x[0] * x[0]
            + q[1] * x[1] * x[1]
            + q[2] * x[2] * x[2]
            + q[3] * x[3] * x[3]
            + r[0] * u[0] * u[0]
            + r[1] * u[1] * u[1]
    })
    .with_terminal(move |x: &[f32]| {
        let mut s = 0.0;
        for i in 0..4 {
            for j in 0..4 {
                s += x[i] * pq[i][j] * x[j];
            }
        }
        s
    })
}
