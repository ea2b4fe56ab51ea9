//! Writes the Rust side of the Python binding's golden test:
//! `tests/data/golden/*.npy`, the core's results on the synthetic tabletop,
//! computed here with `d3fields-core` alone (no Python), with the scalar
//! instruction set so that the numbers do not depend on the CPU.
//!
//! `tests/test_field.py::test_golden_*` (and `tests/test_mesh.py`, the
//! `mesh_*` files) builds the same scene through the
//! binding and requires the same numbers, bit for bit. Regenerate after a
//! change of the core's numerics:
//!
//! ```text
//! cargo run -p d3fields-py --example golden -- crates/d3fields-py/tests/data/golden
//! ```

#[path = "support/npy.rs"]
mod npy;

use std::path::PathBuf;

use npy::{bools, f32s, u16s, u32s};

use d3fields_core::mesh::{MarchingCubes, MeshParams, VertexAttributes, VertexOutputs};
use d3fields_core::synthetic::{RenderSpec, Tabletop, corner_cameras};
use d3fields_core::{Cotangents, Field, FieldParams, Grid, QueryOutputs, SimdLevel};

/// The scene, shared with the Python test (keep them in step).
const CHANNELS: usize = 8;
const SEED: u64 = 7;
const WIDTH: usize = 80;
const HEIGHT: usize = 60;
const FOCAL: f64 = 75.0;
const DISTANCE: f64 = 0.8;
const HEIGHT_M: f64 = 0.6;
const GRID_ROWS: usize = 6;
const GRID_COLS: usize = 8;
const BOUNDS_MIN: [f32; 3] = [-0.3, -0.3, -0.05];
const BOUNDS_MAX: [f32; 3] = [0.3, 0.3, 0.15];
const STEP: f32 = 0.025;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out: PathBuf =
        std::env::args().nth(1).map(PathBuf::from).unwrap_or_else(|| "crates/d3fields-py/tests/data/golden".into());
    std::fs::create_dir_all(&out)?;
    let scene = Tabletop::new(CHANNELS, SEED);
    let spec = RenderSpec { grid_rows: GRID_ROWS, grid_cols: GRID_COLS, color: true };
    let views = corner_cameras(WIDTH, HEIGHT, FOCAL, DISTANCE, HEIGHT_M)?
        .iter()
        .map(|c| scene.render(c, &spec))
        .collect::<Result<Vec<_>, _>>()?;
    let field = Field::new(views, FieldParams::default())?.with_simd(SimdLevel::Scalar);
    let points = Grid::new(BOUNDS_MIN, BOUNDS_MAX, STEP)?.points();
    let n = points.len();
    let (c, m) = (field.channels(), field.instances());
    let s = field.query(&points, None, QueryOutputs { features: true, masks: true, color: true })?;
    // Upstream gradients: fixed, simple, non-zero everywhere.
    let grad_d: Vec<f32> = (0..n).map(|i| 1.0 + (i % 7) as f32 * 0.125).collect();
    let grad_f: Vec<f32> = (0..n * c).map(|i| ((i % 5) as f32 - 2.0) * 0.25).collect();
    let grad_p: Vec<f32> = (0..n * m).map(|i| ((i % 3) as f32 - 1.0) * 0.5).collect();
    let grad_x = field.backward(&points, Cotangents { grad_d: &grad_d, grad_f: &grad_f, grad_p: &grad_p })?;

    f32s(&out.join("points.npy"), &[n, 3], points.as_flattened())?;
    f32s(&out.join("d.npy"), &[n], &s.d)?;
    bools(&out.join("valid.npy"), &[n], &s.valid)?;
    f32s(&out.join("features.npy"), &[n, c], s.features.as_deref().unwrap_or_default())?;
    f32s(&out.join("masks.npy"), &[n, m], s.masks.as_deref().unwrap_or_default())?;
    f32s(&out.join("color.npy"), &[n, 3], s.color.as_deref().unwrap_or_default())?;
    f32s(&out.join("grad_d.npy"), &[n], &grad_d)?;
    f32s(&out.join("grad_f.npy"), &[n, c], &grad_f)?;
    f32s(&out.join("grad_p.npy"), &[n, m], &grad_p)?;
    f32s(&out.join("grad_x.npy"), &[n, 3], grad_x.as_flattened())?;
    // The mesh of the same field on the same grid (`Field.mesh(GOLDEN_BOUNDS,
    // GOLDEN_STEP, dense=True)` in Python, default normals, features and masks).
    let grid = Grid::new(BOUNDS_MIN, BOUNDS_MAX, STEP)?;
    let mesh = MarchingCubes::new().extract(&grid, &s.d, &s.valid, &MeshParams::default())?;
    let a = VertexAttributes::evaluate(&field, &mesh, &VertexOutputs { color: false, ..VertexOutputs::default() })?;
    let v = mesh.num_vertices();
    f32s(&out.join("mesh_vertices.npy"), &[v, 3], mesh.positions_in_world.as_flattened())?;
    u32s(&out.join("mesh_faces.npy"), &[mesh.num_triangles(), 3], mesh.triangles.as_flattened())?;
    f32s(&out.join("mesh_normals.npy"), &[v, 3], a.normals_in_world.as_flattened())?;
    f32s(&out.join("mesh_features.npy"), &[v, c], &a.features)?;
    u16s(&out.join("mesh_instances.npy"), &[v], &a.instances)?;
    println!("mesh: {v} vertices, {} triangles", mesh.num_triangles());
    println!("{n} points, {} valid, written to {}", s.valid.iter().filter(|&&v| v).count(), out.display());
    Ok(())
}
