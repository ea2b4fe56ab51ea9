//! The one home of every Python default: `defaults()` lists them, built from
//! the Rust `Default` impls, and the constants here hold the few Python
//! defaults that no Rust `Default` has (or that deliberately differ from
//! one). Every binding argument with a default is an `Option` filled from the
//! same source, so the stub (`_core.pyi`) says `= ...` and a test compares
//! each binding's behaviour without arguments with these values.

use d3fields::push_data;
use d3fields::rearrange::{BENCH_DYNAMICS, BENCH_FIRST_SEED, BENCH_SEEDS, BenchSettings, RearrangeParams, Task};
use d3fields_core::association::AssociationParams;
use d3fields_core::correspondence::CorrespondenceParams;
use d3fields_core::keypoints::KeypointParams;
use d3fields_core::mesh::{Evaluation, NormalMethod, SurfaceParams};
use d3fields_core::pca::PcaParams;
use d3fields_core::synthetic::RenderSpec;
use d3fields_core::tracking::TrackerParams;
use d3fields_core::{BoundsParams, FieldParams, QueryOutputs};
use d3fields_mppi::{Covariance, MppiParams, RigidProjection};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use sim_rapier::{CornerRigParams, SceneSpec};

/// `PushPlanner`'s samples K: fewer than [`MppiParams::default`]'s 500, one
/// push ahead, for interactive planning from Python.
pub(crate) const PLANNER_SAMPLES: usize = 128;
/// `PushPlanner`'s horizon T, pushes (one push ahead, as the rearrangement
/// loop plans).
pub(crate) const PLANNER_HORIZON: usize = 1;
/// `PushPlanner`'s noise standard deviation per push coordinate, metres (a
/// table-top scale; [`Covariance::default`] is the unit covariance).
pub(crate) const PLANNER_NOISE_STD_M: f32 = 0.05;
/// `PushPlanner`'s RBF bandwidth of kernel-smoothed noise, steps.
pub(crate) const PLANNER_NOISE_BANDWIDTH: f32 = 1.0;
/// `PushPlanner`'s weight of the goal cost after every push but the last.
pub(crate) const PLANNER_RUNNING_WEIGHT: f32 = 0.0;
/// `PushPlanner`'s weight of the goal cost after the last push.
pub(crate) const PLANNER_TERMINAL_WEIGHT: f32 = 1.0;

/// `PushPlanner`'s MPPI settings without arguments: [`MppiParams::default`]
/// with the planner constants above.
pub(crate) fn planner_params() -> MppiParams {
    MppiParams {
        samples: PLANNER_SAMPLES,
        horizon: PLANNER_HORIZON,
        covariance: Covariance::Isotropic(PLANNER_NOISE_STD_M * PLANNER_NOISE_STD_M),
        ..MppiParams::default()
    }
}

/// `Tracker`'s non-rigid `rigidity_weight` (`TrackingMode::NonRigid` has no default).
pub(crate) const NON_RIGID_RIGIDITY_WEIGHT: f32 = 1e4;
/// `Tracker`'s non-rigid `neighbours`.
pub(crate) const NON_RIGID_NEIGHBOURS: usize = 6;
/// `Tracker`'s non-rigid `offset_lr`, metres.
pub(crate) const NON_RIGID_OFFSET_LR: f32 = 0.001;

/// `Recorder.log_keypoints`' sphere radius, metres.
pub(crate) const KEYPOINT_RADIUS_M: f64 = 0.005;
/// `Recorder.log_keypoints`' colour, RGB bytes (red).
pub(crate) const KEYPOINT_COLOR: (u8, u8, u8) = (255, 0, 0);

/// `Sim.step`'s number of physics steps.
pub(crate) const SIM_STEPS: usize = 1;
/// `Sim.top_down_camera`'s height above the target, metres.
pub(crate) const TOP_DOWN_HEIGHT_M: f64 = 1.2;

/// `Tabletop`'s descriptor channels.
pub(crate) const TABLETOP_CHANNELS: usize = 16;
/// `Tabletop`'s descriptor seed.
pub(crate) const TABLETOP_SEED: u64 = 0;

/// The reference workload's corner cameras (`corner_cameras`, and the image
/// size and focal length of `w1_cameras`).
pub(crate) struct CornerCameras {
    /// Image width, pixels.
    pub width_px: usize,
    /// Image height, pixels.
    pub height_px: usize,
    /// Focal length, pixels.
    pub focal_px: f64,
    /// Horizontal distance from the table centre, metres.
    pub distance_m: f64,
    /// Height above the table, metres.
    pub height_m: f64,
}

/// See [`CornerCameras`]: 640 × 480, f = 600 px, 0.8 m out, 0.6 m up.
pub(crate) const CORNER_CAMERAS: CornerCameras =
    CornerCameras { width_px: 640, height_px: 480, focal_px: 600.0, distance_m: 0.8, height_m: 0.6 };

/// The rearrangement task of `rearrange`, `rearrange_task` and `render_goals`.
pub(crate) const TASK: Task = Task::PushSingle;
/// The task seed of `rearrange`, `rearrange_task` and `render_goals`.
pub(crate) const TASK_SEED: u64 = 0;

/// One entry of [`defaults`]: `name` → `{argument: value, ...}`.
macro_rules! entry {
    ($out:expr, $name:expr, { $($key:literal => $value:expr),* $(,)? }) => {{
        let d = PyDict::new($out.py());
        $(d.set_item($key, $value)?;)*
        $out.set_item($name, d)?;
    }};
}

/// defaults() -> dict[str, dict[str, object]]
///
/// The default of every optional argument, keyed by callable ("Field",
/// "Field.query", "associate", ...) and argument name, as the Rust library
/// defines it (its `Default` impls, or for the few defaults only Python has,
/// a named constant of the binding crate). Leaving an argument out, or
/// passing None, is the same as passing this value.
#[pyfunction]
pub fn defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let out = PyDict::new(py);
    let a = AssociationParams::default();
    entry!(out, "associate", { "voxel_m" => a.voxel_m, "iou" => a.iou_threshold });
    entry!(out, "goal_correspondence", { "scale" => CorrespondenceParams::default().scale });
    let pck = sim_rapier::PckProtocol::default();
    entry!(out, "correspondence_pck", {
        "descriptors" => sim_rapier::REALISM_LEVEL_NAMES[0],
        "pairs" => pck.pairs_per_category,
        "seed" => pck.seed,
    });
    let p = d3fields_mppi::RolloutParams::default();
    entry!(out, "PushDynamics.load", {
        "step_length_m" => p.step_length,
        "max_substeps" => p.max_substeps,
        "pusher_height_m" => p.pusher_height,
        "rigid" => p.rigid == RigidProjection::PerInstance,
    });
    let f = FieldParams::default();
    entry!(out, "Field", {
        "mu" => f.mu,
        "delta" => f.delta,
        "depth_interp" => crate::names::interp_name(f.depth_interp),
        "min_depth_m" => f.min_depth_m,
        "max_depth_m" => f.max_depth_m,
        "noise_truncation" => f.noise_truncation.is_some(),
    });

    let s = d3fields_core::depth_smoothing::DepthSmoothing::default();
    entry!(out, "smooth_depth", {
        "sigma_0_m" => s.sigma_0_m,
        "sigma_per_m2" => s.sigma_per_m2,
        "target_sigma_m" => s.target_sigma_m,
        "max_radius_px" => s.max_radius_px,
        "gate_k" => s.gate_k,
    });
    entry!(out, "Field.bounds", { "margin_m" => BoundsParams::default().margin_m });
    let q = QueryOutputs::default();
    entry!(out, "Field.query", { "features" => q.features, "masks" => q.masks, "color" => q.color });
    let sp = SurfaceParams::default();
    entry!(out, "Field.mesh", {
        "step" => sp.step_m,
        "iso" => sp.iso_m,
        "normals" => crate::names::normals_name(NormalMethod::default()),
        "features" => q.features,
        "masks" => q.masks,
        "color" => q.color,
        "dense" => sp.evaluation == Evaluation::Dense,
        "margin_steps" => sp.margin_steps,
        "max_blocks" => sp.max_blocks,
    });
    let k = KeypointParams::default();
    entry!(out, "sample_keypoints", {
        "count" => k.count,
        "max_abs_d" => k.max_abs_d_m,
        "min_instance_probability" => k.min_instance_probability,
        "coarse_step" => k.coarse_step_m,
        "fine_step" => k.fine_step_m,
        "seed" => k.seed,
    });
    entry!(out, "farthest_point_sampling", { "seed" => k.seed });
    let pca = PcaParams::default();
    entry!(out, "Pca.fit", { "max_samples" => pca.max_samples, "seed" => pca.seed });
    entry!(out, "Recorder.log_keypoints", { "radius_m" => KEYPOINT_RADIUS_M, "color" => KEYPOINT_COLOR });
    let sync = d3fields_core::ros2::SyncParams::default();
    entry!(out, "Ros2Bag", {
        "world_frame" => sync.world_frame,
        "tolerance_s" => sync.tolerance_ns as f64 * 1e-9,
        "undistort" => sync.undistort,
        "resample_depth" => sync.resample_depth,
        "skip_bad" => sync.skip_bad,
    });
    let s = SceneSpec::default();
    entry!(out, "Sim", { "seed" => s.seed, "pusher_radius_m" => s.pusher_radius_m, "pusher_width_m" => s.pusher_width_m });
    let rig = CornerRigParams::default();
    entry!(out, "Sim.top_down_camera", {
        "width" => rig.width_px, "height" => rig.height_px, "focal_px" => rig.focal_px, "height_m" => TOP_DOWN_HEIGHT_M,
    });
    let r = sim_rapier::RenderParams::default();
    for name in ["Sim.render", "Sim.views"] {
        entry!(out, name, {
            "channels" => r.descriptor.channels,
            "grid_rows" => r.grid_rows,
            "grid_cols" => r.grid_cols,
            "depth_noise_m" => r.depth_noise.sigma_m,
            "dropout" => r.depth_noise.dropout_probability,
            "seed" => r.depth_noise.seed,
        });
    }
    entry!(out, "Sim.step", { "n" => SIM_STEPS });
    let push = sim_rapier::PushParams::default();
    entry!(out, "Sim.push", { "speed_m_s" => push.speed_m_s, "height_m" => push.tip_height_m });
    for name in ["Tabletop", "Tabletop.w1"] {
        entry!(out, name, { "channels" => TABLETOP_CHANNELS, "seed" => TABLETOP_SEED });
    }
    let spec = RenderSpec::default();
    entry!(out, "Tabletop.render", { "grid_rows" => spec.grid_rows, "grid_cols" => spec.grid_cols, "color" => spec.color });
    let c = CORNER_CAMERAS;
    entry!(out, "corner_cameras", {
        "width" => c.width_px, "height" => c.height_px, "f" => c.focal_px, "distance" => c.distance_m, "height_m" => c.height_m,
    });
    entry!(out, "w1_cameras", { "width" => c.width_px, "height" => c.height_px, "f" => c.focal_px });
    let t = TrackerParams::default();
    entry!(out, "Tracker", {
        "lr" => t.lr,
        "lr_final" => t.lr_final,
        "iterations" => t.iterations,
        "descriptor_weight" => t.descriptor_weight,
        "distance_weight" => t.distance_weight,
        "regularizer_weight" => t.regularizer_weight,
        "mode" => crate::names::mode_name(t.mode),
        "rigidity_weight" => NON_RIGID_RIGIDITY_WEIGHT,
        "neighbours" => NON_RIGID_NEIGHBOURS,
        "offset_lr" => NON_RIGID_OFFSET_LR,
    });
    for name in ["rearrange_task", "render_goals"] {
        entry!(out, name, { "task" => TASK.name(), "seed" => TASK_SEED });
    }
    let rp = RearrangeParams::default();
    entry!(out, "rearrange", {
        "task" => TASK.name(), "seed" => TASK_SEED, "dynamics" => rp.dynamics.name(), "push_budget" => rp.push_budget,
    });
    let tasks = PyTuple::new(out.py(), Task::ALL.iter().map(|t| t.name()))?;
    let dynamics = PyTuple::new(out.py(), BENCH_DYNAMICS)?;
    entry!(out, "benchmark_units", {
        "tasks" => &tasks, "dynamics" => &dynamics, "first_seed" => BENCH_FIRST_SEED, "seeds" => BENCH_SEEDS,
    });
    let bench = BenchSettings::default();
    entry!(out, "rearrange_bench", {
        "tasks" => &tasks, "dynamics" => &dynamics, "first_seed" => BENCH_FIRST_SEED, "seeds" => BENCH_SEEDS,
        "push_budget" => bench.push_budget,
    });
    entry!(out, "benchmark_episode", { "push_budget" => bench.push_budget });
    let categories = PyTuple::new(out.py(), push_data::OBJECT_CATEGORIES.iter().map(|c| c.name()))?;
    entry!(out, "push_data_shards", {
        "categories" => &categories, "shard_size" => push_data::SHARD_SCENES, "seed_base" => push_data::SEED_BASE,
        "push_length_m" => push_data::PUSH_LENGTH_M,
    });
    let m = planner_params();
    entry!(out, "PushPlanner", {
        "samples" => m.samples,
        "horizon" => m.horizon,
        "lambda_" => m.lambda,
        "noise_std_m" => PLANNER_NOISE_STD_M,
        "noise_bandwidth" => PLANNER_NOISE_BANDWIDTH,
        "iterations" => m.iterations,
        "chunk_size" => m.chunk_size,
        "seed" => m.seed,
        "running_weight" => PLANNER_RUNNING_WEIGHT,
        "terminal_weight" => PLANNER_TERMINAL_WEIGHT,
        "sample_null_action" => m.sample_null_action,
        "sample_nominal" => m.sample_nominal,
    });
    Ok(out)
}
