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
//!
//! # The roofline table (stderr, before criterion's runs)
//! The host's speed drifts, so each stage is compared with the roofline
//! measured in the same run (`benches/common/roofline.rs`): [`REPS`] rounds,
//! each measuring the FMA peak and the triad bandwidth and then timing every
//! stage once (after one untimed call; the field and the total from views
//! cloned just before, as criterion's rows); the table has the medians. A stage's bound is
//! `max(FLOPs / peak, bytes / bandwidth)` and its fraction `bound / time`.
//!
//! The counts come from the workload's sizes at run time (K views of `P`
//! pixels in all, `D` descriptor cells in all, C channels of `e` bytes, M
//! instance channels, `N` nodes evaluated, `B` blocks of a lattice of `L`
//! blocks, V vertices, T triangles, `F` fit rows, `S` candidates). An FMA is
//! 2 FLOPs; add, sub, mul, div, min, max, sqrt and exp 1 each; compares,
//! rounding, conversions and gathers 0. Bytes are what each step of a stage
//! must read and write at least: each of its inputs once and each of its
//! outputs once (repeated passes over an array may hit the cache and are not
//! counted). Views are counted as visible everywhere (the culling and
//! visibility tests skip work), so the FLOPs are upper bounds; so is the
//! geometry term's 42 on AVX-512, whose kernel shares `R₃·x` (37).
//!
//! * Geometry term, one view at one point: `R x + t` (9 FMA), `R₃·x` (2
//!   FMA, 1 mul), `1/z`, `u, v` (2 mul, 2 FMA), the ½ of the rounding (2),
//!   `d = r' − R₃·x`, the truncation `μ_i = max(μ, mu_0 + mu_2·z²)` and `−μ_i`
//!   (mul, FMA, max, sub: 5, computed whether or not a noise truncation is
//!   set), the clamp (2), the two sums (2): 42 ([`GEOMETRY_TERM_FLOPS`]);
//!   per point `d = Σ / (δ + Σv)`: 2.
//! * Descriptor term (`describe`): the same projection, `d`, and the weight
//!   `exp(min(μ − |d|, 0)/μ)`: 37; per point `1/(δ + Σv)`: 2; per view the
//!   bilinear corners and weights of a map (29) and `4 C` FMAs; per view the
//!   label corners and `p += w b` (33).
//! * 1 field: `r' − t_z` per pixel: `P` FLOPs; `8 P` bytes (depth in, relative
//!   depth out).
//! * 2a blocks: per pixel the clamp and the min/max of its tile's range: `4 P`
//!   FLOPs (the frustum marking is not counted); `4 P + L/8 + 12 B` bytes.
//! * 2b geometry pass: `N (37 K + 2)` FLOPs; `4 P + 5 N` bytes (depth, `d` and
//!   `valid`; the points are generated in L1).
//! * 2c marching cubes: per vertex `t = da/(da − db)` (3 sub + div), the clamp
//!   (2), the node (3 FMA) and `p += t·step` (2): `14 V` FLOPs; `6 N + 12 V +
//!   12 T` bytes (`d`, `valid`, the node flags, vertices, triangles).
//! * 3a PCA fit: the instance probabilities at `S` candidates
//!   (`S (37 K + 2 + 33 K)`; `S (12 + 4 M) + 6 P`), full descriptors at `F`
//!   rows (`F (37 K + 2 + K (29 + 8 C))`; `F (12 + 4 C) + 4 P` + the maps read
//!   once, at most `4 K C e` per row), the mean and centring (`2 F C`; `8 F
//!   C`: the rows in, the centred rows out), `q + 1` subspace passes of
//!   `Xᵀ(X Q)` with 8 columns (`32 F C` FLOPs each; `4 F C` bytes in all),
//!   the colours (`12 V`; `17 V`).
//! * 3b projection: `U f` on every cell, `6 D C` FLOPs; `D C e + 12 D` bytes.
//! * 4 vertex attributes (projected field, 3 channels): six geometry probes
//!   per vertex (`6 V (37 K + 2)`), the gradient and its normalisation (18 per
//!   vertex), and the descriptor pass at V points with 3 channels and masks
//!   (`V (37 K + 2 + K (29 + 24) + 33 K)`); bytes `24 V` (positions twice) `+
//!   12 V` (normals) `+ V (12 + 4 M + 2)` (features, masks, argmax) `+ 6 P +
//!   12 D` (depth, labels, projected maps).
//! * 3 vertex PCA = 3a + 3b + 4; the W1 total is compared with the sum of the
//!   bounds of 1, 2a, 2b, 2c, 3a, 3b and 4.

use std::time::Instant;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use d3fields_core::mesh::{
    BlockMarchingCubes, Evaluation, MeshParams, Surface, SurfaceParams, VertexAttributes, VertexOutputs, VertexPca,
    VertexPcaParams,
};
use d3fields_core::pca::{Pca, PcaParams, PcaSolver};
use d3fields_core::projection::Projection;
use d3fields_core::synthetic::{w1_grid, w1_views};
use d3fields_core::{BlockGrid, BlockParams, Bounds, DescriptorStorage, Field, FieldParams, View};

#[path = "common/simd_cap.rs"]
mod simd_cap;

#[path = "common/roofline.rs"]
mod roofline;

use roofline::{Roofline, STREAM_BYTES, Stream, Work, median};

/// Rounds of the roofline table (roofline + every stage once each).
const REPS: usize = 11;
/// FLOPs of one view's geometry term at one point (see the module documentation).
const GEOMETRY_TERM_FLOPS: f64 = 42.0;
/// FLOPs of one view's descriptor term at one point.
const DESCRIBE_TERM_FLOPS: f64 = 37.0;
/// FLOPs per view of a descriptor map's bilinear corners and weights.
const MAP_CORNER_FLOPS: f64 = 29.0;
/// FLOPs per view of the label corners and `p += w b`.
const LABEL_FLOPS: f64 = 33.0;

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

/// The workload's sizes, read at run time (names as in the module documentation).
struct Sizes {
    views: f64,
    pixels: f64,
    cells: f64,
    channels: f64,
    elem_bytes: f64,
    instances: f64,
    lattice_blocks: f64,
    blocks: f64,
    nodes: f64,
    vertices: f64,
    triangles: f64,
    fit_rows: f64,
    candidates: f64,
    /// Subspace passes `q + 1`.
    passes: f64,
}

impl Sizes {
    /// Descriptor-pass FLOPs per point with `channels` descriptor channels (0: none) and masks or not.
    fn describe_flops(&self, channels: f64, masks: bool) -> f64 {
        let k = self.views;
        let mut f = DESCRIBE_TERM_FLOPS * k + 2.0;
        if channels > 0.0 {
            f += k * (MAP_CORNER_FLOPS + 8.0 * channels);
        }
        if masks {
            f += k * LABEL_FLOPS;
        }
        f
    }

    fn geometry_flops(&self) -> f64 {
        GEOMETRY_TERM_FLOPS * self.views + 2.0
    }

    fn field(&self) -> Work {
        Work { flops: self.pixels, bytes: 8.0 * self.pixels }
    }

    fn blocks(&self) -> Work {
        Work { flops: 4.0 * self.pixels, bytes: 4.0 * self.pixels + self.lattice_blocks / 8.0 + 12.0 * self.blocks }
    }

    fn geometry(&self) -> Work {
        Work { flops: self.nodes * self.geometry_flops(), bytes: 4.0 * self.pixels + 5.0 * self.nodes }
    }

    fn marching_cubes(&self) -> Work {
        Work { flops: 14.0 * self.vertices, bytes: 6.0 * self.nodes + 12.0 * (self.vertices + self.triangles) }
    }

    fn pca_fit(&self) -> Work {
        let (s, f, c, m, p, v) =
            (self.candidates, self.fit_rows, self.channels, self.instances, self.pixels, self.vertices);
        let maps = self.cells * c * self.elem_bytes;
        let candidates = Work { flops: s * self.describe_flops(0.0, true), bytes: s * (12.0 + 4.0 * m) + 6.0 * p };
        let rows = Work {
            flops: f * self.describe_flops(c, false),
            bytes: f * (12.0 + 4.0 * c) + 4.0 * p + maps.min(f * 4.0 * self.views * c * self.elem_bytes),
        };
        let centre = Work { flops: 2.0 * f * c, bytes: 8.0 * f * c };
        let subspace = Work { flops: self.passes * 32.0 * f * c, bytes: 4.0 * f * c };
        let colours = Work { flops: 12.0 * v, bytes: 17.0 * v };
        candidates + rows + centre + subspace + colours
    }

    fn projection(&self) -> Work {
        Work {
            flops: 6.0 * self.cells * self.channels,
            bytes: self.cells * self.channels * self.elem_bytes + 12.0 * self.cells,
        }
    }

    fn attributes(&self) -> Work {
        let (v, m) = (self.vertices, self.instances);
        Work {
            flops: v * (6.0 * self.geometry_flops() + 18.0 + self.describe_flops(3.0, true)),
            bytes: v * (24.0 + 12.0 + 12.0 + 4.0 * m + 2.0) + 6.0 * self.pixels + 12.0 * self.cells,
        }
    }
}

/// Seconds of one call of `f`; the result is dropped outside the timed part.
fn time_once<T>(f: impl FnOnce() -> T) -> f64 {
    let start = Instant::now();
    let out = std::hint::black_box(f());
    let s = start.elapsed().as_secs_f64();
    drop(out);
    s
}

/// Seconds of one call of `f` after an untimed one (caches and the
/// allocator warm, as in criterion's `iter` loops).
fn time<T>(mut f: impl FnMut() -> T) -> f64 {
    drop(std::hint::black_box(f()));
    time_once(f)
}

/// The roofline table of W1's stages (see the module documentation), to stderr.
fn roofline_table(field: &Field, views: &[View], sparse: &SurfaceParams, s: &Surface, colored: &VertexPca) {
    let level = simd_cap::level();
    let bounds = sparse.bounds.expect("W1 bounds");
    let block_params = BlockParams {
        step_m: sparse.step_m,
        iso_m: sparse.iso_m,
        margin_steps: sparse.margin_steps,
        max_blocks: sparse.max_blocks,
    };
    let blocks = BlockGrid::around_readings(field, &bounds, &block_params).expect("blocks");
    let g = field.geometry_on_blocks(&blocks).expect("geometry");
    let mesh_params = MeshParams { iso_m: sparse.iso_m };
    let projection = Projection::pca(&colored.pca);
    let projected = field.project(&projection).expect("projection");
    let attribute_outputs = VertexOutputs { features: true, ..outputs() };
    let pca_params = VertexPcaParams::default();
    let elem_bytes = match field.views()[0].descriptors().storage() {
        DescriptorStorage::F32(_) => 4.0,
        DescriptorStorage::F16(_) => 2.0,
    };
    let passes = match pca_params.solver {
        PcaSolver::Subspace { iterations } => iterations as f64 + 1.0,
        PcaSolver::Exact => 0.0,
    };
    let z = Sizes {
        views: field.views().len() as f64,
        pixels: field
            .views()
            .iter()
            .map(|v| (v.camera().intrinsics().width * v.camera().intrinsics().height) as f64)
            .sum(),
        cells: field.views().iter().map(|v| (v.descriptors().rows() * v.descriptors().cols()) as f64).sum(),
        channels: field.channels() as f64,
        elem_bytes,
        instances: field.instances() as f64,
        lattice_blocks: blocks.block_dims().iter().product::<usize>() as f64,
        blocks: blocks.num_blocks() as f64,
        nodes: blocks.len() as f64,
        vertices: s.mesh.num_vertices() as f64,
        triangles: s.mesh.num_triangles() as f64,
        fit_rows: colored.fit_vertices.len() as f64,
        candidates: (4 * pca_params.fit_rows).min(s.mesh.num_vertices()) as f64,
        passes,
    };

    let mut stream = Stream::new(STREAM_BYTES);
    let mut peaks = Vec::new();
    let mut bandwidths = Vec::new();
    // Seconds per round: field, blocks, geometry, marching cubes, surface, vertex PCA, projection, attributes, total.
    let mut t: [Vec<f64>; 9] = Default::default();
    for _ in 0..REPS {
        let r = Roofline::measure(level, &mut stream, 1);
        peaks.push(r.flops_per_s);
        bandwidths.push(r.bytes_per_s);
        // A fresh field from views cloned just before, outside the timed part
        // (a caller hands them over), as criterion's `iter_batched` does: a
        // warm-up call would let the field reuse the pages of the one before.
        let v = views.to_vec();
        t[0].push(time_once(|| Field::new(v, FieldParams::default()).expect("field")));
        t[1].push(time(|| BlockGrid::around_readings(field, &bounds, &block_params).expect("blocks")));
        t[2].push(time(|| field.geometry_on_blocks(&blocks).expect("geometry")));
        t[3].push(time(|| BlockMarchingCubes::new().extract(&blocks, &g.d, &g.valid, &mesh_params).expect("mesh")));
        t[4].push(time(|| Surface::extract(field, sparse).expect("surface")));
        t[5].push(time(|| VertexPca::evaluate(field, &s.mesh, &outputs(), &pca_params).expect("pca")));
        t[6].push(time(|| field.project(&projection).expect("projection")));
        t[7].push(time(|| VertexAttributes::evaluate(&projected, &s.mesh, &attribute_outputs).expect("attributes")));
        let v = views.to_vec();
        t[8].push(time_once(|| representation(v, sparse)));
    }
    let roof = Roofline { flops_per_s: median(&peaks), bytes_per_s: median(&bandwidths) };
    let range = |x: &[f64]| {
        let lo = x.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = x.iter().copied().fold(0.0, f64::max);
        format!("{:.1}–{:.1}", lo / 1e9, hi / 1e9)
    };
    let m: Vec<f64> = t.iter().map(|x| median(x)).collect();
    let pca_fit_s = m[5] - m[6] - m[7];
    eprintln!(
        "\nW1 roofline, measured in this run ({REPS} rounds, medians): {:.1} GFLOP/s f32 FMA (range {}), \
         {:.1} GB/s triad (range {}); SIMD {level:?}, rayon threads {}",
        roof.flops_per_s / 1e9,
        range(&peaks),
        roof.bytes_per_s / 1e9,
        range(&bandwidths),
        rayon::current_num_threads()
    );
    let (w_field, w_blocks, w_geom, w_mc) = (z.field(), z.blocks(), z.geometry(), z.marching_cubes());
    let (w_fit, w_proj, w_attr) = (z.pca_fit(), z.projection(), z.attributes());
    let parts = [w_field, w_blocks, w_geom, w_mc, w_fit, w_proj, w_attr];
    let rows: [(&str, f64, Work, bool); 9] = [
        ("1 field", m[0], w_field, true),
        ("2a blocks", m[1], w_blocks, true),
        ("2b geometry pass", m[2], w_geom, true),
        ("2c marching cubes", m[3], w_mc, true),
        ("2 surface (2a + 2b + 2c, one call)", m[4], w_blocks + w_geom + w_mc, false),
        ("3a PCA fit (3 − 3b − 4)", pca_fit_s, w_fit, true),
        ("3b projection of the maps", m[6], w_proj, true),
        ("4 vertex attributes", m[7], w_attr, true),
        ("3 vertex PCA (3a + 3b + 4, one call)", m[5], w_fit + w_proj + w_attr, false),
    ];
    eprintln!(
        "{:<38} {:>10} {:>9} {:>9} {:>9} {:>10} {:>6}",
        "stage", "median ms", "GFLOP", "MB", "bound ms", "bound/time", "limit"
    );
    let mut missed = Vec::new();
    for (name, secs, w, stage) in rows {
        let bound = roof.bound_s(w);
        let limit = if w.flops / roof.flops_per_s >= w.bytes / roof.bytes_per_s { "FLOPs" } else { "bytes" };
        eprintln!(
            "{name:<38} {:>10.3} {:>9.4} {:>9.2} {:>9.4} {:>9.1} % {limit:>6}",
            secs * 1e3,
            w.flops / 1e9,
            w.bytes / 1e6,
            bound * 1e3,
            100.0 * bound / secs
        );
        if stage && bound / secs < 0.25 {
            missed.push(format!("{name} at {:.1} % ({:.1}× short of 25 %)", 100.0 * bound / secs, 0.25 * secs / bound));
        }
    }
    let sum_bounds: f64 = parts.iter().map(|&w| roof.bound_s(w)).sum();
    let total = parts.iter().fold(Work::default(), |a, &w| a + w);
    eprintln!(
        "{:<38} {:>10.3} {:>9.4} {:>9.2} {:>9.4} {:>9.1} %   (Σ of the 7 stage bounds; {:.1}× the sum)",
        "W1 total (representation)",
        m[8] * 1e3,
        total.flops / 1e9,
        total.bytes / 1e6,
        sum_bounds * 1e3,
        100.0 * sum_bounds / m[8],
        m[8] / sum_bounds
    );
    eprintln!(
        "targets (issue 37): every stage ≥ 25 % of its bound: {}; the total within 3× of Σ bounds: {}\n",
        if missed.is_empty() { "met".to_string() } else { format!("missed by {}", missed.join(", ")) },
        if m[8] <= 3.0 * sum_bounds {
            "met".to_string()
        } else {
            format!("missed ({:.1}×, {:.1}× over the target)", m[8] / sum_bounds, m[8] / (3.0 * sum_bounds))
        }
    );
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
    // Under `cargo bench` only (criterion's test mode runs each bench once).
    if std::env::args().any(|a| a == "--bench") {
        roofline_table(&field, &views, &sparse, &s, &colored);
    }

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
