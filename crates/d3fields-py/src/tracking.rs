//! `Tracker`: keypoint tracking through frames on the differentiable field
//! (binds [`d3fields_core::tracking`]).

use d3fields_core::tracking::{Tracker, TrackerParams, TrackingMode};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::defaults;
use crate::error::{ToPyResult, type_error, value_error};
use crate::field::PyField;
use crate::keypoints::PyKeypoints;
use crate::names;
use crate::shared::Shared;

/// Tracker(lr=..., lr_final=..., iterations=..., descriptor_weight=...,
/// distance_weight=..., regularizer_weight=..., mode=...,
/// rigidity_weight=..., neighbours=..., offset_lr=...)
///
/// Tracks the keypoints of several instances through frames by minimising,
/// with Adam (learning rate decaying from `lr` to `lr_final` over
/// `iterations` per frame), `descriptor_weight`·‖f(x) − f_source‖² +
/// `distance_weight`·d(x)² + `regularizer_weight`·(motion regulariser).
/// `mode` "rigid" moves each instance by one rigid increment per frame;
/// "non_rigid" moves every keypoint, keeping distances to its `neighbours`
/// nearest neighbours with weight `rigidity_weight` (offsets learned at
/// `offset_lr` metres). The `rigidity_weight`, `neighbours` and `offset_lr`
/// arguments are used in non-rigid mode only.
///
/// A `Tracker` may be shared between Python threads: a `step` or `add`
/// waits for the call in progress. `step` stops at the next Adam iteration
/// on Ctrl-C and raises `KeyboardInterrupt` (tracks that had finished keep
/// their new points, the others their old ones).
#[pyclass(frozen, name = "Tracker", module = "d3fields")]
pub struct PyTracker {
    inner: Shared<Tracker>,
}

#[pymethods]
impl PyTracker {
    /// A tracker with no tracks.
    #[new]
    #[pyo3(signature = (
        lr = None, lr_final = None, iterations = None, descriptor_weight = None, distance_weight = None,
        regularizer_weight = None, mode = None, rigidity_weight = None, neighbours = None, offset_lr = None
    ))]
    // One keyword per tracker setting: the Python constructor mirrors `TrackerParams`.
    #[allow(clippy::too_many_arguments)]
    fn new(
        lr: Option<f32>,
        lr_final: Option<f32>,
        iterations: Option<usize>,
        descriptor_weight: Option<f32>,
        distance_weight: Option<f32>,
        regularizer_weight: Option<f32>,
        mode: Option<&str>,
        rigidity_weight: Option<f32>,
        neighbours: Option<usize>,
        offset_lr: Option<f32>,
    ) -> PyResult<Self> {
        let d = TrackerParams::default();
        let mode = match mode {
            None => d.mode,
            Some("rigid") => TrackingMode::Rigid,
            Some("non_rigid") => TrackingMode::NonRigid {
                rigidity_weight: rigidity_weight.unwrap_or(defaults::NON_RIGID_RIGIDITY_WEIGHT),
                neighbours: neighbours.unwrap_or(defaults::NON_RIGID_NEIGHBOURS),
                offset_lr: offset_lr.unwrap_or(defaults::NON_RIGID_OFFSET_LR),
            },
            Some(other) => {
                return Err(value_error("mode", &format!("expected \"rigid\" or \"non_rigid\", got {other:?}")));
            }
        };
        let params = TrackerParams {
            lr: lr.unwrap_or(d.lr),
            lr_final: lr_final.unwrap_or(d.lr_final),
            iterations: iterations.unwrap_or(d.iterations),
            descriptor_weight: descriptor_weight.unwrap_or(d.descriptor_weight),
            distance_weight: distance_weight.unwrap_or(d.distance_weight),
            regularizer_weight: regularizer_weight.unwrap_or(d.regularizer_weight),
            mode,
        };
        params.validate().to_py()?;
        Ok(Self { inner: Shared::new(Tracker::new(params)) })
    }

    /// add(keypoints: Keypoints) -> int
    ///
    /// Starts tracking `keypoints` (their descriptors become the sources);
    /// returns the track's index.
    fn add(&self, py: Python<'_>, keypoints: &Bound<'_, PyAny>) -> PyResult<usize> {
        let kp = keypoints.cast::<PyKeypoints>().map_err(|_| {
            type_error("keypoints", &format!("expected a d3fields.Keypoints, got {}", keypoints.get_type()))
        })?;
        let kp = kp.get().inner.clone();
        self.inner.write(py, |t| t.add(kp))?.to_py()
    }

    /// Number of tracks.
    #[getter]
    fn num_tracks(&self, py: Python<'_>) -> PyResult<usize> {
        self.inner.read(py, |t| t.tracks().len())
    }

    /// points(track: int) -> (n, 3) float32: the track's current keypoints, metres (a copy).
    fn points<'py>(&self, py: Python<'py>, track: usize) -> PyResult<Bound<'py, PyAny>> {
        let (points, tracks) = self.inner.read(py, |t| {
            (t.tracks().get(track).map(|t| t.points_in_world.as_flattened().to_vec()), t.tracks().len())
        })?;
        let points = points
            .ok_or_else(|| value_error("track", &format!("index {track} is out of range for {tracks} tracks")))?;
        let n = points.len() / 3;
        convert::owned(py, points, &[n, 3])
    }

    /// instance(track: int) -> int: the track's instance channel.
    fn instance(&self, py: Python<'_>, track: usize) -> PyResult<usize> {
        let (instance, tracks) =
            self.inner.read(py, |t| (t.tracks().get(track).map(|t| t.instance), t.tracks().len()))?;
        instance.ok_or_else(|| value_error("track", &format!("index {track} is out of range for {tracks} tracks")))
    }

    /// step(field: Field) -> list[dict]
    ///
    /// Tracks every instance into the frame observed by `field` (instances in
    /// parallel, GIL released), updating the keypoints. Per track a dict with
    /// "loss_before", "loss_after", "valid_fraction" (floats) and the rigid
    /// increment "translation" (3,) metres and "rotation" (3,) rotation
    /// vector in radians (zero in non-rigid mode).
    fn step<'py>(&self, py: Python<'py>, field: PyRef<'py, PyField>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let field = field.inner();
        let steps = self.inner.write_long(py, move |tracker| tracker.step(field))?.to_py()?;
        steps
            .into_iter()
            .map(|s| {
                let d = PyDict::new(py);
                d.set_item("loss_before", s.loss_before)?;
                d.set_item("loss_after", s.loss_after)?;
                d.set_item("valid_fraction", s.valid_fraction)?;
                d.set_item("translation", convert::owned(py, s.translation_m.to_vec(), &[3])?)?;
                d.set_item("rotation", convert::owned(py, s.rotation_rad.to_vec(), &[3])?)?;
                Ok(d)
            })
            .collect()
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        self.inner.read(py, |t| {
            let p = t.params();
            let mode = names::mode_name(p.mode);
            format!("Tracker(tracks={}, mode={mode:?}, iterations={}, lr={})", t.tracks().len(), p.iterations, p.lr)
        })
    }
}
