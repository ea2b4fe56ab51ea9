//! Benchmarks of d3fields-mppi.
//!
//! - `mppi/double_integrator_k500_t15`: one `Mppi::command` on the 2D double
//!   integrator (4 states, 2 controls), K = 500 samples, horizon T = 15.
//! - `gnn/forward_k128`: one batched forward of the default network (H = 64,
//!   P = 3) over 128 scenes of 2 instances × 50 keypoints + 8 pusher nodes;
//!   the throughput is in FLOP/s (2 × the dense multiply-adds,
//!   `PropNet::multiply_adds`).
//! - `gnn/forward_k128_scalar`: the same forward with the network's kernels
//!   forced to `SimdLevel::Scalar` (`PropNet::with_simd`; the detected level
//!   is printed), as the project's benchmarks offer a forced lower level.
//! - `gnn/graph_build_k128`: building those 128 graphs (spatial hash, features).
//! - `mppi/gnn_k128_push5`: one MPPI planning iteration with the GNN: K = 128
//!   samples, horizon 1 push of exactly 5 sub-steps, 2 instances × 50 keypoints
//!   (two parallel chunks of 64 samples, each a batched single-threaded GNN call
//!   per sub-step).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use d3fields_mppi::{
    Activations, BatchDynamics, Bounds, Covariance, FnCost, FnDynamics, GraphBatch, GraphBuilder, GraphInput, Mppi,
    MppiParams, NetworkConfig, PropNet, PushDynamics, Record, RolloutParams, SimdLevel,
};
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

/// Two instances of 50 keypoints: 5 × 10 grids with 1 cm spacing, side by side.
fn two_instances() -> (Vec<f32>, Vec<u32>) {
    let mut pts = Vec::new();
    let mut ids = Vec::new();
    for inst in 0..2u32 {
        for i in 0..5 {
            for j in 0..10 {
                pts.extend_from_slice(&[0.01 * i as f32 + 0.06 * inst as f32, 0.01 * j as f32 - 0.045, 0.0]);
                ids.push(inst);
            }
        }
    }
    (pts, ids)
}

fn gnn(c: &mut Criterion) {
    let net = match PropNet::new(NetworkConfig::default(), 0) {
        Ok(n) => n,
        Err(e) => panic!("net: {e}"),
    };
    let (pts, ids) = two_instances();
    let scenes: Vec<GraphInput> = (0..128)
        .map(|k| GraphInput {
            objects: &pts,
            instance_ids: &ids,
            pusher: [-0.015, -0.04 + 0.0006 * k as f32, 0.0],
            pusher_displacement: [0.02, 0.0, 0.0],
        })
        .collect();
    let mut builder = match GraphBuilder::new(net.config().graph.clone()) {
        Ok(b) => b,
        Err(e) => panic!("builder: {e}"),
    };
    let mut batch = GraphBatch::default();
    if let Err(e) = builder.build(&scenes, &mut batch) {
        panic!("build: {e}");
    }
    let macs = net.multiply_adds(batch.num_nodes(), batch.num_edges());
    eprintln!(
        "gnn batch: {} nodes, {} edges, {:.3} G multiply-adds per forward ({} parameters); SIMD level {:?}",
        batch.num_nodes(),
        batch.num_edges(),
        macs as f64 * 1e-9,
        net.num_params(),
        net.simd()
    );
    let mut acts = Activations::new(Record::Inference);
    let mut group = c.benchmark_group("gnn");
    group.sample_size(20);
    group.throughput(Throughput::Elements(2 * macs));
    group.bench_function("forward_k128", |b| {
        b.iter(|| match net.forward(black_box(&batch), &mut acts) {
            Ok(out) => black_box(out[0]),
            Err(e) => panic!("forward: {e}"),
        })
    });
    let scalar_net = net.clone().with_simd(SimdLevel::Scalar);
    group.bench_function("forward_k128_scalar", |b| {
        b.iter(|| match scalar_net.forward(black_box(&batch), &mut acts) {
            Ok(out) => black_box(out[0]),
            Err(e) => panic!("forward: {e}"),
        })
    });
    group.throughput(Throughput::Elements(batch.num_nodes() as u64));
    group.bench_function("graph_build_k128", |b| {
        b.iter(|| match builder.build(black_box(&scenes), &mut batch) {
            Ok(()) => black_box(batch.num_edges()),
            Err(e) => panic!("build: {e}"),
        })
    });
    group.finish();

    // One MPPI iteration with the GNN; max_substeps = 5 and a tiny step length
    // make every sampled push exactly 5 sub-steps.
    let push = RolloutParams { step_length: 1e-3, max_substeps: 5, ..Default::default() };
    // Each rayon task (chunk of 64 samples) runs its own batched network calls
    // single-threaded: two chunks keep both cores busy without barriers.
    let mut planning_net = net.clone();
    planning_net.set_threads(1);
    let dynamics = match PushDynamics::new(planning_net, ids.clone(), push) {
        Ok(d) => d,
        Err(e) => panic!("dynamics: {e}"),
    };
    let nx = dynamics.state_dim();
    let cost = FnCost::new(nx, 4, |x: &[f32], _u: &[f32], _t: usize| {
        // Instance 0's centroid to (0.05, 0).
        let (mut cx, mut cy) = (0.0, 0.0);
        for p in x[..150].chunks_exact(3) {
            cx += p[0];
            cy += p[1];
        }
        (cx / 50.0 - 0.05).powi(2) + (cy / 50.0).powi(2)
    });
    let params = MppiParams {
        samples: 128,
        horizon: 1,
        lambda: 1e-3,
        covariance: Covariance::Isotropic(1e-4),
        bounds: Some(Bounds { lower: vec![-0.2; 4], upper: vec![0.2; 4] }),
        u_init: Some(vec![-0.015, 0.0, 0.085, 0.0]),
        chunk_size: 64,
        seed: 3,
        ..Default::default()
    };
    let mut mppi = match Mppi::new(dynamics, cost, params) {
        Ok(m) => m,
        Err(e) => panic!("planner: {e}"),
    };
    let mut group = c.benchmark_group("mppi");
    group.sample_size(10);
    group.bench_function("gnn_k128_push5", |b| {
        b.iter(|| match mppi.command(black_box(&pts)) {
            Ok(u) => black_box(u[0]),
            Err(e) => panic!("command: {e}"),
        })
    });
    group.finish();
}

criterion_group!(benches, double_integrator, gnn);
criterion_main!(benches);
