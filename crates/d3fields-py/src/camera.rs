//! `Camera`: pinhole intrinsics and a world→camera pose (binds
//! [`d3fields_core::Camera`]).

use d3fields_core::{Camera, Intrinsics};
use nalgebra::{Matrix4, Point3, Vector3};
use pyo3::prelude::*;

use crate::convert::{self, Dim};
use crate::error::{ToPyResult, value_error};

/// Camera(fx, fy, cx, cy, width, height, world_to_camera)
///
/// A calibrated pinhole camera in the OpenCV optical frame (x right, y down,
/// z forward), with pixel centres at integer coordinates.
///
/// `fx, fy`: focal lengths in pixels (> 0); `cx, cy`: principal point in
/// pixels; `width, height`: image size W, H in pixels; `world_to_camera`: a
/// (4, 4) rigid transform (any array-like, converted to float64) mapping world
/// points (metres) into the camera frame. Raises `ValueError` for
/// non-positive focal lengths, a zero image size, or a pose that is not a
/// finite rigid transform (NaN, non-orthonormal rotation, last row other than
/// [0, 0, 0, 1]); `TypeError` for a non-numeric pose.
#[pyclass(frozen, name = "Camera", module = "d3fields")]
#[derive(Debug, Clone)]
pub struct PyCamera {
    pub(crate) inner: Camera,
}

/// An image size as `usize`, or `ValueError` naming it.
fn image_size(name: &str, value: i64) -> PyResult<usize> {
    usize::try_from(value).map_err(|_| value_error(name, &format!("must be a positive image size, got {value}")))
}

fn matrix4(m: &Matrix4<f64>) -> Vec<f64> {
    // nalgebra is column-major; numpy wants row-major.
    m.transpose().as_slice().to_vec()
}

fn point3(obj: &Bound<'_, PyAny>, argument: &str) -> PyResult<Vector3<f64>> {
    let input = convert::floats64(obj, argument, &[Dim::Is(3)])?;
    Ok(Vector3::from_column_slice(input.as_slice()?))
}

#[pymethods]
impl PyCamera {
    /// A camera from intrinsics and a (4, 4) world→camera pose.
    #[new]
    #[pyo3(signature = (fx, fy, cx, cy, width, height, world_to_camera))]
    fn new(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: i64,
        height: i64,
        world_to_camera: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let k = Intrinsics::new(fx, fy, cx, cy, image_size("width", width)?, image_size("height", height)?).to_py()?;
        let pose = convert::floats64(world_to_camera, "world_to_camera", &[Dim::Is(4), Dim::Is(4)])?;
        let m = Matrix4::from_row_slice(pose.as_slice()?);
        Ok(Self { inner: Camera::new(k, m).to_py()? })
    }

    /// Camera.look_at(fx, fy, cx, cy, width, height, eye, target, up=(0, 0, 1))
    ///
    /// A camera at `eye` (3,) looking at `target` (3,), world frame, metres,
    /// with the image's "up" as close to `up` (3,) as possible.
    #[staticmethod]
    #[pyo3(signature = (fx, fy, cx, cy, width, height, eye, target, up = None))]
    #[allow(clippy::too_many_arguments)]
    fn look_at(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: i64,
        height: i64,
        eye: &Bound<'_, PyAny>,
        target: &Bound<'_, PyAny>,
        up: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let k = Intrinsics::new(fx, fy, cx, cy, image_size("width", width)?, image_size("height", height)?).to_py()?;
        let up = match up {
            Some(u) => point3(u, "up")?,
            None => Vector3::z(),
        };
        let eye = Point3::from(point3(eye, "eye")?);
        let target = Point3::from(point3(target, "target")?);
        Ok(Self { inner: Camera::look_at(k, eye, target, up).to_py()? })
    }

    /// Focal length along x, pixels.
    #[getter]
    fn fx(&self) -> f64 {
        self.inner.intrinsics().fx
    }
    /// Focal length along y, pixels.
    #[getter]
    fn fy(&self) -> f64 {
        self.inner.intrinsics().fy
    }
    /// Principal point x, pixels.
    #[getter]
    fn cx(&self) -> f64 {
        self.inner.intrinsics().cx
    }
    /// Principal point y, pixels.
    #[getter]
    fn cy(&self) -> f64 {
        self.inner.intrinsics().cy
    }
    /// Image width W, pixels.
    #[getter]
    fn width(&self) -> usize {
        self.inner.intrinsics().width
    }
    /// Image height H, pixels.
    #[getter]
    fn height(&self) -> usize {
        self.inner.intrinsics().height
    }

    /// The (3, 3) intrinsic matrix K, float64 (a new array).
    #[getter]
    fn intrinsic_matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let k = self.inner.intrinsics().matrix().transpose();
        convert::owned(py, k.as_slice().to_vec(), &[3, 3])
    }

    /// The (4, 4) world→camera transform, float64 (a new array).
    #[getter]
    fn world_to_camera<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        convert::owned(py, matrix4(self.inner.world_to_camera()), &[4, 4])
    }

    /// The (4, 4) camera→world transform (the camera's pose), float64.
    #[getter]
    fn camera_to_world<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        convert::owned(py, matrix4(&self.inner.camera_to_world()), &[4, 4])
    }

    /// The camera centre in the world frame, (3,) float64, metres.
    #[getter]
    fn center<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let c = self.inner.center_in_world();
        convert::owned(py, vec![c.x, c.y, c.z], &[3])
    }

    /// project(points: (N, 3)) -> (uv: (N, 2) float64 pixels, z: (N,) float64 metres)
    ///
    /// Projects world points; `uv` is meaningful only where `z > 0`.
    fn project<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let input = convert::floats64(points, "points", &[Dim::Any("N"), Dim::Is(3)])?;
        let pts = convert::rows3(input.as_slice()?);
        let mut uv = Vec::with_capacity(pts.len() * 2);
        let mut z = Vec::with_capacity(pts.len());
        for p in pts {
            let (u, v, depth) = self.inner.project(Point3::new(p[0], p[1], p[2]));
            uv.extend([u, v]);
            z.push(depth);
        }
        Ok((convert::owned(py, uv, &[pts.len(), 2])?, convert::owned(py, z, &[pts.len()])?))
    }

    fn __repr__(&self) -> String {
        let k = self.inner.intrinsics();
        let c = self.inner.center_in_world();
        format!(
            "Camera(fx={}, fy={}, cx={}, cy={}, width={}, height={}, center=[{:.4}, {:.4}, {:.4}])",
            k.fx, k.fy, k.cx, k.cy, k.width, k.height, c.x, c.y, c.z
        )
    }
}
