//! `GoalImage` and `goal_correspondence` (paper Eq. 7; binds
//! [`d3fields_core::correspondence`]).

use d3fields_core::DescriptorMap;
use d3fields_core::correspondence::{CorrespondenceParams, GoalImage, goal_correspondence as core_correspondence};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{self, Dim};
use crate::error::{ToPyNamed, ToPyResult, compute, type_error};

/// GoalImage(features, width, height, labels=None)
///
/// A goal image's descriptors: `features` (h, w, C) float32 on a grid that
/// tiles a `width` × `height` pixel image, and optional (height, width)
/// integer instance `labels`.
#[pyclass(frozen, name = "GoalImage", module = "d3fields")]
#[derive(Debug, Clone)]
pub struct PyGoalImage {
    pub(crate) inner: GoalImage,
}

#[pymethods]
impl PyGoalImage {
    /// A goal image from its descriptor grid and image size.
    #[new]
    #[pyo3(signature = (features, width, height, labels = None))]
    fn new(
        features: &Bound<'_, PyAny>,
        width: usize,
        height: usize,
        labels: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let f = convert::floats(features, "features", &[Dim::Any("h"), Dim::Any("w"), Dim::Any("C")])?;
        let [h, w, c] = [f.shape()[0], f.shape()[1], f.shape()[2]];
        let map = DescriptorMap::new(h, w, c, f.as_slice()?.to_vec()).to_py_named(&[("descriptors", "features")])?;
        let labels = match labels.filter(|l| !l.is_none()) {
            Some(l) => {
                let array = convert::as_ndarray(l, "labels")?;
                convert::check_kind(&array, "labels", convert::Kinds::Integer, "uint16")?;
                convert::check_shape(&array, "labels", &[Dim::Is(height), Dim::Is(width)])?;
                Some(convert::labels(&array, "labels")?)
            }
            None => None,
        };
        Ok(Self { inner: GoalImage::new(map, width, height, labels).to_py_named(&[("descriptors", "features")])? })
    }

    /// cell_center(i, j) -> (u, v): pixel coordinates of cell (i, j)'s centre.
    fn cell_center(&self, i: usize, j: usize) -> (f32, f32) {
        let [u, v] = self.inner.cell_center_px(i, j);
        (u, v)
    }

    /// Width of one cell, pixels.
    #[getter]
    fn cell_width(&self) -> f32 {
        self.inner.cell_width_px()
    }
}

/// goal_correspondence(goal, keypoint_descriptors: (n, C), scale=..., instance=None) -> dict
///
/// Where each keypoint's descriptor appears in the goal image (Eq. 7): a
/// softmax over goal cells of −scale·‖W_goal − f_j‖, optionally restricted
/// to cells labelled `instance`. Keys: "points" (n, 2) goal pixels,
/// "confidence" (n,) max softmax weight, "spread" (n,) pixels. Releases the
/// GIL.
#[pyfunction]
#[pyo3(signature = (goal, keypoint_descriptors, scale = None, instance = None))]
pub fn goal_correspondence<'py>(
    py: Python<'py>,
    goal: &Bound<'py, PyAny>,
    keypoint_descriptors: &Bound<'py, PyAny>,
    scale: Option<f32>,
    instance: Option<u16>,
) -> PyResult<Bound<'py, PyDict>> {
    let goal = goal
        .cast::<PyGoalImage>()
        .map_err(|_| type_error("goal", &format!("expected a d3fields.GoalImage, got {}", goal.get_type())))?;
    let goal = &goal.get().inner;
    let c = goal.descriptors().channels();
    let d = convert::floats(keypoint_descriptors, "keypoint_descriptors", &[Dim::Any("n"), Dim::Is(c)])?;
    let desc = d.as_slice()?;
    let params = CorrespondenceParams { scale: scale.unwrap_or(CorrespondenceParams::default().scale), instance };
    let r = compute(py, || core_correspondence(goal, desc, &params))?.to_py()?;
    let n = r.confidence.len();
    let out = PyDict::new(py);
    out.set_item("points", convert::owned(py, r.points_px.into_flattened(), &[n, 2])?)?;
    out.set_item("confidence", convert::owned(py, r.confidence, &[n])?)?;
    out.set_item("spread", convert::owned(py, r.spread_px, &[n])?)?;
    Ok(out)
}
