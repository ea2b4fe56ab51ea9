//! `GoalCost`: the planning cost in virtual reference cameras (paper Eq. 8;
//! binds [`d3fields_core::goal_cost`]).

use d3fields_core::goal_cost::{GoalCost, GoalTerm};
use pyo3::prelude::*;

use crate::camera::PyCamera;
use crate::convert::{self, Dim};
use crate::error::{ToPyResult, compute, type_error};

/// GoalCost(n_keypoints, terms)
///
/// `c = Σ_terms Σ_j w_j ‖π(s_idx(j)) − g_j‖²` over keypoint sets of
/// `n_keypoints` points. `terms` is a sequence of
/// `(camera, keypoint_indices (k,), goal_px (k, 2), weights (k,))`: the
/// reference camera of one goal image, which keypoints it constrains, their
/// goal pixels and weights (e.g. correspondence confidences).
#[pyclass(frozen, name = "GoalCost", module = "d3fields")]
#[derive(Debug, Clone)]
pub struct PyGoalCost {
    pub(crate) inner: GoalCost,
}

#[pymethods]
impl PyGoalCost {
    /// A cost from its terms.
    #[new]
    fn new(n_keypoints: usize, terms: &Bound<'_, PyAny>) -> PyResult<Self> {
        let mut list = Vec::new();
        for (t, item) in terms
            .try_iter()
            .map_err(|_| type_error("terms", "expected a sequence of (camera, keypoint_indices, goal_px, weights)"))?
            .enumerate()
        {
            let item = item?;
            let name = format!("terms[{t}]");
            let (camera, indices, goal_px, weights): (
                Bound<'_, PyAny>,
                Bound<'_, PyAny>,
                Bound<'_, PyAny>,
                Bound<'_, PyAny>,
            ) = item
                .extract()
                .map_err(|_| type_error(&name, "expected a tuple (camera, keypoint_indices, goal_px, weights)"))?;
            let camera = camera
                .cast::<PyCamera>()
                .map_err(|_| {
                    type_error(&format!("{name}[0]"), &format!("expected a d3fields.Camera, got {}", camera.get_type()))
                })?
                .get()
                .inner
                .clone();
            let keypoint_indices = convert::indices(&indices, &format!("{name}.keypoint_indices"))?;
            let k = keypoint_indices.len();
            let g = convert::floats(&goal_px, &format!("{name}.goal_px"), &[Dim::Is(k), Dim::Is(2)])?;
            let w = convert::floats(&weights, &format!("{name}.weights"), &[Dim::Is(k)])?;
            let goal_px = g.as_slice()?.as_chunks::<2>().0.to_vec();
            list.push(GoalTerm { camera, keypoint_indices, goal_px, weights: w.as_slice()?.to_vec() });
        }
        Ok(Self { inner: GoalCost::new(n_keypoints, list).to_py()? })
    }

    /// Keypoints per set n.
    #[getter]
    fn n_keypoints(&self) -> usize {
        self.inner.n_keypoints()
    }
    /// Number of terms.
    #[getter]
    fn num_terms(&self) -> usize {
        self.inner.terms().len()
    }

    /// cost(keypoints: (n, 3)) -> float: the cost of one keypoint set (pixels²).
    fn cost(&self, py: Python<'_>, keypoints: &Bound<'_, PyAny>) -> PyResult<f32> {
        let p = convert::floats(keypoints, "keypoints", &[Dim::Is(self.inner.n_keypoints()), Dim::Is(3)])?;
        let pts = convert::rows3(p.as_slice()?);
        compute(py, || self.inner.cost(pts))?.to_py()
    }

    /// cost_and_gradient(keypoints: (n, 3)) -> (float, (n, 3) float32 dc/ds)
    fn cost_and_gradient<'py>(
        &self,
        py: Python<'py>,
        keypoints: &Bound<'py, PyAny>,
    ) -> PyResult<(f32, Bound<'py, PyAny>)> {
        let n = self.inner.n_keypoints();
        let p = convert::floats(keypoints, "keypoints", &[Dim::Is(n), Dim::Is(3)])?;
        let pts = convert::rows3(p.as_slice()?);
        let (c, grad) = compute(py, || {
            let mut grad = vec![[0.0f32; 3]; n];
            self.inner.cost_and_gradient(pts, &mut grad).map(|c| (c, grad))
        })?
        .to_py()?;
        Ok((c, convert::owned(py, grad.into_flattened(), &[n, 3])?))
    }

    /// cost_batch(sets: (B, n, 3)) -> (B,) float32: costs of many keypoint sets, in parallel.
    fn cost_batch<'py>(&self, py: Python<'py>, sets: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let n = self.inner.n_keypoints();
        let p = convert::floats(sets, "sets", &[Dim::Any("B"), Dim::Is(n), Dim::Is(3)])?;
        let b = p.shape()[0];
        let pts = convert::rows3(p.as_slice()?);
        let costs = compute(py, || {
            let mut costs = vec![0.0f32; b];
            self.inner.cost_batch(pts, &mut costs).map(|()| costs)
        })?
        .to_py()?;
        convert::owned(py, costs, &[b])
    }
}
