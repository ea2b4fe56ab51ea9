//! Python bindings of d3fields (module `d3fields._core`): numpy in, numpy
//! out. Module registration only; each bound core module has its own file,
//! conversions live in `convert.rs`, the one error adapter in `error.rs` and
//! the defaults of every optional argument in `defaults.rs`.

mod association;
mod bench;
mod build_info;
mod camera;
mod controller;
mod convert;
mod correspondence;
mod correspondence_pck;
mod dataset;
mod defaults;
mod depth_smoothing;
mod descriptor_provider;
mod dynamics;
mod error;
mod field;
mod goal_cost;
mod grid;
mod keypoints;
mod mesh;
mod mppi;
mod names;
mod pca;
mod ply;
mod projection;
mod rearrange;
mod record;
mod ros2;
mod shared;
mod sim;
mod synthetic;
mod tracking;
mod view;

pub use camera::PyCamera;
pub use correspondence::PyGoalImage;
pub use dataset::PyReferenceLayout;
pub use dynamics::PyPushDynamics;
pub use field::PyField;
pub use goal_cost::PyGoalCost;
pub use grid::PyGrid;
pub use keypoints::PyKeypoints;
pub use mesh::PyMesh;
pub use mppi::PyPushPlanner;
pub use pca::PyPca;
pub use record::{PyRecorder, PyReplay};
pub use ros2::{PyRos2Bag, PyRos2Frames};
pub use sim::PySim;
pub use synthetic::PyTabletop;
pub use tracking::PyTracker;
pub use view::PyView;

use pyo3::prelude::*;

/// The compiled core of the `d3fields` package; import `d3fields` instead.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MAX_VIEWS", d3fields_core::field::MAX_VIEWS)?;
    m.add_class::<PyCamera>()?;
    m.add_class::<PyView>()?;
    m.add_class::<PyField>()?;
    m.add_class::<PyGrid>()?;
    m.add_class::<PyTabletop>()?;
    m.add_class::<PyKeypoints>()?;
    m.add_class::<PyTracker>()?;
    m.add_class::<PyGoalImage>()?;
    m.add_class::<PyGoalCost>()?;
    m.add_class::<PySim>()?;
    m.add_class::<controller::PyController>()?;
    m.add_class::<controller::PySimRobot>()?;
    m.add_class::<PyMesh>()?;
    m.add_class::<PyPca>()?;
    m.add_class::<PyRecorder>()?;
    m.add_class::<PyReplay>()?;
    m.add_class::<PyReferenceLayout>()?;
    m.add_class::<PyRos2Bag>()?;
    m.add_class::<PyRos2Frames>()?;
    m.add_class::<PyPushDynamics>()?;
    m.add_class::<PyPushPlanner>()?;
    m.add_function(wrap_pyfunction!(build_info::simd_level, m)?)?;
    m.add_function(wrap_pyfunction!(defaults::defaults, m)?)?;
    m.add_function(wrap_pyfunction!(depth_smoothing::smooth_depth, m)?)?;
    m.add_function(wrap_pyfunction!(keypoints::sample_keypoints, m)?)?;
    m.add_function(wrap_pyfunction!(keypoints::farthest_point_sampling, m)?)?;
    m.add_function(wrap_pyfunction!(correspondence::goal_correspondence, m)?)?;
    m.add_function(wrap_pyfunction!(correspondence_pck::correspondence_pck, m)?)?;
    m.add_function(wrap_pyfunction!(synthetic::corner_cameras, m)?)?;
    m.add_function(wrap_pyfunction!(synthetic::w1_cameras, m)?)?;
    m.add_function(wrap_pyfunction!(ply::write_point_cloud_ply, m)?)?;
    m.add_function(wrap_pyfunction!(association::associate, m)?)?;
    m.add_function(wrap_pyfunction!(dataset::load_reference_frame, m)?)?;
    m.add_function(wrap_pyfunction!(descriptor_provider::color_features, m)?)?;
    m.add_function(wrap_pyfunction!(dataset::write_reference_frame, m)?)?;
    m.add_function(wrap_pyfunction!(rearrange::reference_camera, m)?)?;
    m.add_function(wrap_pyfunction!(rearrange::rearrange_task, m)?)?;
    m.add_function(wrap_pyfunction!(rearrange::render_goals, m)?)?;
    m.add_function(wrap_pyfunction!(rearrange::rearrange, m)?)?;
    m.add_function(wrap_pyfunction!(bench::rearrange_tasks, m)?)?;
    m.add_function(wrap_pyfunction!(bench::benchmark_units, m)?)?;
    m.add_function(wrap_pyfunction!(bench::benchmark_episode, m)?)?;
    m.add_function(wrap_pyfunction!(bench::benchmark_report, m)?)?;
    m.add_function(wrap_pyfunction!(bench::rearrange_bench, m)?)?;
    m.add_function(wrap_pyfunction!(bench::push_data_shards, m)?)?;
    m.add_function(wrap_pyfunction!(bench::generate_push_shard, m)?)?;
    Ok(())
}
