//! Mesh extraction on workload W1: marching cubes over the 200×175×55 grid
//! at 4 mm (1.925 M nodes) of the synthetic W1 tabletop's signed distance,
//! and the per-vertex attributes (normals from ∇d, descriptors, masks).
//!
//! Run: `cargo bench --bench mesh`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use d3fields_core::mesh::{MarchingCubes, Mesh, MeshParams, VertexAttributes, VertexOutputs};
use d3fields_core::synthetic::{w1_grid, w1_views};
use d3fields_core::{Field, FieldParams};

fn bench(c: &mut Criterion) {
    // Extraction only reads d and valid, so a small channel count suffices;
    // the attribute pass uses the same 64-channel field.
    let field = Field::new(w1_views(64, 0).expect("W1 views"), FieldParams::default()).expect("W1 field");
    let grid = w1_grid();
    let points = grid.points();
    let g = field.geometry(&points).expect("geometry");
    let params = MeshParams::default();
    let mut mc = MarchingCubes::new();
    let mut mesh = Mesh::default();
    mc.extract_into(&grid, &g.d, &g.valid, &params, &mut mesh).expect("extract");
    eprintln!(
        "W1 mesh: {} vertices, {} triangles; rayon threads: {}",
        mesh.num_vertices(),
        mesh.num_triangles(),
        rayon::current_num_threads()
    );

    let mut group = c.benchmark_group("W1 marching cubes (1.925 M nodes, 4 mm)");
    group.throughput(Throughput::Elements(grid.len() as u64));
    group.sample_size(30);
    group.bench_function("extract (reused workspace)", |b| {
        b.iter(|| mc.extract_into(&grid, &g.d, &g.valid, &params, &mut mesh).expect("extract"))
    });
    group.bench_function("extract (fresh workspace)", |b| {
        b.iter(|| MarchingCubes::new().extract(&grid, &g.d, &g.valid, &params).expect("extract"))
    });
    group.finish();

    let mut group = c.benchmark_group("W1 vertex attributes (C = 64)");
    group.throughput(Throughput::Elements(mesh.num_vertices() as u64));
    group.sample_size(10);
    let mut attrs = VertexAttributes::default();
    group.bench_function("normals + descriptors + masks + colour", |b| {
        b.iter(|| attrs.evaluate_into(&field, &mesh, &VertexOutputs::default()).expect("attributes"))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
