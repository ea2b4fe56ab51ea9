//! Benchmarks of d3fields-mppi.
//!
//! - `mppi/double_integrator_k500_t15`: one `Mppi::command` on the 2D double
//!   integrator (4 states, 2 controls), K = 500 samples, horizon T = 15.

use criterion::{Criterion, criterion_group, criterion_main};
use d3fields_mppi::{FnCost, FnDynamics, Mppi, MppiParams};
use std::hint::black_box;

fn double_integrator(c: &mut Criterion) {
    let dt = 0.1f32;
    let f = FnDynamics::new(4, 2, move |x: &[f32], u: &[f32], n: &mut [f32]| {
        n[0] = x[0] + dt * x[2] + 0.5 * dt * dt * u[0];
        n[1] = x[1] + dt * x[3] + 0.5 * dt * dt * u[1];
        n[2] = x[2] + dt * u[0];
        n[3] = x[3] + dt * u[1];
    });
    let cost = FnCost::new(4, 2, |x: &[f32], u: &[f32], _t: usize| {
        x[0] * x[0] + x[1] * x[1] + 0.1 * (x[2] * x[2] + x[3] * x[3]) + 0.05 * (u[0] * u[0] + u[1] * u[1])
    });
    let params = MppiParams { samples: 500, horizon: 15, lambda: 1.0, seed: 1, ..Default::default() };
    let mut mppi = match Mppi::new(f, cost, params) {
        Ok(m) => m,
        Err(e) => panic!("planner: {e}"),
    };
    let x = [1.0f32, -0.5, 0.0, 0.0];
    let mut group = c.benchmark_group("mppi");
    group.bench_function("double_integrator_k500_t15", |b| {
        b.iter(|| match mppi.command(black_box(&x)) {
            Ok(u) => black_box(u[0]),
            Err(e) => panic!("command: {e}"),
        })
    });
    group.finish();
}

criterion_group!(benches, double_integrator);
criterion_main!(benches);
