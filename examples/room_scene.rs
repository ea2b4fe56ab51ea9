//! Writes the room-scale synthetic scene in the reference layout, with the
//! true observed surface as a point sample, for reconstruction benchmarks.
//!
//! `cargo run --release --example room_scene -- OUT_DIR [--noise-free] [--far] [--seed N] [--samples N]`
//!
//! `cargo run --release --example room_scene -- --distances POINTS.npy OUT.npy [--long]`
//!
//! - default: the 4.4 × 4.2 × 2.6 m room seen by its five 640 × 480 cameras
//!   (`Room::cameras`), with the default sensor noise (σ(z) = 0.5 mm +
//!   0.5 mm/m²·z², 2 % dropout, 1 mm steps);
//! - `--far`: the 4 × 10.5 × 2.6 m room seen by the single camera looking down
//!   its length (readings to ≈ 10.35 m);
//! - `--noise-free`: exact depth (still rounded to millimetres by the PNG);
//! - `--seed N` (default 0): the descriptor function's and the noise's seed;
//!   the surface samples use `N + 1`;
//! - `--samples N` (default 200 000): how many surface samples to write.
//!
//! Writes frame `0` (`OUT_DIR/camera_<i>/{color,depth}/0.png`,
//! `camera_extrinsics.npy`, `camera_params.npy`) and
//! `OUT_DIR/surface_samples.npy`: `N × 3` float64 points drawn uniformly by
//! area on the solids' faces that some camera sees.
//!
//! `--distances POINTS.npy OUT.npy` writes nothing else: it reads an `N × 3`
//! float64 or float32 `.npy` (C order) of points and writes
//! `OUT.npy`, `N` float64: each point's exact unsigned distance to the true
//! surfaces of the room (`--long` or `--far`: the long room), from
//! [`Room::distance_to_surface`]. `benches/open3d_room.py` uses it to score
//! meshes against the truth.

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use d3fields_core::dataset::write_frame;
use d3fields_core::npy;
use d3fields_core::room::{DepthNoise, Room, RoomParams};

struct Args {
    out: std::path::PathBuf,
    /// `--distances POINTS OUT`: score points instead of writing a scene.
    distances: Option<(std::path::PathBuf, std::path::PathBuf)>,
    noise_free: bool,
    far: bool,
    seed: u64,
    samples: usize,
}

const USAGE: &str = "usage: room_scene OUT_DIR [--noise-free] [--far] [--seed N] [--samples N] \
                     | room_scene --distances POINTS.npy OUT.npy [--long]";

fn parse_args() -> Result<Args, String> {
    let (mut out, mut distances) = (None, None);
    let (mut noise_free, mut far, mut seed, mut samples) = (false, false, 0u64, 200_000usize);
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value; {USAGE}"));
        match a.as_str() {
            "--noise-free" => noise_free = true,
            "--far" | "--long" => far = true,
            "--distances" => {
                let points = value("--distances")?;
                let dest = value("--distances")?;
                distances = Some((points.into(), dest.into()));
            }
            "--seed" => {
                let v = value("--seed")?;
                seed = v.parse().map_err(|_| format!("--seed {v} is not a non-negative integer"))?;
            }
            "--samples" => {
                let v = value("--samples")?;
                samples = v.parse().map_err(|_| format!("--samples {v} is not a non-negative integer"))?;
            }
            "-h" | "--help" => return Err(USAGE.into()),
            s if s.starts_with('-') => return Err(format!("unknown option {s}; {USAGE}")),
            s if out.is_none() => out = Some(std::path::PathBuf::from(s)),
            s => return Err(format!("unexpected argument {s}; {USAGE}")),
        }
    }
    let out = match (out, &distances) {
        (Some(o), None) => o,
        (None, Some(_)) => std::path::PathBuf::new(),
        (Some(o), Some(_)) => {
            return Err(format!("OUT_DIR {} and --distances exclude each other; {USAGE}", o.display()));
        }
        (None, None) => return Err(format!("missing OUT_DIR; {USAGE}")),
    };
    Ok(Args { out, distances, noise_free, far, seed, samples })
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let args = parse_args()?;
    let base = if args.far { RoomParams::long() } else { RoomParams::default() };
    let room = Room::new(&RoomParams { seed: args.seed, ..base })?;
    if let Some((points, dest)) = &args.distances {
        return write_distances(&room, points, dest);
    }
    let cameras = if args.far { vec![room.far_camera(640, 480)?] } else { room.cameras(640, 480)? };
    let noise = if args.noise_free { DepthNoise::none() } else { DepthNoise::default() };

    let t = Instant::now();
    let views = room.views(&cameras, &noise, args.seed)?;
    let t_render = t.elapsed().as_secs_f64();
    let t = Instant::now();
    write_frame(&args.out, "0", &views)?;
    let t_write = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let samples = room.sample_observed_surface(&cameras, args.samples, args.seed.wrapping_add(1))?;
    let samples_path = args.out.join("surface_samples.npy");
    npy::write_f64(&samples_path, &[samples.len() as u64, 3], samples.as_flattened())?;
    let t_samples = t.elapsed().as_secs_f64();

    let [lx, ly, lz] = room.params().size_m;
    let depths: Vec<f32> = views.iter().flat_map(|v| v.depth_m().iter().copied()).filter(|z| *z > 0.0).collect();
    let valid = depths.len() as f64 / views.iter().map(|v| v.depth_m().len()).sum::<usize>() as f64;
    let max = depths.iter().copied().fold(0.0f32, f32::max);
    println!(
        "room {lx} x {ly} x {lz} m, {} view(s) 640x480, noise {}: rendered in {t_render:.2} s, written in {t_write:.2} s",
        views.len(),
        if args.noise_free { "none" } else { "default" },
    );
    println!("depth: {:.1} % valid pixels, deepest reading {max:.3} m", 100.0 * valid);
    println!("{} surface samples in {t_samples:.2} s -> {}", samples.len(), samples_path.display());
    println!("frame 0 -> {}", args.out.display());
    Ok(())
}

/// Reads `points` (`N × 3` float64 or float32 `.npy`), writes their distances to the room's surfaces to `dest`.
fn write_distances(room: &Room, points: &Path, dest: &Path) -> Result<(), Box<dyn std::error::Error>> {
    use rayon::prelude::*;
    let t = Instant::now();
    let (shape, xyz) = npy::read_floats(points)?;
    if !matches!(shape[..], [_, 3]) {
        return Err(format!("{}: shape {shape:?}, expected N x 3 points", points.display()).into());
    }
    let d: Vec<f64> = xyz.par_chunks(3).map(|p| room.distance_to_surface([p[0], p[1], p[2]])).collect();
    npy::write_f64(dest, &[d.len() as u64], &d)?;
    let [lx, ly, lz] = room.params().size_m;
    println!(
        "{} distances to the {lx} x {ly} x {lz} m room's surfaces in {:.2} s -> {}",
        d.len(),
        t.elapsed().as_secs_f64(),
        dest.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
