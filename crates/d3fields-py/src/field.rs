//! `Field`: the fused descriptor field over several views (binds
//! [`d3fields_core::Field`]).

use d3fields_core::mesh::{Evaluation, SurfaceParams, VertexOutputs};
use d3fields_core::{
    Bounds, BoundsParams, Cotangents, Field, FieldParams, NoiseTruncation, QueryOutputs, SimdLevel, View,
};
use numpy::PyUntypedArrayMethods;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{self, Dim};
use crate::error::{ToPyNamed, ToPyResult, compute, type_error, value_error};
use crate::grid::{PyGrid, grid_from};
use crate::mesh::{MeshFeatures, PyMesh};
use crate::names;
use crate::projection::projection_from;
use crate::view::PyView;

/// Field(views, mu=..., delta=..., depth_interp=..., min_depth_m=..., max_depth_m=..., simd=None)
///
/// The fused D³Fields field `F(x) -> (d, f, p)` over 1 to `MAX_VIEWS` (64) views: at a
/// world point x (metres) the truncated signed distance d (metres, positive
/// in free space in front of the observed surface, in [-mu, mu]; mu where
/// no view observes x), the fused descriptor f (C values), instance
/// probabilities p (M values) and, when every view has one, colour.
///
/// * `views`: a sequence of `View` that agree on C, M, descriptor storage and
///   whether they carry colour (copied into the field once).
/// * `mu`: truncation distance μ, metres (> 0).
/// * `delta`: denominator regulariser δ (≥ 0).
/// * `depth_interp`: "nearest" (default) or "bilinear" depth lookup.
/// * `min_depth_m`, `max_depth_m`: readings outside `[min_depth_m,
///   max_depth_m]` (metres) count as no reading (default 0 and +inf: none
///   dropped; Open3D's `depth_max`). `ValueError` unless 0 ≤ min < max.
/// * `simd`: None (best available) or "scalar", "avx2", "avx512" to cap the
///   instruction set (for tests and benchmarks; capped to what the CPU has).
///
/// All evaluation methods release the GIL and run on Rust threads. Point
/// arrays that are C-contiguous float32 are read in place; anything else is
/// converted once. Returned arrays own their Rust buffers (no copy).
#[pyclass(frozen, name = "Field", module = "d3fields")]
#[derive(Debug)]
pub struct PyField {
    inner: Field,
}

/// The outputs asked for, each left out one from [`QueryOutputs::default`]
/// (`Field.query` and `Field.mesh`).
fn query_outputs(features: Option<bool>, masks: Option<bool>, color: Option<bool>) -> QueryOutputs {
    let d = QueryOutputs::default();
    QueryOutputs {
        features: features.unwrap_or(d.features),
        masks: masks.unwrap_or(d.masks),
        color: color.unwrap_or(d.color),
    }
}

fn parse_simd(name: &str) -> PyResult<SimdLevel> {
    match name {
        "scalar" => Ok(SimdLevel::Scalar),
        "avx2" => Ok(SimdLevel::Avx2),
        "avx512" => Ok(SimdLevel::Avx512),
        other => Err(value_error("simd", &format!("expected None, \"scalar\", \"avx2\" or \"avx512\", got {other:?}"))),
    }
}

/// The Python name of a SIMD level (what `Field.simd` and `simd_level()` return).
pub(crate) fn simd_name(level: SimdLevel) -> &'static str {
    match level {
        SimdLevel::Scalar => "scalar",
        SimdLevel::Avx2 => "avx2",
        SimdLevel::Avx512 => "avx512",
    }
}

/// The elements of an optional input (empty when absent).
fn or_empty<'a>(g: &'a Option<convert::Input<'_, f32>>) -> PyResult<&'a [f32]> {
    match g {
        Some(g) => g.as_slice(),
        None => Ok(&[]),
    }
}

/// An optional `(N, width)` (or `(N,)` when `width` is None) upstream gradient.
fn gradient<'py>(
    obj: Option<&Bound<'py, PyAny>>,
    argument: &str,
    n: usize,
    width: Option<usize>,
) -> PyResult<Option<convert::Input<'py, f32>>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else { return Ok(None) };
    let dims = match width {
        None => vec![Dim::Is(n)],
        Some(w) => vec![Dim::Is(n), Dim::Is(w)],
    };
    convert::floats(obj, argument, &dims).map(Some)
}

/// `noise_truncation`: False (a fixed μ), True (the default model) or
/// `(k, sigma_0_m, sigma_per_m2)`; the core checks the numbers.
fn noise_truncation_from(v: &Bound<'_, PyAny>) -> PyResult<Option<NoiseTruncation>> {
    if let Ok(on) = v.extract::<bool>() {
        return Ok(on.then(NoiseTruncation::default));
    }
    let (k, sigma_0_m, sigma_per_m2) = v.extract::<(f64, f64, f64)>().map_err(|_| {
        type_error(
            "noise_truncation",
            &format!("expected a bool or (k, sigma_0_m, sigma_per_m2), got {}", v.get_type()),
        )
    })?;
    Ok(Some(NoiseTruncation { k, sigma_0_m, sigma_per_m2 }))
}

impl PyField {
    /// The core field.
    pub(crate) fn inner(&self) -> &Field {
        &self.inner
    }
}

#[pymethods]
impl PyField {
    /// A field over `views`.
    #[new]
    #[pyo3(signature = (
        views, mu = None, delta = None, depth_interp = None, min_depth_m = None, max_depth_m = None, simd = None,
        noise_truncation = None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        views: &Bound<'_, PyAny>,
        mu: Option<f64>,
        delta: Option<f64>,
        depth_interp: Option<&str>,
        min_depth_m: Option<f64>,
        max_depth_m: Option<f64>,
        simd: Option<&str>,
        noise_truncation: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let d = FieldParams::default();
        let noise_truncation = match noise_truncation {
            None => d.noise_truncation,
            Some(v) => noise_truncation_from(v)?,
        };
        let params = FieldParams {
            mu: mu.unwrap_or(d.mu),
            delta: delta.unwrap_or(d.delta),
            depth_interp: depth_interp.map(names::parse_interp).transpose()?.unwrap_or(d.depth_interp),
            min_depth_m: min_depth_m.unwrap_or(d.min_depth_m),
            max_depth_m: max_depth_m.unwrap_or(d.max_depth_m),
            noise_truncation,
        };
        let simd = simd.map(parse_simd).transpose()?;
        let mut items: Vec<Bound<'_, PyView>> = Vec::new();
        let iter = views.try_iter().map_err(|_| {
            type_error("views", &format!("expected a sequence of d3fields.View, got {}", views.get_type()))
        })?;
        for (i, item) in iter.enumerate() {
            let item = item?;
            let view = item.cast_into::<PyView>().map_err(|e| {
                type_error(
                    &format!("views[{i}]"),
                    &format!("expected a d3fields.View, got {}", e.into_inner().get_type()),
                )
            })?;
            items.push(view);
        }
        // Views are immutable, so their data can be read (and copied into
        // the field) with the GIL released.
        let refs: Vec<&View> = items.iter().map(|v| &v.get().inner).collect();
        let field = compute(py, move || Field::new(refs.into_iter().cloned().collect(), params))?.to_py()?;
        Ok(Self {
            inner: match simd {
                Some(level) => field.with_simd(level),
                None => field,
            },
        })
    }

    /// Descriptor channels C.
    #[getter]
    fn channels(&self) -> usize {
        self.inner.channels()
    }
    /// Instance channels M.
    #[getter]
    fn num_instances(&self) -> usize {
        self.inner.instances()
    }
    /// Whether the views carry colour (so `query(..., color=True)` works).
    #[getter]
    fn has_color(&self) -> bool {
        self.inner.has_color()
    }
    /// Number of views.
    #[getter]
    fn num_views(&self) -> usize {
        self.inner.views().len()
    }
    /// Truncation distance μ, metres.
    #[getter]
    fn mu(&self) -> f64 {
        self.inner.params().mu
    }
    /// The noise truncation `(k, sigma_0_m, sigma_per_m2)`, or None for a
    /// fixed μ.
    #[getter]
    fn noise_truncation(&self) -> Option<(f64, f64, f64)> {
        self.inner.params().noise_truncation.map(|n| (n.k, n.sigma_0_m, n.sigma_per_m2))
    }
    /// Denominator regulariser δ.
    #[getter]
    fn delta(&self) -> f64 {
        self.inner.params().delta
    }
    /// "nearest" or "bilinear".
    #[getter]
    fn depth_interp(&self) -> &'static str {
        names::interp_name(self.inner.params().depth_interp)
    }
    /// Readings nearer than this count as no reading, metres.
    #[getter]
    fn min_depth_m(&self) -> f64 {
        self.inner.params().min_depth_m
    }
    /// Readings farther than this count as no reading, metres (+inf: none).
    #[getter]
    fn max_depth_m(&self) -> f64 {
        self.inner.params().max_depth_m
    }
    /// The instruction set in use: "scalar", "avx2" or "avx512".
    #[getter]
    fn simd(&self) -> &'static str {
        simd_name(self.inner.simd())
    }
    /// The views (copies).
    #[getter]
    fn views(&self) -> Vec<PyView> {
        self.inner.views().iter().map(|v| PyView { inner: v.clone() }).collect()
    }

    /// geometry(points: (N, 3)) -> (d: (N,) float32 metres, valid: (N,) bool)
    ///
    /// The truncated signed distance and whether any view observes each
    /// point (the geometry pass only; fastest).
    fn geometry<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let input = convert::points(points, "points")?;
        let pts = convert::rows3(input.as_slice()?);
        let n = pts.len();
        let g = compute(py, || self.inner.geometry(pts))?.to_py_named(&[("points_in_world", "points")])?;
        Ok((convert::owned(py, g.d, &[n])?, convert::owned(py, g.valid, &[n])?))
    }

    /// query(points: (N, 3), features=..., masks=..., color=..., indices=None) -> dict
    ///
    /// The field at the points (or at `points[indices]`, in that order, for
    /// (K,) integer `indices`). Keys: "d" (N,) float32 metres, "valid" (N,)
    /// bool, and as asked "features" (N, C) float32, "masks" (N, M) float32,
    /// "color" (N, 3) float32 (a `ValueError` if the views carry no colour).
    /// Invalid points get d = mu and zeros elsewhere.
    #[pyo3(signature = (points, features = None, masks = None, color = None, indices = None))]
    fn query<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        features: Option<bool>,
        masks: Option<bool>,
        color: Option<bool>,
        indices: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let indices = indices.filter(|i| !i.is_none()).map(|i| convert::indices(i, "indices")).transpose()?;
        let outputs = query_outputs(features, masks, color);
        // The outputs' size is known from the shape: check it before the
        // points are converted (a broadcast (N, 3) array would be copied first).
        let array = convert::as_ndarray(points, "points")?;
        let rows = array.shape().first().copied().unwrap_or(0);
        let n_out = indices.as_ref().map_or(rows, Vec::len);
        self.inner.check_query_size(n_out, outputs).to_py_named(&[("points_in_world", "points")])?;
        // The array just made (a list is converted once, not twice).
        let input = convert::points(array.as_any(), "points")?;
        let pts = convert::rows3(input.as_slice()?);
        let s = compute(py, || self.inner.query(pts, indices.as_deref(), outputs))?
            .to_py_named(&[("points_in_world", "points")])?;
        let n = s.d.len();
        let out = PyDict::new(py);
        out.set_item("d", convert::owned(py, s.d, &[n])?)?;
        out.set_item("valid", convert::owned(py, s.valid, &[n])?)?;
        if let Some(f) = s.features {
            out.set_item("features", convert::owned(py, f, &[n, self.inner.channels()])?)?;
        }
        if let Some(m) = s.masks {
            out.set_item("masks", convert::owned(py, m, &[n, self.inner.instances()])?)?;
        }
        if let Some(c) = s.color {
            out.set_item("color", convert::owned(py, c, &[n, 3])?)?;
        }
        Ok(out)
    }

    /// backward(points: (N, 3), grad_d=None, grad_f=None, grad_p=None) -> (N, 3) float32
    ///
    /// The vector–Jacobian product dL/dx given the upstream gradients
    /// `grad_d` (N,) = dL/dd, `grad_f` (N, C) = dL/df and `grad_p` (N, M) =
    /// dL/dp (None = zero). Invalid points get zero.
    #[pyo3(signature = (points, grad_d = None, grad_f = None, grad_p = None))]
    fn backward<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        grad_d: Option<&Bound<'py, PyAny>>,
        grad_f: Option<&Bound<'py, PyAny>>,
        grad_p: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let input = convert::points(points, "points")?;
        let pts = convert::rows3(input.as_slice()?);
        let n = pts.len();
        let gd = gradient(grad_d, "grad_d", n, None)?;
        let gf = gradient(grad_f, "grad_f", n, Some(self.inner.channels()))?;
        let gp = gradient(grad_p, "grad_p", n, Some(self.inner.instances()))?;
        let cot = Cotangents { grad_d: or_empty(&gd)?, grad_f: or_empty(&gf)?, grad_p: or_empty(&gp)? };
        let grad_x = compute(py, || self.inner.backward(pts, cot))?.to_py_named(&[("points_in_world", "points")])?;
        convert::owned(py, grad_x.into_flattened(), &[n, 3])
    }

    /// reference(points: (N, 3)) -> dict
    ///
    /// The field by the plain scalar float64 reference implementation (slow;
    /// for tests). Keys: "d" (N,) float64, "valid" (N,) bool, "features"
    /// (N, C), "masks" (N, M), "weight" (N,) (Σ v·w / (δ + Σ v)) and, when the
    /// views carry colour, "color" (N, 3), all float64. Points are converted
    /// to float64.
    fn reference<'py>(&self, py: Python<'py>, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        let input = convert::floats64(points, "points", &[Dim::Any("N"), Dim::Is(3)])?;
        let pts = convert::rows3(input.as_slice()?);
        let (c, m) = (self.inner.channels(), self.inner.instances());
        // Each sample holds C + M + 5 float64 (twice: the samples, then the arrays).
        d3fields_core::limits::buffer_len("points", "the reference output", &[2 * pts.len(), c + m + 5], 8).to_py()?;
        let samples = compute(py, || self.inner.reference(pts))?;
        let n = samples.len();
        let mut d = Vec::with_capacity(n);
        let mut valid = Vec::with_capacity(n);
        let mut weight = Vec::with_capacity(n);
        let mut features = Vec::with_capacity(n * c);
        let mut masks = Vec::with_capacity(n * m);
        let mut color = Vec::with_capacity(if self.inner.has_color() { n * 3 } else { 0 });
        for s in samples {
            d.push(s.d);
            valid.push(s.valid);
            weight.push(s.weight);
            features.extend(s.features);
            masks.extend(s.masks);
            if let Some(rgb) = s.color {
                color.extend(rgb);
            }
        }
        let out = PyDict::new(py);
        out.set_item("d", convert::owned(py, d, &[n])?)?;
        out.set_item("valid", convert::owned(py, valid, &[n])?)?;
        out.set_item("features", convert::owned(py, features, &[n, c])?)?;
        out.set_item("masks", convert::owned(py, masks, &[n, m])?)?;
        out.set_item("weight", convert::owned(py, weight, &[n])?)?;
        if self.inner.has_color() {
            out.set_item("color", convert::owned(py, color, &[n, 3])?)?;
        }
        Ok(out)
    }

    /// grid(bounds: (2, 3), step: float) -> (Grid, d: (nz, ny, nx) float32, valid: (nz, ny, nx) bool)
    ///
    /// The geometry pass on the regular grid `Grid(bounds, step)`: the
    /// signed-distance volume (index `[iz, iy, ix]`) for e.g. marching cubes.
    /// `ValueError` beyond 2^28 nodes.
    fn grid<'py>(
        &self,
        py: Python<'py>,
        bounds: &Bound<'py, PyAny>,
        step: f32,
    ) -> PyResult<(PyGrid, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let grid = grid_from(bounds, step)?;
        let g = compute(py, || self.inner.geometry(&grid.points()))?.to_py()?;
        let [nx, ny, nz] = grid.dims;
        Ok((
            PyGrid { inner: grid },
            convert::owned(py, g.d, &[nz, ny, nx])?,
            convert::owned(py, g.valid, &[nz, ny, nx])?,
        ))
    }

    /// bounds(min_depth_m=None, max_depth_m=None, margin_m=...) -> (2, 3) float32
    ///
    /// The box `[[xmin, ymin, zmin], [xmax, ymax, zmax]]` (metres, world
    /// frame) of every view's back-projected depth readings within
    /// `[min_depth_m, max_depth_m]` (None: the field's own depth range),
    /// grown by `margin_m` on every side (at least 1 mm). `ValueError` for a
    /// bad depth range or margin, or when no view has a reading in range.
    /// Runs with the GIL released.
    #[pyo3(signature = (min_depth_m = None, max_depth_m = None, margin_m = None))]
    fn bounds<'py>(
        &self,
        py: Python<'py>,
        min_depth_m: Option<f64>,
        max_depth_m: Option<f64>,
        margin_m: Option<f64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let p = self.inner.params();
        let params = BoundsParams {
            min_depth_m: min_depth_m.unwrap_or(p.min_depth_m),
            max_depth_m: max_depth_m.unwrap_or(p.max_depth_m),
            margin_m: margin_m.unwrap_or(BoundsParams::default().margin_m),
        };
        let b = compute(py, || Bounds::from_views(self.inner.views(), &params))?.to_py()?;
        crate::mesh::bounds_array(py, &b)
    }

    /// project(projection) -> Field
    ///
    /// The field over the same views with every descriptor map replaced by
    /// `P f_i` (k channels, float32): its descriptor at any point is exactly
    /// `P f(x)` of this field (the fusion is linear in the descriptors), with
    /// depth, masks and colour shared. `projection`: a `Pca` (P = its 3
    /// components; subtract `U m` yourself, or use `Pca.colors` on the wide
    /// field) or a (k, C) float32 array. `ValueError` naming `projection`
    /// for a wrong shape, `TypeError` for another type.
    fn project(&self, py: Python<'_>, projection: &Bound<'_, PyAny>) -> PyResult<Self> {
        let p = projection_from(projection, "projection", self.inner.channels())?.projection();
        let inner = compute(py, || self.inner.project(&p))?.to_py_named(&[("matrix", "projection")])?;
        Ok(Self { inner })
    }

    /// mesh(bounds=None, step=..., iso=..., normals=..., features=..., masks=..., color=..., dense=...,
    /// margin_steps=..., max_blocks=...) -> Mesh
    ///
    /// The level set d = `iso` (metres; 0 = the observed surface) by
    /// marching cubes on the lattice of `step` metres over `bounds` ((2, 3)
    /// `[[xmin, ymin, zmin], [xmax, ymax, zmax]]`; None: the data's bounds,
    /// `bounds(margin_m=mu + step)`), cells with an unobserved corner
    /// skipped, and the field at its vertices: `normals` "central" (central
    /// differences of d, h = 6 mm) or "analytic" (`backward` with dL/dd = 1),
    /// and as asked descriptors, instance probabilities (with the argmax
    /// instance) and colour (only if the views carry colour).
    ///
    /// `features`: True (default: the C channels at every vertex), False,
    /// `"pca"` (the PCA fitted on 4 096 seeded foreground vertices' full
    /// descriptors, then `U f` — 3 channels — at every vertex through the
    /// projected field, and `Mesh.pca` / `Mesh.pca_colors`; no V × C array is
    /// ever made), a `Pca` (its projection and colours) or a (k, C) float32
    /// matrix P (`P f`, k channels). Projections are exact: see `project`.
    ///
    /// By default only blocks of 8³ nodes around the readings are evaluated
    /// (`margin_steps` steps of margin, at most `max_blocks` blocks); the mesh
    /// is the dense one's (same vertices and triangles, vertices in block
    /// order). `dense=True` evaluates every node of `Grid(bounds, step)` (at
    /// most 2^28). Runs with the GIL released; `ValueError` naming the
    /// argument for bad bounds, step, iso, margin, too many nodes or blocks.
    /// An empty mesh is no error: `Mesh.empty_reason` says why.
    #[pyo3(signature = (
        bounds = None, step = None, iso = None, normals = None, features = None, masks = None, color = None,
        dense = None, margin_steps = None, max_blocks = None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn mesh(
        &self,
        py: Python<'_>,
        bounds: Option<&Bound<'_, PyAny>>,
        step: Option<f32>,
        iso: Option<f32>,
        normals: Option<&str>,
        features: Option<&Bound<'_, PyAny>>,
        masks: Option<bool>,
        color: Option<bool>,
        dense: Option<bool>,
        margin_steps: Option<f32>,
        max_blocks: Option<usize>,
    ) -> PyResult<PyMesh> {
        let features = match features.filter(|f| !f.is_none()) {
            None => MeshFeatures::Wide(true),
            Some(f) if f.is_instance_of::<pyo3::types::PyBool>() => MeshFeatures::Wide(f.extract::<bool>()?),
            Some(f) if f.is_instance_of::<pyo3::types::PyString>() => match f.extract::<String>()?.as_str() {
                "pca" => MeshFeatures::Pca,
                other => {
                    return Err(value_error(
                        "features",
                        &format!("expected True, False, \"pca\", a Pca or a (k, C) array, got {other:?}"),
                    ));
                }
            },
            Some(f) => MeshFeatures::Projected(projection_from(f, "features", self.inner.channels())?),
        };
        // Colour is opt-in as in `query` (`VertexOutputs::default()` asks for it).
        let q = query_outputs(None, masks, color);
        let normals = normals.map(names::parse_normals).transpose()?.unwrap_or_default();
        let outputs = VertexOutputs { normals, features: q.features, masks: q.masks, color: q.color };
        let d = SurfaceParams::default();
        let evaluation = match dense {
            Some(true) => Evaluation::Dense,
            Some(false) => Evaluation::Sparse,
            None => d.evaluation,
        };
        let params = SurfaceParams {
            step_m: step.unwrap_or(d.step_m),
            iso_m: iso.unwrap_or(d.iso_m),
            bounds: bounds.filter(|b| !b.is_none()).map(crate::mesh::bounds_from).transpose()?,
            evaluation,
            margin_steps: margin_steps.unwrap_or(d.margin_steps),
            max_blocks: max_blocks.unwrap_or(d.max_blocks),
        };
        crate::mesh::field_mesh(py, &self.inner, &params, outputs, features)
    }

    fn __repr__(&self) -> String {
        format!(
            "Field(num_views={}, channels={}, num_instances={}, color={}, mu={}, delta={}, depth_interp={:?}, \
             min_depth_m={}, max_depth_m={}, simd={:?})",
            self.num_views(),
            self.channels(),
            self.num_instances(),
            self.has_color(),
            self.mu(),
            self.delta(),
            self.depth_interp(),
            self.min_depth_m(),
            self.max_depth_m(),
            self.simd()
        )
    }
}
