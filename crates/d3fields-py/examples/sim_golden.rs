//! Writes the Rust side of the simulator binding's golden test:
//! `tests/data/sim_golden/*.npy`, a seeded `sim-rapier` scene rendered from
//! one low-resolution camera by the simulator crate alone (no Python).
//!
//! `tests/test_sim.py::test_render_matches_rust` builds the same scene and
//! camera through `d3fields.Sim` and requires the same arrays, bit for bit.
//! Regenerate after a change of the simulator's physics or renderer:
//!
//! ```text
//! cargo run -p d3fields-py --example sim_golden -- crates/d3fields-py/tests/data/sim_golden
//! ```

#[path = "support/npy.rs"]
mod npy;

use std::path::PathBuf;

use npy::{f32s, u16s};

use d3fields_core::Camera;
use nalgebra::{Point3, Vector3};
use sim_rapier::{
    Category, DepthNoise, DescriptorParams, ObjectSpec, RenderParams, Scene, SceneSpec, centred_intrinsics,
};

/// The scene and camera, shared with the Python test (keep them in step):
/// `Sim(seed=11, objects=[("box", 0.1, 0.15, 0.4), "shoe", "mug"])` and
/// `Camera.look_at(60, 60, 31.5, 23.5, 64, 48, EYE, (0, 0, 0))`.
const SEED: u64 = 11;
const WIDTH: usize = 64;
const HEIGHT: usize = 48;
const FOCAL: f64 = 60.0;
const EYE: [f64; 3] = [0.6, 0.45, 0.55];
const CHANNELS: usize = 8;
const GRID_ROWS: usize = 6;
const GRID_COLS: usize = 8;
/// The noisy rendering: `depth_noise_m`, `dropout`, `seed`.
const NOISE: (f64, f64, u64) = (0.002, 0.05, 5);

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out: PathBuf =
        std::env::args().nth(1).map(PathBuf::from).unwrap_or_else(|| "crates/d3fields-py/tests/data/sim_golden".into());
    std::fs::create_dir_all(&out)?;
    let objects = vec![
        ObjectSpec::at(Category::Box, 0.1, 0.15, 0.4),
        ObjectSpec::new(Category::Shoe),
        ObjectSpec::new(Category::Mug),
    ];
    let scene = Scene::new(&SceneSpec::with_objects(SEED, objects))?;
    let camera =
        Camera::look_at(centred_intrinsics(FOCAL, WIDTH, HEIGHT)?, Point3::from(EYE), Point3::origin(), Vector3::z())?;
    let params = RenderParams {
        descriptor: DescriptorParams { channels: CHANNELS, ..DescriptorParams::default() },
        grid_rows: GRID_ROWS,
        grid_cols: GRID_COLS,
        ..RenderParams::default()
    };
    let r = scene.render(&camera, &params)?;
    f32s(&out.join("depth.npy"), &[HEIGHT, WIDTH], &r.depth_m)?;
    u16s(&out.join("labels.npy"), &[HEIGHT, WIDTH], &r.labels)?;
    f32s(&out.join("rgb.npy"), &[HEIGHT, WIDTH, 3], &r.rgb)?;
    f32s(&out.join("features.npy"), &[GRID_ROWS, GRID_COLS, CHANNELS], &r.descriptors)?;

    let (sigma_m, dropout_probability, seed) = NOISE;
    let noisy = scene
        .render(&camera, &RenderParams { depth_noise: DepthNoise { sigma_m, dropout_probability, seed }, ..params })?;
    f32s(&out.join("depth_noisy.npy"), &[HEIGHT, WIDTH], &noisy.depth_m)?;

    let mut seen: Vec<u16> = r.labels.clone();
    seen.sort_unstable();
    seen.dedup();
    println!(
        "{} of {} pixels hit, labels {seen:?}, written to {}",
        r.depth_m.iter().filter(|&&d| d > 0.0).count(),
        r.depth_m.len(),
        out.display()
    );
    Ok(())
}
