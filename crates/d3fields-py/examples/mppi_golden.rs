//! Writes the Rust side of the planner binding's golden test:
//! `tests/data/mppi_golden/`, a seeded push-dynamics network (safetensors),
//! one push rolled out with it, and three MPPI commands with the goal cost —
//! computed by `d3fields-mppi` alone (no Python).
//!
//! `tests/test_mppi.py` loads the same network through
//! `d3fields.PushDynamics.load(path)`, builds the same `GoalCost` and
//! `PushPlanner` from the stored inputs and the constants below (keep them in
//! step), and requires the same arrays, bit for bit. Regenerate after a
//! change of the network, the graph or the planner:
//!
//! ```text
//! cargo run -p d3fields-py --example mppi_golden -- crates/d3fields-py/tests/data/mppi_golden
//! ```

#[path = "support/npy.rs"]
mod npy;

use std::path::PathBuf;

use d3fields_core::goal_cost::{GoalCost, GoalTerm};
use d3fields_core::{Camera, Intrinsics};
use d3fields_mppi::{
    BatchDynamics, Bounds, Covariance, GoalBatchCost, Mppi, MppiParams, NetworkConfig, PropNet, PushAction,
    PushDynamics, RolloutParams, checkpoint,
};
use nalgebra::{Matrix4, Point3};

/// The network: hidden width and seed.
const HIDDEN: usize = 16;
const NET_SEED: u64 = 5;
/// The push of `apply.npy`: start, end (m).
const PUSH: ([f32; 2], [f32; 2]) = ([-0.05, 0.0], [0.03, 0.01]);
/// The goal: instance 1's keypoints shifted by this (m).
const GOAL_SHIFT: [f32; 2] = [0.04, -0.01];
/// The reference camera: f (px), W × H, 1 m above the table looking down.
const FOCAL: f64 = 300.0;
const WIDTH: usize = 128;
const HEIGHT: usize = 96;
/// The planner (`PushPlanner(...)` keywords in the Python test).
const SAMPLES: usize = 64;
const HORIZON: usize = 2;
const LAMBDA: f32 = 50.0;
const NOISE_STD_M: f32 = 0.03;
const BOUND_M: f32 = 0.15;
const ITERATIONS: usize = 2;
const CHUNK: usize = 16;
const SEED: u64 = 7;
const RUNNING_WEIGHT: f32 = 0.5;
const TERMINAL_WEIGHT: f32 = 1.0;
const COMMANDS: usize = 3;

/// Two instances (ids 1 and 2) of 3 × 4 keypoints, 1.5 cm apart, 2 cm up.
fn keypoints() -> (Vec<f32>, Vec<u32>) {
    let (mut pts, mut ids) = (Vec::new(), Vec::new());
    for (id, origin) in [(1u32, [0.0f32, 0.0]), (2, [0.1, 0.05])] {
        for i in 0..3 {
            for j in 0..4 {
                pts.extend_from_slice(&[origin[0] + 0.015 * i as f32, origin[1] + 0.015 * j as f32, 0.02]);
                ids.push(id);
            }
        }
    }
    (pts, ids)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out: PathBuf = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| "crates/d3fields-py/tests/data/mppi_golden".into());
    std::fs::create_dir_all(&out)?;

    let mut net = PropNet::new(NetworkConfig { hidden: HIDDEN, ..Default::default() }, NET_SEED)?;
    checkpoint::save(&net, &out.join("net.safetensors"))?;
    // As the binding runs it: single-threaded network calls.
    net.set_threads(1);
    let (pts, ids) = keypoints();
    let n = ids.len();
    npy::f32s(&out.join("keypoints.npy"), &[n, 3], &pts)?;
    npy::u32s(&out.join("instance_ids.npy"), &[n], &ids)?;

    let dynamics = PushDynamics::new(net, ids.clone(), RolloutParams::default())?;
    let mut ws = dynamics.workspace(1);
    let mut pushed = pts.clone();
    dynamics.apply(&mut ws, &mut pushed, &PushAction { start: PUSH.0, end: PUSH.1 })?;
    npy::f32s(&out.join("apply.npy"), &[n, 3], &pushed)?;

    // Top-down camera: x right, y down (world −y), z forward (world −z).
    let mut world_to_camera = Matrix4::<f64>::identity();
    world_to_camera[(1, 1)] = -1.0;
    world_to_camera[(2, 2)] = -1.0;
    world_to_camera[(2, 3)] = 1.0;
    let camera = Camera::new(
        Intrinsics::new(FOCAL, FOCAL, (WIDTH as f64 - 1.0) / 2.0, (HEIGHT as f64 - 1.0) / 2.0, WIDTH, HEIGHT)?,
        world_to_camera,
    )?;
    npy::f64s(&out.join("world_to_camera.npy"), &[4, 4], world_to_camera.transpose().as_slice())?;
    let indices: Vec<usize> = (0..n).filter(|&i| ids[i] == 1).collect();
    let goal_px: Vec<[f32; 2]> = indices
        .iter()
        .map(|&i| {
            let p = Point3::new(
                (pts[3 * i] + GOAL_SHIFT[0]) as f64,
                (pts[3 * i + 1] + GOAL_SHIFT[1]) as f64,
                pts[3 * i + 2] as f64,
            );
            let (u, v, _) = camera.project(p);
            [u as f32, v as f32]
        })
        .collect();
    npy::u32s(&out.join("goal_indices.npy"), &[indices.len()], &indices.iter().map(|&i| i as u32).collect::<Vec<_>>())?;
    npy::f32s(&out.join("goal_px.npy"), &[indices.len(), 2], goal_px.as_flattened())?;
    let weights = vec![1.0f32; indices.len()];
    let goal = GoalCost::new(n, vec![GoalTerm { camera, keypoint_indices: indices, goal_px, weights }])?;
    let cost = GoalBatchCost::new(goal, RUNNING_WEIGHT, TERMINAL_WEIGHT)?;

    let params = MppiParams {
        samples: SAMPLES,
        horizon: HORIZON,
        lambda: LAMBDA,
        covariance: Covariance::Isotropic(NOISE_STD_M * NOISE_STD_M),
        bounds: Some(Bounds { lower: vec![-BOUND_M; 4], upper: vec![BOUND_M; 4] }),
        iterations: ITERATIONS,
        chunk_size: CHUNK,
        seed: SEED,
        ..Default::default()
    };
    let mut mppi = Mppi::new(dynamics.clone(), cost, params)?;
    let (mut state, mut actions) = (pts.clone(), Vec::new());
    for _ in 0..COMMANDS {
        let u = mppi.command(&state)?.to_vec();
        dynamics.apply(&mut ws, &mut state, &PushAction { start: [u[0], u[1]], end: [u[2], u[3]] })?;
        actions.extend_from_slice(&u);
    }
    npy::f32s(&out.join("actions.npy"), &[COMMANDS, 4], &actions)?;
    npy::f32s(&out.join("final_keypoints.npy"), &[n, 3], &state)?;
    npy::f32s(&out.join("nominal.npy"), &[HORIZON, 4], mppi.nominal())?;
    npy::f32s(&out.join("costs.npy"), &[SAMPLES], mppi.costs())?;
    println!("actions {actions:?}; written to {}", out.display());
    Ok(())
}
