//! `Recorder` and `Replay`: MCAP recordings with Foxglove schemas (binds
//! [`d3fields_core::record`]; topics and frames are listed there and in the
//! core's MESH.md).

use std::path::PathBuf;

use d3fields_core::descriptor_provider::ColorImage;
use d3fields_core::record::{LinkFrame, PushMark, Recorder, Replay};
use nalgebra::Matrix4;
use pyo3::prelude::*;

use crate::convert::{self, Dim};
use crate::defaults;
use crate::descriptor_provider::{self, Pending};
use crate::error::{ToPyNamed, ToPyResult, compute, type_error, value_error};
use crate::shared::Shared;
use crate::view::{PyView, views_arg};

/// Recorder(path)
///
/// Creates (or truncates) the MCAP file `path` and logs to it with Foxglove
/// schemas: views (`/camera_<i>/color/image` rgb8, `/camera_<i>/depth/image`
/// 32FC1 metres, `/camera_<i>/calibration`, `/tf`), field point clouds
/// (`/field/points`), meshes (`/field/mesh`), joint states, keypoints and
/// planned pushes. Times are nanoseconds (`t_ns`, below 2³² s). Call
/// `finish()` (or use `with Recorder(path) as rec:`) to write the summary;
/// a recorder that is only dropped is finished silently. Raises `OSError` if
/// the file cannot be created. A `Recorder` may be shared between Python
/// threads: each call waits for the one in progress (records never
/// interleave).
#[pyclass(frozen, name = "Recorder", module = "d3fields")]
pub struct PyRecorder {
    inner: Shared<Option<Recorder>>,
    path: PathBuf,
}

fn colors_arg(obj: &Bound<'_, PyAny>, argument: &str, n: usize) -> PyResult<Vec<[u8; 3]>> {
    Ok(convert::bytes(obj, argument, &[Dim::Is(n), Dim::Is(3)])?.as_chunks::<3>().0.to_vec())
}

impl PyRecorder {
    /// `log` on the open recorder (GIL released, waiting for other
    /// threads' calls), `ValueError` once it is finished.
    /// Errors name the Python arguments (`points`, `vertices`, `faces`).
    fn log(&self, py: Python<'_>, log: impl Send + FnOnce(&mut Recorder) -> d3fields_core::Result<()>) -> PyResult<()> {
        self.inner
            .write(py, |slot| slot.as_mut().map(log))?
            .ok_or_else(|| value_error("self", "the recorder is finished"))?
            .to_py_named(&[("points_in_world", "points"), ("positions_in_world", "vertices"), ("triangles", "faces")])
    }
}

#[pymethods]
impl PyRecorder {
    /// Creates the file.
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let rec = compute(py, || Recorder::create(&path))?.to_py()?;
        Ok(Self { inner: Shared::new(Some(rec)), path })
    }

    /// The file's path.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// Whether `finish()` was called.
    #[getter]
    fn finished(&self, py: Python<'_>) -> PyResult<bool> {
        self.inner.read(py, Option::is_none)
    }

    /// log_views(t_ns, views) -> None
    ///
    /// Logs every view at `t_ns`: colour (values in [0, 1] stored as 8
    /// bits), depth (float32 metres, no reading = 0), calibration and the
    /// `world → camera_<i>_optical` transforms; view `i` is camera `i`. Every
    /// view must have colour (a replayed frame is colour and depth): a view
    /// without it raises `ValueError` and nothing is logged. GIL released.
    fn log_views(&self, py: Python<'_>, t_ns: u64, views: &Bound<'_, PyAny>) -> PyResult<()> {
        let views = views_arg(views)?;
        self.log(py, |rec| rec.log_views(t_ns, &views))
    }

    /// log_point_cloud(t_ns, points, colors) -> None
    ///
    /// Logs (N, 3) points (world frame, metres) with (N, 3) uint8 RGB colours
    /// (e.g. `Pca.colors`) on `/field/points`.
    fn log_point_cloud(
        &self,
        py: Python<'_>,
        t_ns: u64,
        points: &Bound<'_, PyAny>,
        colors: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let p = convert::points(points, "points")?;
        let pts = convert::rows3(p.as_slice()?);
        let colors = colors_arg(colors, "colors", pts.len())?;
        self.log(py, |rec| rec.log_point_cloud(t_ns, pts, &colors))
    }

    /// log_mesh(t_ns, id, vertices, faces, colors) -> None
    ///
    /// Logs a triangle mesh — (V, 3) vertices (world, metres), (F, 3) vertex
    /// indices, (V, 3) uint8 colours — as entity `id` on `/field/mesh`; a
    /// later mesh with the same id replaces it (e.g. `mesh.vertices`,
    /// `mesh.faces`, `pca.colors(mesh.features)`).
    fn log_mesh(
        &self,
        py: Python<'_>,
        t_ns: u64,
        id: &str,
        vertices: &Bound<'_, PyAny>,
        faces: &Bound<'_, PyAny>,
        colors: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let v = convert::points(vertices, "vertices")?;
        let verts = convert::rows3(v.as_slice()?);
        let f = convert::as_ndarray(faces, "faces")?;
        convert::check_shape(&f, "faces", &[Dim::Any("F"), Dim::Is(3)])?;
        let f = convert::contiguous::<u32>(&f, "faces", convert::Kinds::Integer, "uint32")?;
        let tris = convert::rows3(f.as_slice()?);
        let colors = colors_arg(colors, "colors", verts.len())?;
        self.log(py, |rec| rec.log_mesh(t_ns, id, verts, tris, &colors))
    }

    /// log_link_frames(t_ns, links) -> None
    ///
    /// Logs robot link frames on `/tf`: `links` is a sequence of
    /// `(parent, child, parent_from_child (4, 4) rigid)`.
    fn log_link_frames(&self, py: Python<'_>, t_ns: u64, links: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut frames = Vec::new();
        let iter =
            links.try_iter().map_err(|_| type_error("links", "expected a sequence of (parent, child, (4, 4) pose)"))?;
        for (i, item) in iter.enumerate() {
            let item = item?;
            let name = format!("links[{i}]");
            let (parent, child, pose): (String, String, Bound<'_, PyAny>) = item.extract().map_err(|_| {
                type_error(&name, "expected a tuple (parent: str, child: str, parent_from_child: (4, 4))")
            })?;
            let m = convert::floats64(&pose, &format!("{name}.parent_from_child"), &[Dim::Is(4), Dim::Is(4)])?;
            frames.push(LinkFrame { parent, child, parent_from_child: Matrix4::from_row_slice(m.as_slice()?) });
        }
        self.log(py, |rec| rec.log_link_frames(t_ns, &frames))
    }

    /// log_joint_states(t_ns, names, positions) -> None
    ///
    /// Logs joint positions (radians or metres) by name on
    /// `/robot/joint_states` (e.g. `sim.joint_positions`).
    fn log_joint_states(
        &self,
        py: Python<'_>,
        t_ns: u64,
        names: Vec<String>,
        positions: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let p = convert::floats64(positions, "positions", &[Dim::Is(names.len())])?;
        let positions = p.as_slice()?;
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        self.log(py, |rec| rec.log_joint_states(t_ns, &names, positions))
    }

    /// log_keypoints(t_ns, points, radius_m=..., color=...) -> None
    ///
    /// Logs (N, 3) keypoints (world, metres) as spheres of `radius_m` on
    /// `/keypoints`, coloured `color` (RGB bytes, default red).
    #[pyo3(signature = (t_ns, points, radius_m = None, color = None))]
    fn log_keypoints(
        &self,
        py: Python<'_>,
        t_ns: u64,
        points: &Bound<'_, PyAny>,
        radius_m: Option<f64>,
        color: Option<(u8, u8, u8)>,
    ) -> PyResult<()> {
        let radius_m = radius_m.unwrap_or(defaults::KEYPOINT_RADIUS_M);
        let color = color.unwrap_or(defaults::KEYPOINT_COLOR);
        let p = convert::points(points, "points")?;
        let pts = convert::rows3(p.as_slice()?);
        self.log(py, |rec| rec.log_keypoints(t_ns, pts, radius_m, [color.0, color.1, color.2]))
    }

    /// log_pushes(t_ns, pushes) -> None
    ///
    /// Logs planned pushes as arrows on `/plan/pushes`: `pushes` is (P, 2, 3)
    /// — start and end points, world frame, metres.
    fn log_pushes(&self, py: Python<'_>, t_ns: u64, pushes: &Bound<'_, PyAny>) -> PyResult<()> {
        let p = convert::floats64(pushes, "pushes", &[Dim::Any("P"), Dim::Is(2), Dim::Is(3)])?;
        let list: Vec<PushMark> = p
            .as_slice()?
            .as_chunks::<6>()
            .0
            .iter()
            .map(|r| PushMark { start_in_world: [r[0], r[1], r[2]], end_in_world: [r[3], r[4], r[5]] })
            .collect();
        self.log(py, |rec| rec.log_pushes(t_ns, &list))
    }

    /// finish() -> None
    ///
    /// Writes the summary and index and closes the file; later calls raise
    /// `ValueError`. Calling it twice is harmless.
    fn finish(&self, py: Python<'_>) -> PyResult<()> {
        self.inner.write(py, |slot| slot.take().map(Recorder::finish))?.transpose().to_py().map(|_| ())
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    fn __exit__(
        &self,
        py: Python<'_>,
        _exc_type: &Bound<'_, PyAny>,
        _exc: &Bound<'_, PyAny>,
        _tb: &Bound<'_, PyAny>,
    ) -> PyResult<bool> {
        self.finish(py)?;
        Ok(false)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let finished = self.finished(py)?;
        Ok(format!("Recorder({:?}{})", self.path.display().to_string(), if finished { ", finished" } else { "" }))
    }
}

/// Replay(path)
///
/// The RGB-D content of an MCAP recording (any file with protobuf
/// `foxglove.RawImage`, `CameraCalibration` and `FrameTransform(s)`
/// channels, not only a `Recorder`'s), read and indexed once. Raises
/// `OSError` if the file cannot be read, `ValueError` if it is not a valid
/// MCAP.
#[pyclass(frozen, name = "Replay", module = "d3fields")]
pub struct PyReplay {
    inner: Replay,
}

#[pymethods]
impl PyReplay {
    /// Reads and indexes the file (GIL released).
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        Ok(Self { inner: compute(py, || Replay::open(&path))?.to_py()? })
    }

    /// Log times (ns, ascending) at which at least one camera has both a
    /// colour and a depth image.
    #[getter]
    fn times_ns(&self) -> Vec<u64> {
        self.inner.times_ns()
    }

    /// load(t_ns, features=None) -> list[View]
    ///
    /// The views of every camera with colour and depth at `t_ns`, sorted by
    /// frame id: depth (metres), colour (8-bit values / 255), camera
    /// (intrinsics from the calibration's K, pose from the transforms),
    /// all-background masks (one instance channel). Descriptors come from
    /// `features(rgb: (H, W, 3) uint8) -> (h, w, C)` (e.g. a
    /// `d3fields.features.DINOv2Extractor`), or, when None, from the core's
    /// colour stand-in (10 × 10-pixel cell mean colours, 3 channels; not
    /// semantic). The views are built with the GIL released; it is taken back
    /// for each `features` call, and an exception it raises propagates.
    /// Raises `ValueError` for a time without images or an incomplete camera.
    #[pyo3(signature = (t_ns, features = None))]
    fn load(&self, py: Python<'_>, t_ns: u64, features: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<PyView>> {
        let features = descriptor_provider::callable(features, "features")?;
        let pending = Pending::default();
        let provider = |image: ColorImage<'_>| descriptor_provider::descriptors(features.as_ref(), &pending, image);
        let result = compute(py, || self.inner.load(t_ns, &provider))?;
        let views = pending.finish(result)?;
        Ok(views.into_iter().map(|inner| PyView { inner }).collect())
    }

    fn __repr__(&self) -> String {
        format!("Replay({} RGB-D frames)", self.inner.times_ns().len())
    }
}
