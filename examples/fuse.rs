//! Builds the synthetic W1 tabletop (4 × 480×640 views, 48×64×1024
//! descriptors), evaluates the field on the 1.925 M-point grid, describes the
//! near-surface points, and writes them as a PLY coloured by instance.
//!
//! `cargo run --release --example fuse [-- OUT_DIR]` (default `out/`).

use std::time::Instant;

use d3fields_core::synthetic::{label_color, w1_grid, w1_views};
use d3fields_core::{Field, FieldParams, QueryOutputs};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out_dir = std::env::args().nth(1).unwrap_or_else(|| "out".into());
    std::fs::create_dir_all(&out_dir)?;

    let t = Instant::now();
    let views = w1_views(1024, 0)?;
    let field = Field::new(views, FieldParams::default())?;
    println!(
        "scene: 4 views 480x640, descriptors 48x64x1024, rendered in {:.2} s (SIMD: {:?})",
        t.elapsed().as_secs_f64(),
        field.simd()
    );

    let grid = w1_grid();
    let points = grid.points();
    let t = Instant::now();
    let geometry = field.geometry(&points)?;
    let t_geometry = t.elapsed();
    let valid = geometry.valid.iter().filter(|v| **v).count();
    // Free space is truncated to d ≈ μ; keep points within 1 cm of the surface.
    let near: Vec<usize> = (0..points.len()).filter(|&i| geometry.valid[i] && geometry.d[i].abs() < 0.01).collect();
    println!(
        "geometry pass: {} points in {:.1} ms ({:.1} M points/s); {} valid, {} within 1 cm of the surface",
        points.len(),
        t_geometry.as_secs_f64() * 1e3,
        points.len() as f64 / t_geometry.as_secs_f64() * 1e-6,
        valid,
        near.len()
    );

    let t = Instant::now();
    let samples = field.query(&points, Some(&near), QueryOutputs { features: true, masks: true, color: true })?;
    let t_describe = t.elapsed();
    println!(
        "descriptor pass: {} points x {} channels + {} instance channels + colour in {:.1} ms",
        near.len(),
        field.channels(),
        field.instances(),
        t_describe.as_secs_f64() * 1e3
    );

    let masks = samples.masks.unwrap_or_default();
    let m = field.instances();
    let mut counts = vec![0usize; m];
    let colors: Vec<[u8; 3]> = (0..near.len())
        .map(|k| {
            let p = &masks[k * m..(k + 1) * m];
            let label = (0..m).max_by(|&a, &b| p[a].total_cmp(&p[b])).unwrap_or(0);
            counts[label] += 1;
            label_color(label as u16).map(|c| (c * 255.0) as u8)
        })
        .collect();
    println!("near-surface points per instance (0 = table): {counts:?}");
    let near_points: Vec<[f32; 3]> = near.iter().map(|&i| points[i]).collect();
    let path = std::path::Path::new(&out_dir).join("fuse_instances.ply");
    d3fields_core::ply::write_point_cloud(
        std::io::BufWriter::new(std::fs::File::create(&path)?),
        &near_points,
        &colors,
    )?;
    println!("wrote {}", path.display());
    Ok(())
}
