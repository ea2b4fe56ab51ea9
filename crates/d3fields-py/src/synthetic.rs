//! `d3fields.synthetic`: the core's analytic tabletop scene (binds
//! [`d3fields_core::synthetic`]), for tests and examples without data files.

use d3fields_core::limits;
use d3fields_core::synthetic::{
    Motion, RenderSpec, Tabletop, corner_cameras as core_corner_cameras, w1_cameras as core_w1_cameras, w1_scene,
};
use nalgebra::{Point3, Vector3};
use pyo3::prelude::*;

use crate::camera::PyCamera;
use crate::convert::{self, Dim};
use crate::defaults;
use crate::error::{ToPyResult, compute, type_error, value_error};
use crate::view::PyView;

/// Tabletop(channels=..., seed=...)
///
/// An analytic scene — the table plane z = 0 and three axis-aligned boxes —
/// rendered into `View`s by exact ray casting. Labels are box index + 1
/// (0 = table); the descriptor of a surface point x is
/// `sin(ω_c · x + φ_c)` per channel c with ω, φ drawn from `seed`
/// (synthetic, not DINOv2).
#[pyclass(frozen, name = "Tabletop", module = "d3fields.synthetic")]
#[derive(Debug, Clone)]
pub struct PyTabletop {
    inner: Tabletop,
}

/// Three coordinates, as a Python tuple.
type Triple = (f64, f64, f64);

fn triple(v: [f64; 3]) -> Triple {
    (v[0], v[1], v[2])
}

/// `(channels, seed)` of a tabletop, each left out from [`defaults`].
/// The arguments with their defaults; `MemoryError` for more channels than
/// [`d3fields_core::limits::MAX_CHANNELS`].
fn tabletop_args(channels: Option<usize>, seed: Option<u64>) -> PyResult<(usize, u64)> {
    let channels = channels.unwrap_or(defaults::TABLETOP_CHANNELS);
    limits::check_count("channels", channels, limits::MAX_CHANNELS, "MAX_CHANNELS").to_py()?;
    Ok((channels, seed.unwrap_or(defaults::TABLETOP_SEED)))
}

#[pymethods]
impl PyTabletop {
    /// The default tabletop with `channels` descriptor channels.
    #[new]
    #[pyo3(signature = (channels = None, seed = None))]
    fn new(channels: Option<usize>, seed: Option<u64>) -> PyResult<Self> {
        let (channels, seed) = tabletop_args(channels, seed)?;
        Ok(Self { inner: Tabletop::new(channels, seed) })
    }

    /// Tabletop.w1(channels=..., seed=...) -> Tabletop
    ///
    /// The W1 workload's scene: table top at z = −0.15 m with four boxes.
    #[staticmethod]
    #[pyo3(signature = (channels = None, seed = None))]
    fn w1(channels: Option<usize>, seed: Option<u64>) -> PyResult<Self> {
        let (channels, seed) = tabletop_args(channels, seed)?;
        Ok(Self { inner: w1_scene(channels, seed) })
    }

    /// with_motion(box, yaw, translation) -> Tabletop
    ///
    /// A copy of the scene with box `box` (0-based; label box + 1) rotated by
    /// `yaw` radians about the vertical axis through its centre, then moved
    /// by `translation` (3,) metres, from its original placement. Its
    /// descriptors move with it (they live in the box's frame).
    fn with_motion(&self, r#box: usize, yaw: f64, translation: &Bound<'_, PyAny>) -> PyResult<Self> {
        let t = convert::floats64(translation, "translation", &[Dim::Is(3)])?;
        let t = t.as_slice()?;
        let mut inner = self.inner.clone();
        let n = inner.boxes.len();
        let slot = inner
            .motions
            .get_mut(r#box)
            .ok_or_else(|| value_error("box", &format!("index {} is out of range for {n} boxes", r#box)))?;
        *slot = Motion { yaw, translation: [t[0], t[1], t[2]] };
        Ok(Self { inner })
    }

    /// Each box's motion as (yaw radians, (tx, ty, tz) metres).
    #[getter]
    fn motions(&self) -> Vec<(f64, Triple)> {
        self.inner.motions.iter().map(|m| (m.yaw, triple(m.translation))).collect()
    }

    /// object_to_world(box, points: (N, 3)) -> (N, 3) float64: points of box
    /// `box`'s original frame in the world after its motion.
    fn object_to_world<'py>(
        &self,
        py: Python<'py>,
        r#box: usize,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        if r#box >= self.inner.boxes.len() {
            return Err(value_error(
                "box",
                &format!("index {} is out of range for {} boxes", r#box, self.inner.boxes.len()),
            ));
        }
        let input = convert::floats64(points, "points", &[Dim::Any("N"), Dim::Is(3)])?;
        let pts = convert::rows3(input.as_slice()?);
        let out: Vec<f64> = pts
            .iter()
            .flat_map(|p| {
                let q = self.inner.object_to_world(r#box, Point3::new(p[0], p[1], p[2]));
                [q.x, q.y, q.z]
            })
            .collect();
        convert::owned(py, out, &[pts.len(), 3])
    }

    /// world_to_object(box, points: (N, 3)) -> (N, 3) float64: world points in
    /// box `box`'s original frame (the inverse of `object_to_world`).
    fn world_to_object<'py>(
        &self,
        py: Python<'py>,
        r#box: usize,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        if r#box >= self.inner.boxes.len() {
            return Err(value_error(
                "box",
                &format!("index {} is out of range for {} boxes", r#box, self.inner.boxes.len()),
            ));
        }
        let input = convert::floats64(points, "points", &[Dim::Any("N"), Dim::Is(3)])?;
        let pts = convert::rows3(input.as_slice()?);
        let out: Vec<f64> = pts
            .iter()
            .flat_map(|p| {
                let q = self.inner.world_to_object(r#box, Point3::new(p[0], p[1], p[2]));
                [q.x, q.y, q.z]
            })
            .collect();
        convert::owned(py, out, &[pts.len(), 3])
    }

    /// Height of the table plane, metres.
    #[getter]
    fn table_z(&self) -> f64 {
        self.inner.table_z
    }
    /// Descriptor channels C.
    #[getter]
    fn channels(&self) -> usize {
        self.inner.channels
    }
    /// The boxes as ((xmin, ymin, zmin), (xmax, ymax, zmax)), metres; box k has label k + 1.
    #[getter]
    fn boxes(&self) -> Vec<(Triple, Triple)> {
        self.inner.boxes.iter().map(|b| (triple(b.min), triple(b.max))).collect()
    }

    /// render(camera, grid_rows=..., grid_cols=..., color=...) -> View
    ///
    /// Exact z-depth (0 where nothing is hit), the (H, W) label image with
    /// M = boxes + 1 instances, (grid_rows, grid_cols, C) descriptors sampled
    /// at each cell centre's ray, and an (H, W, 3) colour by label if `color`.
    #[pyo3(signature = (camera, grid_rows = None, grid_cols = None, color = None))]
    fn render(
        &self,
        py: Python<'_>,
        camera: &Bound<'_, PyAny>,
        grid_rows: Option<usize>,
        grid_cols: Option<usize>,
        color: Option<bool>,
    ) -> PyResult<PyView> {
        let camera = camera
            .cast::<PyCamera>()
            .map_err(|_| type_error("camera", &format!("expected a d3fields.Camera, got {}", camera.get_type())))?;
        let camera = &camera.get().inner;
        let d = RenderSpec::default();
        let spec = RenderSpec {
            grid_rows: grid_rows.unwrap_or(d.grid_rows),
            grid_cols: grid_cols.unwrap_or(d.grid_cols),
            color: color.unwrap_or(d.color),
        };
        let view = compute(py, || self.inner.render(camera, &spec))?.to_py()?;
        Ok(PyView { inner: view })
    }

    /// descriptor(points: (N, 3)) -> (N, C) float32
    ///
    /// The synthetic descriptor function at world points (metres; converted
    /// to float64).
    fn descriptor<'py>(&self, py: Python<'py>, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let input = convert::floats64(points, "points", &[Dim::Any("N"), Dim::Is(3)])?;
        let pts = convert::rows3(input.as_slice()?);
        let c = self.inner.channels;
        let mut out = vec![0.0f32; pts.len() * c];
        if c > 0 {
            for (p, o) in pts.iter().zip(out.chunks_mut(c)) {
                self.inner.descriptor(Point3::new(p[0], p[1], p[2]), o);
            }
        }
        convert::owned(py, out, &[pts.len(), c])
    }

    /// cast(origin: (3,), direction: (3,)) -> (distance, label) | None
    ///
    /// The first surface hit along `origin + s * direction` (`direction` is
    /// normalised): distance s in metres and the label (0 = table).
    fn cast(&self, origin: &Bound<'_, PyAny>, direction: &Bound<'_, PyAny>) -> PyResult<Option<(f64, u16)>> {
        let o = convert::floats64(origin, "origin", &[Dim::Is(3)])?;
        let d = convert::floats64(direction, "direction", &[Dim::Is(3)])?;
        let dir = Vector3::from_column_slice(d.as_slice()?);
        let Some(dir) = dir.try_normalize(1e-12) else {
            return Err(crate::error::value_error("direction", "must be a non-zero finite vector"));
        };
        Ok(self.inner.cast(Point3::from_slice(o.as_slice()?), dir))
    }

    fn __repr__(&self) -> String {
        format!("Tabletop(channels={}, boxes={})", self.inner.channels, self.inner.boxes.len())
    }
}

/// corner_cameras(width=..., height=..., f=..., distance=..., height_m=...) -> list[Camera]
///
/// The four corner cameras of the reference workload: W × H images, focal
/// length `f` pixels, principal point at the image centre, at `distance`
/// metres from the table centre horizontally and `height_m` metres above it,
/// looking at the origin with +z up.
#[pyfunction]
#[pyo3(signature = (width = None, height = None, f = None, distance = None, height_m = None))]
pub fn corner_cameras(
    width: Option<usize>,
    height: Option<usize>,
    f: Option<f64>,
    distance: Option<f64>,
    height_m: Option<f64>,
) -> PyResult<Vec<PyCamera>> {
    let d = defaults::CORNER_CAMERAS;
    let cams = core_corner_cameras(
        width.unwrap_or(d.width_px),
        height.unwrap_or(d.height_px),
        f.unwrap_or(d.focal_px),
        distance.unwrap_or(d.distance_m),
        height_m.unwrap_or(d.height_m),
    )
    .to_py()?;
    Ok(cams.into_iter().map(|inner| PyCamera { inner }).collect())
}

/// w1_cameras(width=..., height=..., f=...) -> list[Camera]
///
/// The W1 workload's four corner cameras: 0.8 m from the table centre
/// horizontally, 0.6 m above the table (z = −0.15 m), looking at its centre.
#[pyfunction]
#[pyo3(signature = (width = None, height = None, f = None))]
pub fn w1_cameras(width: Option<usize>, height: Option<usize>, f: Option<f64>) -> PyResult<Vec<PyCamera>> {
    let d = defaults::CORNER_CAMERAS;
    let cams =
        core_w1_cameras(width.unwrap_or(d.width_px), height.unwrap_or(d.height_px), f.unwrap_or(d.focal_px)).to_py()?;
    Ok(cams.into_iter().map(|inner| PyCamera { inner }).collect())
}
