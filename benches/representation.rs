//! The whole representation of workload W1 (4 views 480×640, 48×64×1024
//! descriptor maps, 5 instance channels), from views to a PCA-coloured mesh:
//!
//! 1. `Field::new` (per-view constants and depth images);
//! 2. the surface (`Surface::extract`: blocks around the readings, the
//!    geometry pass over them — the W1 box's 1.925 M-node grid — and
//!    marching cubes);
//! 3. `VertexPca::evaluate`: the PCA fitted on 4 096 vertices' full
//!    descriptors, then normals, instance probabilities, colour and the
//!    3 projected channels at every vertex, and the PCA colours.
//!
//! Also: the total with the dense grid, and the wide path it replaces
//! (every vertex's 1 024 channels, then the exact PCA on up to 20 000 of
//! them).
//!
//! Run: `cargo bench --bench representation`; `D3FIELDS_SIMD=avx2` (or
//! `scalar`) caps the instruction set.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use d3fields_core::mesh::{
    Evaluation, Surface, SurfaceParams, VertexAttributes, VertexOutputs, VertexPca, VertexPcaParams,
};
use d3fields_core::pca::{Pca, PcaParams};
use d3fields_core::synthetic::{w1_grid, w1_views};
use d3fields_core::{Bounds, Field, FieldParams, View};

#[path = "common/simd_cap.rs"]
mod simd_cap;

/// What the representation computes at the vertices besides the PCA
/// colours: normals and instance probabilities (no RGB colour).
fn outputs() -> VertexOutputs {
    VertexOutputs { color: false, ..VertexOutputs::default() }
}

/// Views → field → surface → PCA-coloured vertices.
fn representation(views: Vec<View>, surface: &SurfaceParams) -> (Surface, VertexPca) {
    let field = Field::new(views, FieldParams::default()).expect("field").with_simd(simd_cap::level());
    let s = Surface::extract(&field, surface).expect("surface");
    let colored = VertexPca::evaluate(&field, &s.mesh, &outputs(), &VertexPcaParams::default()).expect("pca");
    (s, colored)
}

fn bench(c: &mut Criterion) {
    let views = w1_views(1024, 0).expect("W1 views");
    let field = Field::new(views.clone(), FieldParams::default()).expect("field").with_simd(simd_cap::level());
    let g = w1_grid();
    let max = std::array::from_fn(|a| g.min[a] + g.dims[a] as f32 * g.step);
    let bounds = Bounds::new(g.min, max).expect("W1 bounds");
    let sparse = SurfaceParams { step_m: 0.004, bounds: Some(bounds), ..Default::default() };
    let dense = SurfaceParams { evaluation: Evaluation::Dense, ..sparse };
    let (s, colored) = representation(views.clone(), &sparse);
    eprintln!(
        "W1, C = {}, M = {}: {} nodes in {} blocks, {} vertices, {} triangles; PCA fitted on {} vertices; \
         SIMD {:?}, rayon threads {}",
        field.channels(),
        field.instances(),
        s.nodes_evaluated,
        s.blocks,
        s.mesh.num_vertices(),
        s.mesh.num_triangles(),
        colored.fit_vertices.len(),
        field.simd(),
        rayon::current_num_threads()
    );

    let mut group = c.benchmark_group("W1 representation (4 views, C = 1024, M = 5)");
    group.sample_size(20);
    // The views are cloned outside the timed part (a caller hands them over).
    group.bench_function("1 field", |b| {
        b.iter_batched(
            || views.clone(),
            |v| Field::new(v, FieldParams::default()).expect("field"),
            BatchSize::LargeInput,
        )
    });
    group.bench_function("2 surface (sparse)", |b| b.iter(|| Surface::extract(&field, &sparse).expect("surface")));
    group.bench_function("3 vertex PCA (fit + attributes + colours)", |b| {
        b.iter(|| VertexPca::evaluate(&field, &s.mesh, &outputs(), &VertexPcaParams::default()).expect("pca"))
    });
    // The subset's size against its cost: half the rows (see tests/core/projection.rs for the angles).
    let half_rows = VertexPcaParams { fit_rows: 2048, ..VertexPcaParams::default() };
    group.bench_function("3 vertex PCA, 2 048 fit rows", |b| {
        b.iter(|| VertexPca::evaluate(&field, &s.mesh, &outputs(), &half_rows).expect("pca"))
    });
    for (name, params) in [("total (sparse)", &sparse), ("total (dense grid)", &dense)] {
        group.bench_function(name, |b| {
            b.iter_batched(|| views.clone(), |v| representation(v, params), BatchSize::LargeInput)
        });
    }
    group.finish();

    let mut group = c.benchmark_group("W1 wide path (before): every vertex's 1024 channels");
    group.sample_size(10);
    group.bench_function("attributes + exact PCA on 20 000 rows + colours", |b| {
        b.iter(|| {
            let a = VertexAttributes::evaluate(&field, &s.mesh, &outputs()).expect("attributes");
            let pca = Pca::fit_foreground(&a.features, a.channels, &a.instances, &PcaParams::default()).expect("pca");
            pca.colors(&a.features, Some(&a.instances)).expect("colours")
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
