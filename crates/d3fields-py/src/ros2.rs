//! `Ros2Bag`: rosbag2 MCAP recordings read into views (binds
//! [`d3fields_core::ros2`]).

use std::path::PathBuf;
use std::sync::Arc;

use d3fields_core::descriptor_provider::{ColorImage, LabelProvider};
use d3fields_core::ros2::{Bag, FrameCursor, SyncParams};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::descriptor_provider::{self, Pending};
use crate::error::{ToPyResult, compute, value_error};
use crate::shared::Shared;
use crate::view::PyView;

/// Ros2Bag(path, world_frame=..., tolerance_s=..., undistort=..., resample_depth=..., skip_bad=...)
///
/// A ROS 2 recording (rosbag2 MCAP, CDR `sensor_msgs`/`tf2_msgs`), read
/// once with the GIL released. Cameras are found by the RealSense driver's
/// topics: `/<cam>/color/image_raw` (`Image`, or `.../compressed` JPEG/PNG),
/// `/<cam>/aligned_depth_to_color/image_raw` or
/// `/<cam>/depth/image_rect_raw` (`16UC1` mm or `32FC1` m), and
/// `/<cam>/color/camera_info`; poses come from `/tf` and `/tf_static` at
/// each colour image's stamp, in the colour image's optical frame, as
/// world→camera with the world the tf frame `world_frame`. Images are
/// grouped into frames whose stamps lie within `tolerance_s` seconds of the
/// first camera's colour stamp; frames missing a camera are left out.
/// Cameras with lens distortion are undistorted into pinhole views
/// (`undistort=False`: an error); depth of another size than its colour is
/// resampled (nearest) with `resample_depth=True`, else an error. With
/// `skip_bad=True`, frames holding a bad message are left out and listed in
/// the iterator's `skipped`. Raises `OSError` if the file cannot be read,
/// `ValueError` if it is not MCAP, is corrupt, or has no camera.
#[pyclass(frozen, name = "Ros2Bag", module = "d3fields")]
pub struct PyRos2Bag {
    bag: Arc<Bag>,
    params: SyncParams,
}

#[pymethods]
impl PyRos2Bag {
    /// Reads the recording.
    #[new]
    #[pyo3(signature = (path, world_frame = None, tolerance_s = None, undistort = None, resample_depth = None, skip_bad = None))]
    fn new(
        py: Python<'_>,
        path: PathBuf,
        world_frame: Option<String>,
        tolerance_s: Option<f64>,
        undistort: Option<bool>,
        resample_depth: Option<bool>,
        skip_bad: Option<bool>,
    ) -> PyResult<Self> {
        let d = SyncParams::default();
        let tolerance_ns = match tolerance_s {
            None => d.tolerance_ns,
            Some(t) if t.is_finite() && (0.0..1e9).contains(&t) => (t * 1e9).round() as i64,
            Some(t) => return Err(value_error("tolerance_s", &format!("must be in [0, 1e9) seconds, got {t}"))),
        };
        let params = SyncParams {
            world_frame: world_frame.unwrap_or(d.world_frame),
            tolerance_ns,
            undistort: undistort.unwrap_or(d.undistort),
            resample_depth: resample_depth.unwrap_or(d.resample_depth),
            skip_bad: skip_bad.unwrap_or(d.skip_bad),
        };
        let bag = compute(py, || Bag::open(&path))?.to_py()?;
        Ok(Self { bag: Arc::new(bag), params })
    }

    /// The file.
    #[getter]
    fn path(&self) -> String {
        self.bag.path().to_string()
    }

    /// The cameras found, sorted by name (camera i is view i of a frame):
    /// dicts with `name`, `color`, `depth`, `info` (topics),
    /// `color_messages`, `depth_messages`, `distorted`, and `width`,
    /// `height`, `fx`, `fy`, `cx`, `cy` when its CameraInfo is usable.
    #[getter]
    fn cameras<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.bag
            .cameras()
            .into_iter()
            .map(|c| {
                let d = PyDict::new(py);
                d.set_item("name", &c.topics.name)?;
                d.set_item("color", &c.topics.color)?;
                d.set_item("depth", &c.topics.depth)?;
                d.set_item("info", &c.topics.info)?;
                d.set_item("color_messages", c.color_messages)?;
                d.set_item("depth_messages", c.depth_messages)?;
                d.set_item("distorted", c.distorted)?;
                if let Some(k) = c.intrinsics {
                    d.set_item("width", k.width)?;
                    d.set_item("height", k.height)?;
                    d.set_item("fx", k.fx)?;
                    d.set_item("fy", k.fy)?;
                    d.set_item("cx", k.cx)?;
                    d.set_item("cy", k.cy)?;
                }
                Ok(d)
            })
            .collect()
    }

    /// The number of synchronised frames (with this bag's `tolerance_s`).
    #[getter]
    fn num_frames(&self) -> usize {
        self.bag.synced_frames(self.params.tolerance_ns).len()
    }

    /// The stamps (ns) of the synchronised frames.
    #[getter]
    fn stamps_ns(&self) -> Vec<i64> {
        self.bag.synced_frames(self.params.tolerance_ns).iter().map(|f| f.stamp_ns).collect()
    }

    /// (first, last) image stamp of any camera, ns, or None.
    #[getter]
    fn time_span_ns(&self) -> Option<(i64, i64)> {
        self.bag.time_span_ns()
    }

    /// Messages that could not be read while opening, as error messages
    /// (topic, index in the topic, reason).
    #[getter]
    fn bad_messages(&self) -> Vec<String> {
        self.bag.bad_messages().iter().map(ToString::to_string).collect()
    }

    /// frames(features=None, labels=None, num_instances=None) -> Ros2Frames
    ///
    /// An iterator of `(stamp_ns, [View])` over the synchronised frames, in
    /// time order: depth (metres), colour (8-bit values / 255), camera.
    /// Descriptors come from `features(rgb: (H, W, 3) uint8) -> (h, w, C)`,
    /// or, when None, from the core's colour stand-in (10 × 10-pixel cell
    /// mean colours, 3 channels; not semantic). Masks come from
    /// `labels(camera: int, rgb) -> (H, W)` integer labels with
    /// `num_instances` channels (required with `labels`), or are all
    /// background (one channel). Each frame is decoded with the GIL
    /// released, taking it back for each callable. A bad message raises
    /// `ValueError` naming topic, message index and reason (unless
    /// `skip_bad`).
    #[pyo3(signature = (features = None, labels = None, num_instances = None))]
    fn frames(
        &self,
        features: Option<&Bound<'_, PyAny>>,
        labels: Option<&Bound<'_, PyAny>>,
        num_instances: Option<usize>,
    ) -> PyResult<PyRos2Frames> {
        let features = descriptor_provider::callable(features, "features")?;
        let labels = descriptor_provider::callable(labels, "labels")?;
        let labels = descriptor_provider::labels_with_count(labels, num_instances)?;
        let cursor = FrameCursor::new(&self.bag, &self.params);
        Ok(PyRos2Frames { bag: Arc::clone(&self.bag), cursor: Shared::new(cursor), features, labels })
    }

    fn __repr__(&self) -> String {
        format!(
            "Ros2Bag({:?}, cameras={}, frames={})",
            self.bag.path(),
            self.bag.cameras().len(),
            self.bag.synced_frames(self.params.tolerance_ns).len()
        )
    }
}

/// The frames of a `Ros2Bag` as `(stamp_ns, [View])` (from `Ros2Bag.frames`).
/// Threads sharing one iterator take turns: each frame is decoded once and
/// goes to one of them.
#[pyclass(frozen, name = "Ros2Frames", module = "d3fields")]
pub struct PyRos2Frames {
    bag: Arc<Bag>,
    cursor: Shared<FrameCursor>,
    features: Option<Py<PyAny>>,
    labels: Option<(Py<PyAny>, usize)>,
}

#[pymethods]
impl PyRos2Frames {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&self, py: Python<'_>) -> PyResult<Option<(i64, Vec<PyView>)>> {
        let pending = Pending::default();
        let (bag, features, labels) = (&self.bag, self.features.as_ref(), self.labels.as_ref());
        let descriptors = |image: ColorImage<'_>| descriptor_provider::descriptors(features, &pending, image);
        let label_fn = |camera: usize, image: ColorImage<'_>| match labels {
            Some((f, m)) => descriptor_provider::labels(f, *m, &pending, camera, image),
            None => Ok((vec![0; image.width * image.height], 1)),
        };
        let has_labels = labels.is_some();
        let result = self.cursor.write(py, |cursor| {
            let label_provider: Option<&LabelProvider<'_>> = if has_labels { Some(&label_fn) } else { None };
            cursor.next_frame(bag, &descriptors, label_provider)
        })?;
        match result {
            None => Ok(None),
            Some(r) => {
                let (stamp_ns, views) = pending.finish(r)?;
                Ok(Some((stamp_ns, views.into_iter().map(|inner| PyView { inner }).collect())))
            }
        }
    }

    /// The bad messages skipped so far (with `skip_bad=True`), as error messages.
    #[getter]
    fn skipped(&self, py: Python<'_>) -> PyResult<Vec<String>> {
        self.cursor.read(py, |c| c.skipped().iter().map(ToString::to_string).collect())
    }

    /// Frames not yet decoded.
    #[getter]
    fn remaining(&self, py: Python<'_>) -> PyResult<usize> {
        self.cursor.read(py, FrameCursor::remaining)
    }
}
