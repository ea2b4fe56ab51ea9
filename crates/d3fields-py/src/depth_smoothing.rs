//! `smooth_depth`: the core's noise-aware depth smoothing
//! (`d3fields_core::depth_smoothing`) on a numpy depth image.

use d3fields_core::depth_smoothing::DepthSmoothing;
use pyo3::prelude::*;

use crate::convert::{self, Dim};
use crate::error::{ToPyResult, compute, shape_error};

/// smooth_depth(depth, sigma_0_m=None, sigma_per_m2=None, target_sigma_m=None,
///              max_radius_px=None, gate_k=None) -> (H, W) float32
///
/// Each reading of the (H, W) depth image (metres; 0 or non-finite = none)
/// whose noise σ(z) = sigma_0_m + sigma_per_m2·z² exceeds `target_sigma_m`
/// becomes the depth of a plane fitted to its neighbours on the same surface,
/// over a window that grows with σ(z) (at most 2·max_radius_px + 1 wide);
/// readings below the target and pixels without a reading are unchanged.
/// Pair it with `Field(..., noise_truncation=True)` for far, noisy depth.
/// Raises `ValueError` naming the argument for a bad shape or value.
#[pyfunction]
#[pyo3(signature = (depth, sigma_0_m = None, sigma_per_m2 = None, target_sigma_m = None, max_radius_px = None, gate_k = None))]
pub fn smooth_depth<'py>(
    py: Python<'py>,
    depth: &Bound<'py, PyAny>,
    sigma_0_m: Option<f64>,
    sigma_per_m2: Option<f64>,
    target_sigma_m: Option<f64>,
    max_radius_px: Option<usize>,
    gate_k: Option<f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let d = DepthSmoothing::default();
    let params = DepthSmoothing {
        sigma_0_m: sigma_0_m.unwrap_or(d.sigma_0_m),
        sigma_per_m2: sigma_per_m2.unwrap_or(d.sigma_per_m2),
        target_sigma_m: target_sigma_m.unwrap_or(d.target_sigma_m),
        max_radius_px: max_radius_px.unwrap_or(d.max_radius_px),
        gate_k: gate_k.unwrap_or(d.gate_k),
    };
    let input = convert::floats(depth, "depth", &[Dim::Any("H"), Dim::Any("W")])?;
    let shape = input.shape().to_vec();
    if shape.len() != 2 {
        return Err(shape_error("depth", "(H, W)", &convert::fmt_shape(&shape)));
    }
    let (height, width) = (shape[0], shape[1]);
    // A copy, so the array may change while the GIL is released.
    let data = input.as_slice()?.to_vec();
    let out = compute(py, move || params.smooth(&data, width, height))?.to_py()?;
    convert::owned(py, out, &[height, width])
}
