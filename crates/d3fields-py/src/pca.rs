//! `Pca`: a 3-component descriptor PCA for colouring (binds
//! [`d3fields_core::pca::Pca`]).

use std::path::PathBuf;

use d3fields_core::pca::{Pca, PcaParams};
use pyo3::prelude::*;
use pyo3::types::PyType;

use crate::convert::{self, Dim};
use crate::error::{ToPyResult, compute, shape_error};

/// Pca.fit(features, instances=None, max_samples=..., seed=...) -> Pca
///
/// Three principal components of descriptors, with per-component ranges
/// for mapping projections to RGB. Built by `Pca.fit` or `Pca.load`; one
/// fitted basis can colour many scenes.
///
/// * `mean` (C,) float32, `components` (3, C) float32 (unit rows by
///   decreasing variance, each with its largest-magnitude entry positive),
///   `ranges` (3, 2) float32 `[min, max]` of the projections over the
///   fitted rows.
#[pyclass(frozen, name = "Pca", module = "d3fields")]
#[derive(Debug, Clone)]
pub struct PyPca {
    pub(crate) inner: Pca,
}

/// Optional `(N,)` integer instances.
fn instances_of(obj: Option<&Bound<'_, PyAny>>, n: usize) -> PyResult<Option<Vec<u16>>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else { return Ok(None) };
    let array = convert::as_ndarray(obj, "instances")?;
    convert::check_kind(&array, "instances", convert::Kinds::Integer, "uint16")?;
    convert::check_shape(&array, "instances", &[Dim::Is(n)])?;
    convert::labels(&array, "instances").map(Some)
}

#[pymethods]
impl PyPca {
    /// fit(features: (N, C), instances: (N,) | None = None, max_samples=..., seed=...) -> Pca
    ///
    /// Fits on all rows of `features`, or on the foreground rows
    /// (`instances != 0`) when `instances` is given; at most `max_samples`
    /// rows (a seeded random subset beyond). Needs at least 2 rows
    /// (`ValueError`). Runs with the GIL released.
    #[classmethod]
    #[pyo3(signature = (features, instances = None, max_samples = None, seed = None))]
    fn fit(
        _cls: &Bound<'_, PyType>,
        py: Python<'_>,
        features: &Bound<'_, PyAny>,
        instances: Option<&Bound<'_, PyAny>>,
        max_samples: Option<usize>,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        let input = convert::floats(features, "features", &[Dim::Any("N"), Dim::Any("C")])?;
        let (n, c) = (input.shape()[0], input.shape()[1]);
        if c == 0 {
            return Err(shape_error("features", "(N, C) with C ≥ 1", &convert::fmt_shape(input.shape())));
        }
        let inst = instances_of(instances, n)?;
        let f = input.as_slice()?;
        let d = PcaParams::default();
        let params = PcaParams { max_samples: max_samples.unwrap_or(d.max_samples), seed: seed.unwrap_or(d.seed), ..d };
        let inner = compute(py, || match &inst {
            Some(i) => Pca::fit_foreground(f, c, i, &params),
            None => Pca::fit(f, c, &params),
        })?
        .to_py()?;
        Ok(Self { inner })
    }

    /// load(path) -> Pca
    ///
    /// Reads a file written by `save` (`ValueError` if it is not one or
    /// cannot be read).
    #[classmethod]
    fn load(_cls: &Bound<'_, PyType>, py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        Ok(Self { inner: compute(py, || Pca::load(&path))?.to_py()? })
    }

    /// save(path) -> None
    ///
    /// Writes mean, components and ranges as little-endian binary (magic
    /// `D3PCA\0\0\x01`).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        compute(py, || self.inner.save(&path))?.to_py()
    }

    /// Descriptor channels C.
    #[getter]
    fn channels(&self) -> usize {
        self.inner.channels()
    }
    /// (C,) float32 mean descriptor.
    #[getter]
    fn mean<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        convert::owned(py, self.inner.mean().to_vec(), &[self.inner.channels()])
    }
    /// (3, C) float32 components.
    #[getter]
    fn components<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        convert::owned(py, self.inner.components().to_vec(), &[3, self.inner.channels()])
    }
    /// (3, 2) float32 `[min, max]` per component.
    #[getter]
    fn ranges<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        convert::owned(py, self.inner.ranges().as_flattened().to_vec(), &[3, 2])
    }

    /// project(features: (N, C)) -> (N, 3) float32
    ///
    /// The projections `y_j = u_jᵀ (f − mean)`.
    fn project<'py>(&self, py: Python<'py>, features: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let c = self.inner.channels();
        let input = convert::floats(features, "features", &[Dim::Any("N"), Dim::Is(c)])?;
        let f = input.as_slice()?;
        let n = input.shape()[0];
        let out: Vec<f32> = compute(py, || f.chunks_exact(c).flat_map(|row| self.inner.project(row)).collect())?;
        convert::owned(py, out, &[n, 3])
    }

    /// colors(features: (N, C), instances: (N,) | None = None) -> (N, 3) uint8
    ///
    /// RGB bytes: each projection mapped by its range to [0, 255]; rows
    /// with `instances == 0` are background grey (0.8) when `instances` is
    /// given.
    #[pyo3(signature = (features, instances = None))]
    fn colors<'py>(
        &self,
        py: Python<'py>,
        features: &Bound<'py, PyAny>,
        instances: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let c = self.inner.channels();
        let input = convert::floats(features, "features", &[Dim::Any("N"), Dim::Is(c)])?;
        let n = input.shape()[0];
        let inst = instances_of(instances, n)?;
        let f = input.as_slice()?;
        let rgb = compute(py, || self.inner.colors(f, inst.as_deref()))?.to_py()?;
        convert::owned(py, rgb.into_flattened(), &[n, 3])
    }

    fn __repr__(&self) -> String {
        format!("Pca(channels={})", self.inner.channels())
    }
}
