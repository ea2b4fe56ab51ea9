//! `ReferenceLayout`, `load_reference_frame`, `write_reference_frame`: the
//! reference implementation's data layout (binds [`d3fields_core::dataset`]).

use std::path::PathBuf;

use d3fields_core::dataset::{ColorImage, LabelProvider, ReferenceLayout, write_frame};
use pyo3::prelude::*;

use crate::camera::PyCamera;
use crate::descriptor_provider::{self, Pending};
use crate::error::{ToPyResult, compute, value_error};
use crate::view::{PyView, views_arg};

/// ReferenceLayout(root)
///
/// A folder in the reference implementation's layout:
///
/// ```text
/// <root>/camera_<i>/color/<t>.png          8-bit RGB
/// <root>/camera_<i>/depth/<t>.png          16-bit depth, millimetres (0 = no reading)
/// <root>/camera_<i>/camera_extrinsics.npy  float64 (4, 4) world→camera
/// <root>/camera_<i>/camera_params.npy      float64 (4,) fx, fy, cx, cy (pixels)
/// ```
///
/// Cameras `camera_0, camera_1, …` are counted from 0 while consecutive.
/// Raises `OSError` if `root` is not a directory, `ValueError` if it has no
/// `camera_0`.
#[pyclass(frozen, name = "ReferenceLayout", module = "d3fields")]
pub struct PyReferenceLayout {
    inner: ReferenceLayout,
}

/// `ReferenceLayout::load_frame` with optional Python providers.
fn load(
    py: Python<'_>,
    layout: &ReferenceLayout,
    t: &str,
    features: Option<&Bound<'_, PyAny>>,
    labels: Option<&Bound<'_, PyAny>>,
    num_instances: Option<usize>,
) -> PyResult<Vec<PyView>> {
    let features = descriptor_provider::callable(features, "features")?;
    let labels = descriptor_provider::callable(labels, "labels")?;
    let labels = descriptor_provider::labels_with_count(labels, num_instances)?;
    let pending = Pending::default();
    let descriptors = |image: ColorImage<'_>| descriptor_provider::descriptors(features.as_ref(), &pending, image);
    let label_fn = |camera: usize, image: ColorImage<'_>| match &labels {
        Some((f, m)) => descriptor_provider::labels(f, *m, &pending, camera, image),
        None => Ok((vec![0; image.width * image.height], 1)),
    };
    let has_labels = labels.is_some();
    let result = compute(py, || {
        let label_provider: Option<&LabelProvider<'_>> = if has_labels { Some(&label_fn) } else { None };
        layout.load_frame(t, &descriptors, label_provider)
    })?;
    let views = pending.finish(result)?;
    Ok(views.into_iter().map(|inner| PyView { inner }).collect())
}

#[pymethods]
impl PyReferenceLayout {
    /// Opens `root`.
    #[new]
    fn new(root: PathBuf) -> PyResult<Self> {
        Ok(Self { inner: ReferenceLayout::open(root).to_py()? })
    }

    /// The root folder.
    #[getter]
    fn root(&self) -> PathBuf {
        self.inner.root().to_path_buf()
    }

    /// Number of cameras.
    #[getter]
    fn num_cameras(&self) -> usize {
        self.inner.num_cameras()
    }

    /// frames() -> list[str]: the frame names `<t>` of
    /// `camera_0/color/*.png`, numerically sorted where they are numbers.
    fn frames(&self) -> PyResult<Vec<String>> {
        self.inner.frames().to_py()
    }

    /// camera(i, width, height) -> Camera: camera `i` from its two `.npy`
    /// files, for images of `width` × `height` pixels.
    fn camera(&self, i: usize, width: usize, height: usize) -> PyResult<PyCamera> {
        if i >= self.inner.num_cameras() {
            return Err(value_error("i", &format!("camera {i} does not exist ({} cameras)", self.inner.num_cameras())));
        }
        Ok(PyCamera { inner: self.inner.camera(i, width, height).to_py()? })
    }

    /// load_frame(t, features=None, labels=None, num_instances=None) -> list[View]
    ///
    /// Frame `t` of every camera as views (camera `i` is view `i`): depth
    /// (metres, 1 mm steps), colour (8-bit values / 255), camera.
    /// Descriptors come from `features(rgb: (H, W, 3) uint8) -> (h, w, C)`
    /// (e.g. a `d3fields.features.DINOv2Extractor`), or, when None, from the
    /// core's colour stand-in (10 × 10-pixel cell mean colours, 3 channels;
    /// not semantic). Masks come from `labels(camera: int, rgb) -> (H, W)`
    /// integer labels with `num_instances` channels (required with
    /// `labels`), or are all background (one channel). Runs with the GIL
    /// released, taking it back for each callable; an exception a callable
    /// raises propagates. Raises `OSError` for a missing file, `ValueError`
    /// for a malformed one (wrong PNG type, npy dtype or shape).
    #[pyo3(signature = (t, features = None, labels = None, num_instances = None))]
    fn load_frame(
        &self,
        py: Python<'_>,
        t: &str,
        features: Option<&Bound<'_, PyAny>>,
        labels: Option<&Bound<'_, PyAny>>,
        num_instances: Option<usize>,
    ) -> PyResult<Vec<PyView>> {
        load(py, &self.inner, t, features, labels, num_instances)
    }

    fn __repr__(&self) -> String {
        format!(
            "ReferenceLayout({:?}, num_cameras={})",
            self.inner.root().display().to_string(),
            self.inner.num_cameras()
        )
    }
}

/// load_reference_frame(root, t, features=None, labels=None, num_instances=None) -> list[View]
///
/// `ReferenceLayout(root).load_frame(t, ...)`.
#[pyfunction]
#[pyo3(signature = (root, t, features = None, labels = None, num_instances = None))]
pub fn load_reference_frame(
    py: Python<'_>,
    root: PathBuf,
    t: &str,
    features: Option<&Bound<'_, PyAny>>,
    labels: Option<&Bound<'_, PyAny>>,
    num_instances: Option<usize>,
) -> PyResult<Vec<PyView>> {
    let layout = ReferenceLayout::open(root).to_py()?;
    load(py, &layout, t, features, labels, num_instances)
}

/// write_reference_frame(root, t, views) -> None
///
/// Writes frame `t` of `views` (each with colour) in the reference layout
/// under `root`, creating folders and rewriting the `.npy` files: colour in
/// [0, 1] as 8-bit RGB PNG, depth rounded to millimetres as 16-bit PNG
/// (beyond 65.535 m or missing → 0), extrinsics and intrinsics as float64
/// `.npy`. Loading it back gives the same views up to that quantisation.
/// GIL released. Raises `ValueError` for a view without colour, `OSError`
/// if a file cannot be written.
#[pyfunction]
pub fn write_reference_frame(py: Python<'_>, root: PathBuf, t: &str, views: &Bound<'_, PyAny>) -> PyResult<()> {
    let views = views_arg(views)?;
    compute(py, || write_frame(&root, t, &views))?.to_py()
}
