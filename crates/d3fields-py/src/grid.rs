//! `Grid`: a regular grid of query points (binds [`d3fields_core::Grid`]).

use d3fields_core::Grid;
use pyo3::prelude::*;

use crate::convert::{self, Dim};
use crate::error::{ToPyResult, compute};

/// Grid(bounds, step)
///
/// An axis-aligned regular grid covering `[min, max)` like `numpy.arange`:
/// `bounds` is (2, 3) `[[xmin, ymin, zmin], [xmax, ymax, zmax]]` in metres,
/// `step` the node spacing in metres. Nodes are `min + i * step`; flattened
/// with x fastest, so a per-node array of N = nx·ny·nz values reshapes to
/// `(nz, ny, nx)`. Raises `ValueError` for a non-positive step, empty or
/// non-finite bounds, more than 1e5 nodes along an axis or more than 2^28
/// nodes in all (3 GiB of points; the core's `Grid::new` cap, so `points()`
/// never aborts on allocation).
#[pyclass(frozen, name = "Grid", module = "d3fields")]
#[derive(Debug, Clone)]
pub struct PyGrid {
    pub(crate) inner: Grid,
}

/// A grid from a (2, 3) bounds array-like and a step.
pub(crate) fn grid_from(bounds: &Bound<'_, PyAny>, step: f32) -> PyResult<Grid> {
    let b = convert::floats(bounds, "bounds", &[Dim::Is(2), Dim::Is(3)])?;
    let b = b.as_slice()?;
    Grid::new([b[0], b[1], b[2]], [b[3], b[4], b[5]], step).to_py()
}

#[pymethods]
impl PyGrid {
    /// A grid from (2, 3) bounds and a step, metres.
    #[new]
    fn new(bounds: &Bound<'_, PyAny>, step: f32) -> PyResult<Self> {
        Ok(Self { inner: grid_from(bounds, step)? })
    }

    /// The first node (3,) float32, metres.
    #[getter]
    fn min<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        convert::owned(py, self.inner.min.to_vec(), &[3])
    }
    /// Node spacing, metres.
    #[getter]
    fn step(&self) -> f32 {
        self.inner.step
    }
    /// Nodes per axis (nx, ny, nz).
    #[getter]
    fn dims(&self) -> (usize, usize, usize) {
        let [nx, ny, nz] = self.inner.dims;
        (nx, ny, nz)
    }
    /// The volume shape (nz, ny, nx) of per-node arrays.
    #[getter]
    fn shape(&self) -> (usize, usize, usize) {
        let [nx, ny, nz] = self.inner.dims;
        (nz, ny, nx)
    }
    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// points() -> (N, 3) float32: all nodes, x fastest (a new array owning
    /// the Rust buffer, no extra copy).
    fn points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let grid = self.inner;
        let points = compute(py, move || grid.points().into_flattened())?;
        let n = points.len() / 3;
        convert::owned(py, points, &[n, 3])
    }

    fn __repr__(&self) -> String {
        let [nx, ny, nz] = self.inner.dims;
        let m = self.inner.min;
        format!("Grid(min=[{}, {}, {}], step={}, dims=({nx}, {ny}, {nz}))", m[0], m[1], m[2], self.inner.step)
    }
}
