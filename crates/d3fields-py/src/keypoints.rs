//! `Keypoints`, `sample_keypoints`, `farthest_point_sampling` (binds
//! [`d3fields_core::keypoints`]).

use d3fields_core::keypoints::{
    KeypointParams, Keypoints, sample_keypoints as core_sample, try_farthest_point_sampling as core_fps,
};
use pyo3::prelude::*;

use crate::convert::{self, Dim};
use crate::error::{ToPyNamed, ToPyResult, compute};
use crate::field::PyField;

/// Keypoints(instance, points, descriptors)
///
/// Keypoints of one instance and their descriptors (the sources of
/// tracking): `instance` is the instance channel, `points` (n, 3) world
/// positions in metres, `descriptors` (n, C) float32. Usually made by
/// `sample_keypoints`.
#[pyclass(frozen, name = "Keypoints", module = "d3fields")]
#[derive(Debug, Clone)]
pub struct PyKeypoints {
    pub(crate) inner: Keypoints,
}

#[pymethods]
impl PyKeypoints {
    /// Keypoints from arrays.
    #[new]
    fn new(instance: usize, points: &Bound<'_, PyAny>, descriptors: &Bound<'_, PyAny>) -> PyResult<Self> {
        let p = convert::points(points, "points")?;
        let n = p.shape()[0];
        let d = convert::floats(descriptors, "descriptors", &[Dim::Is(n), Dim::Any("C")])?;
        let channels = d.shape()[1];
        let points_in_world = convert::rows3(p.as_slice()?).to_vec();
        let inner = Keypoints { instance, points_in_world, descriptors: d.as_slice()?.to_vec(), channels };
        inner.validate().to_py()?;
        Ok(Self { inner })
    }

    /// The instance channel.
    #[getter]
    fn instance(&self) -> usize {
        self.inner.instance
    }
    /// Descriptor channels C.
    #[getter]
    fn channels(&self) -> usize {
        self.inner.channels
    }
    /// (n, 3) float32 positions, metres (a copy).
    #[getter]
    fn points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let n = self.inner.points_in_world.len();
        convert::owned(py, self.inner.points_in_world.as_flattened().to_vec(), &[n, 3])
    }
    /// (n, C) float32 descriptors (a copy).
    #[getter]
    fn descriptors<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let n = self.inner.points_in_world.len();
        convert::owned(py, self.inner.descriptors.clone(), &[n, self.inner.channels])
    }
    fn __len__(&self) -> usize {
        self.inner.points_in_world.len()
    }
    fn __repr__(&self) -> String {
        format!(
            "Keypoints(instance={}, n={}, channels={})",
            self.inner.instance,
            self.inner.points_in_world.len(),
            self.inner.channels
        )
    }
}

/// sample_keypoints(field, instance, bounds, count=..., max_abs_d=...,
/// min_instance_probability=..., coarse_step=..., fine_step=..., seed=...) -> Keypoints
///
/// Samples up to `count` keypoints on the observed surface of instance
/// channel `instance` (1.. for objects) inside `bounds` (2, 3) metres:
/// candidates have |d| < `max_abs_d` metres and normalised instance
/// probability > `min_instance_probability`, found on a `coarse_step` grid
/// refined at `fine_step`; farthest-point sampling from a seeded first point
/// picks among them. `ValueError` if there is no candidate. Releases the GIL.
#[pyfunction]
#[pyo3(signature = (
    field, instance, bounds, count = None, max_abs_d = None, min_instance_probability = None, coarse_step = None,
    fine_step = None, seed = None
))]
#[allow(clippy::too_many_arguments)]
pub fn sample_keypoints(
    py: Python<'_>,
    field: PyRef<'_, PyField>,
    instance: usize,
    bounds: &Bound<'_, PyAny>,
    count: Option<usize>,
    max_abs_d: Option<f32>,
    min_instance_probability: Option<f32>,
    coarse_step: Option<f32>,
    fine_step: Option<f32>,
    seed: Option<u64>,
) -> PyResult<PyKeypoints> {
    let b = convert::floats(bounds, "bounds", &[Dim::Is(2), Dim::Is(3)])?;
    let b = b.as_slice()?;
    let bounds = ([b[0], b[1], b[2]], [b[3], b[4], b[5]]);
    let d = KeypointParams::default();
    let params = KeypointParams {
        count: count.unwrap_or(d.count),
        max_abs_d_m: max_abs_d.unwrap_or(d.max_abs_d_m),
        min_instance_probability: min_instance_probability.unwrap_or(d.min_instance_probability),
        coarse_step_m: coarse_step.unwrap_or(d.coarse_step_m),
        fine_step_m: fine_step.unwrap_or(d.fine_step_m),
        seed: seed.unwrap_or(d.seed),
    };
    let field = field.inner();
    let kp = compute(py, || core_sample(field, instance, bounds, &params))?.to_py_named(&[
        ("max_abs_d_m", "max_abs_d"),
        ("coarse_step_m", "coarse_step"),
        ("fine_step_m", "fine_step"),
    ])?;
    Ok(PyKeypoints { inner: kp })
}

/// farthest_point_sampling(points: (N, 3), count, seed=...) -> (min(count, N),) int64
///
/// Indices chosen by farthest-point sampling from a seeded random first
/// point: each next point maximises the distance to those already chosen.
#[pyfunction]
#[pyo3(signature = (points, count, seed = None))]
pub fn farthest_point_sampling<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    count: usize,
    seed: Option<u64>,
) -> PyResult<Bound<'py, PyAny>> {
    // The keypoint sampler's seed: `sample_keypoints` runs the same sampling.
    let seed = seed.unwrap_or(KeypointParams::default().seed);
    let p = convert::points(points, "points")?;
    let pts = convert::rows3(p.as_slice()?);
    let chosen = compute(py, || core_fps(pts, count, seed))?.to_py()?;
    let n = chosen.len();
    convert::owned(py, chosen.into_iter().map(|i| i as i64).collect(), &[n])
}
