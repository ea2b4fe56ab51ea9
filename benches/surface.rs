//! The surface of the field, sparse (blocks around the readings) against
//! dense (every node of the bounds' grid): bounds + allocation + geometry +
//! marching cubes, as `Surface::extract` runs them.
//!
//! - W1 (the 0.8 × 0.7 × 0.22 m tabletop, 4 views) at 4 mm, both paths.
//! - The room (4.4 × 4.2 × 2.6 m inside, 5 views 640×480 with sensor-like
//!   noise and dropout, `d3fields_core::room`) at 8 mm and 4 mm, sparse, in
//!   the data's bounds, μ = 3 steps (as `benches/open3d_room.py` gives Open3D).
//!
//! Run: `cargo bench --bench surface`; `D3FIELDS_SIMD=avx2` (or `scalar`)
//! caps the instruction set.

use criterion::{Criterion, criterion_group, criterion_main};
use d3fields_core::mesh::{Evaluation, Surface, SurfaceParams};
use d3fields_core::room::{DepthNoise, Room, RoomParams};
use d3fields_core::synthetic::{w1_grid, w1_views};
use d3fields_core::{Bounds, Field, FieldParams};

#[path = "common/simd_cap.rs"]
mod simd_cap;

fn report(name: &str, s: &Surface) {
    eprintln!(
        "{name}: {} nodes evaluated in {} blocks, {} vertices, {} triangles",
        s.nodes_evaluated,
        s.blocks,
        s.mesh.num_vertices(),
        s.mesh.num_triangles()
    );
}

fn bench(c: &mut Criterion) {
    let field = Field::new(w1_views(4, 0).expect("W1 views"), FieldParams::default())
        .expect("W1 field")
        .with_simd(simd_cap::level());
    let g = w1_grid();
    let max = std::array::from_fn(|a| g.min[a] + g.dims[a] as f32 * g.step);
    let bounds = Bounds::new(g.min, max).expect("W1 bounds");
    let sparse = SurfaceParams { step_m: 0.004, bounds: Some(bounds), ..Default::default() };
    let dense = SurfaceParams { evaluation: Evaluation::Dense, ..sparse };
    report("W1 sparse", &Surface::extract(&field, &sparse).expect("sparse"));
    report("W1 dense", &Surface::extract(&field, &dense).expect("dense"));
    eprintln!("SIMD level {:?}, rayon threads {}", field.simd(), rayon::current_num_threads());

    let mut group = c.benchmark_group("W1 surface, 4 mm");
    group.sample_size(20);
    group.bench_function("sparse", |b| b.iter(|| Surface::extract(&field, &sparse).expect("sparse")));
    group.bench_function("dense", |b| b.iter(|| Surface::extract(&field, &dense).expect("dense")));
    group.finish();

    let room = Room::new(&RoomParams { channels: 4, ..RoomParams::default() }).expect("room");
    let cameras = room.cameras(640, 480).expect("room cameras");
    let views = room.views(&cameras, &DepthNoise::default(), 0).expect("room views");
    let mut group = c.benchmark_group("room surface (5 views, noisy), sparse");
    group.sample_size(10);
    for step_m in [0.008f32, 0.004] {
        let mu = 3.0 * f64::from(step_m);
        let field = Field::new(views.clone(), FieldParams { mu, ..FieldParams::default() })
            .expect("room field")
            .with_simd(simd_cap::level());
        let params = SurfaceParams { step_m, ..Default::default() };
        report(&format!("room {} mm", step_m * 1e3), &Surface::extract(&field, &params).expect("room surface"));
        group.bench_function(format!("{} mm", step_m * 1e3), |b| {
            b.iter(|| Surface::extract(&field, &params).expect("room surface"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
