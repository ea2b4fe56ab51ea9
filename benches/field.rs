//! Workload W1 (the reference implementation's default visualisation
//! workload): 4 views of 480×640 depth, 48×64×1024 descriptor maps, a
//! 200×175×55 query grid at 4 mm (1.925 M points).
//!
//! (a) geometry pass over the grid (SIMD and scalar);
//! (b) descriptors + masks for 100 k near-surface points, f32 and f16 maps;
//! (c) forward + backward for 100 keypoints × 1024 channels.
//!
//! Run: `cargo bench --bench field`.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use d3fields_core::synthetic::{w1_grid, w1_views};
use d3fields_core::{Cotangents, Field, FieldParams, SimdLevel};

fn setup() -> (Field, Vec<[f32; 3]>) {
    let views = w1_views(1024, 0).expect("W1 views");
    let field = Field::new(views, FieldParams::default()).expect("W1 field");
    (field, w1_grid().points())
}

/// Evenly spaced valid points with |d| < μ/2, `n` of them (free space has d ≈ μ(1 − δ), so |d| < μ would keep it).
fn near_surface(field: &Field, grid: &[[f32; 3]], n: usize) -> Vec<[f32; 3]> {
    let g = field.geometry(grid).expect("geometry");
    let mu = field.params().mu as f32;
    let near: Vec<[f32; 3]> = grid
        .iter()
        .zip(g.d.iter().zip(&g.valid))
        .filter(|(_, (d, v))| **v && d.abs() < 0.5 * mu)
        .map(|(p, _)| *p)
        .collect();
    eprintln!("W1: {} of {} grid points are valid with |d| < mu/2", near.len(), grid.len());
    let stride = (near.len() / n).max(1);
    near.into_iter().step_by(stride).take(n).collect()
}

/// Multiply-adds of the descriptor pass: 4 corners × C per visible view.
fn descriptor_flops(field: &Field, points: &[[f32; 3]]) -> f64 {
    use d3fields_core::field::reference::view_term;
    let visible: usize = points
        .iter()
        .map(|p| {
            let x = [p[0] as f64, p[1] as f64, p[2] as f64];
            field.views().iter().filter(|v| view_term(v, field.params(), x).visible).count()
        })
        .sum();
    2.0 * (visible * 4 * field.channels()) as f64
}

fn bench(c: &mut Criterion) {
    let (field, grid) = setup();
    eprintln!("SIMD level detected: {:?}; rayon threads: {}", field.simd(), rayon::current_num_threads());

    let mut g = c.benchmark_group("W1 geometry pass (1.925 M points)");
    g.throughput(Throughput::Elements(grid.len() as u64));
    g.sample_size(20);
    let (mut d, mut valid) = (vec![0.0; grid.len()], vec![false; grid.len()]);
    for level in [SimdLevel::detect(), SimdLevel::Scalar] {
        let f = field.clone().with_simd(level);
        g.bench_function(BenchmarkId::from_parameter(format!("{level:?}")), |b| {
            b.iter(|| f.geometry_into(&grid, &mut d, &mut valid).expect("geometry"))
        });
    }
    g.finish();

    let points = near_surface(&field, &grid, 100_000);
    let flops = descriptor_flops(&field, &points);
    eprintln!("descriptor pass: {} points, {:.3} GFLOP per call (2 × multiply-adds)", points.len(), flops * 1e-9);
    let half =
        Field::new(field.views().iter().cloned().map(|v| v.with_f16_descriptors()).collect(), FieldParams::default())
            .expect("f16 field");
    let mut g = c.benchmark_group("W1 descriptors + masks (100 k near-surface points, C = 1024)");
    g.throughput(Throughput::Elements(points.len() as u64));
    g.sample_size(10);
    let mut feats = vec![0.0; points.len() * field.channels()];
    let mut masks = vec![0.0; points.len() * field.instances()];
    for (name, f) in [("f32 maps, f32 out", &field), ("f16 maps, f32 out", &half)] {
        g.bench_function(name, |b| {
            b.iter(|| f.describe_into(&points, &mut feats, &mut masks, &mut []).expect("describe"))
        });
    }
    let mut feats16 = vec![half::f16::ZERO; points.len() * field.channels()];
    for (name, f) in [("f32 maps, f16 out", &field), ("f16 maps, f16 out", &half)] {
        g.bench_function(name, |b| {
            b.iter(|| f.describe_into_f16(&points, &mut feats16, &mut masks, &mut []).expect("describe"))
        });
    }
    g.finish();

    let keypoints: Vec<[f32; 3]> = points.iter().step_by(points.len() / 100).take(100).copied().collect();
    let grad_f = vec![0.01f32; keypoints.len() * field.channels()];
    let mut g = c.benchmark_group("W1 tracking iteration (100 keypoints × 1024 channels)");
    g.throughput(Throughput::Elements(keypoints.len() as u64));
    // Preallocated workspaces, as the tracker uses them.
    let (mut d, mut valid) = (vec![0.0; keypoints.len()], vec![false; keypoints.len()]);
    let mut feats = vec![0.0; keypoints.len() * field.channels()];
    let mut grad_x = vec![[0.0; 3]; keypoints.len()];
    g.bench_function("forward + backward", |b| {
        b.iter(|| {
            field.geometry_into(&keypoints, &mut d, &mut valid).expect("geometry");
            field.describe_into(&keypoints, &mut feats, &mut [], &mut []).expect("describe");
            field
                .backward_into(&keypoints, Cotangents { grad_d: &d, grad_f: &grad_f, grad_p: &[] }, &mut grad_x)
                .expect("backward");
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
