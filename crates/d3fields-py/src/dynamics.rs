//! `PushDynamics`: the learned message-passing push dynamics over keypoints
//! (binds [`d3fields_mppi::PushDynamics`], weights through
//! [`d3fields_mppi::checkpoint`]).

use std::path::PathBuf;

use d3fields_mppi::{PropNet, PushAction, PushDynamics, RigidProjection, RolloutParams, checkpoint};
use pyo3::prelude::*;
use pyo3::types::PyType;

use crate::convert::{self, Dim, Kinds};
use crate::error::{ToPyResult, compute, value_error};

/// The shipped model, `crates/d3fields-mppi/assets/push_dynamics.safetensors`,
/// embedded so that an installed wheel has it without the source tree.
static SHIPPED: &[u8] = include_bytes!("../../d3fields-mppi/assets/push_dynamics.safetensors");

/// PushDynamics.load(path=None, step_length_m=..., max_substeps=..., pusher_height_m=..., rigid=...)
///
/// The trained propagation network that predicts how keypoints move when a
/// pusher travels in a straight line across the table. A push
/// `start → end` ((x, y) world, metres) is split into
/// `n = max(1, ⌈|end − start| / step_length_m⌉)` sub-steps (at most
/// `max_substeps`); each builds the keypoint/pusher graph, runs the network
/// and adds the predicted displacements — replaced, per instance, by the
/// best rigid motion when `rigid=True`. The pusher moves at height
/// `pusher_height_m`.
///
/// The network runs on the calling thread (`threads = 1`), so the same
/// inputs give the same outputs whatever the machine's thread count.
#[pyclass(frozen, name = "PushDynamics", module = "d3fields")]
#[derive(Debug, Clone)]
pub struct PyPushDynamics {
    pub(crate) net: PropNet,
    pub(crate) params: RolloutParams,
}

impl PyPushDynamics {
    /// The core dynamics for keypoints labelled `instance_ids` (the network
    /// is cloned: a `PushDynamics` owns its network).
    pub(crate) fn for_instances(&self, instance_ids: Vec<u32>) -> PyResult<PushDynamics> {
        PushDynamics::new(self.net.clone(), instance_ids, self.params.clone()).to_py()
    }
}

/// `instance_ids` as u32 of length `n`.
pub(crate) fn instance_ids(obj: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<u32>> {
    let a = convert::as_ndarray(obj, "instance_ids")?;
    convert::check_kind(&a, "instance_ids", Kinds::Integer, "uint32")?;
    convert::check_shape(&a, "instance_ids", &[Dim::Is(n)])?;
    let wide = convert::contiguous::<i64>(&a, "instance_ids", Kinds::Integer, "uint32")?;
    wide.as_slice()?
        .iter()
        .enumerate()
        .map(|(k, &i)| {
            u32::try_from(i)
                .map_err(|_| value_error("instance_ids", &format!("id {i} at position {k} is outside 0..=4294967295")))
        })
        .collect()
}

/// A 2-vector (x, y) in metres.
pub(crate) fn xy(obj: &Bound<'_, PyAny>, argument: &str) -> PyResult<[f32; 2]> {
    let a = convert::floats(obj, argument, &[Dim::Is(2)])?;
    let s = a.as_slice()?;
    if !s.iter().all(|v| v.is_finite()) {
        return Err(value_error(argument, "must be finite"));
    }
    Ok([s[0], s[1]])
}

#[pymethods]
impl PyPushDynamics {
    /// Loads the weights from a safetensors file written by
    /// `d3fields_mppi::checkpoint::save` (format `d3fields-propnet-v1`), or the
    /// shipped model when `path` is None. Raises `OSError` if the file cannot
    /// be read, `ValueError` if it is not such a checkpoint or a parameter is
    /// out of range.
    #[classmethod]
    #[pyo3(signature = (path = None, step_length_m = None, max_substeps = None, pusher_height_m = None, rigid = None))]
    fn load(
        _cls: &Bound<'_, PyType>,
        py: Python<'_>,
        path: Option<PathBuf>,
        step_length_m: Option<f32>,
        max_substeps: Option<usize>,
        pusher_height_m: Option<f32>,
        rigid: Option<bool>,
    ) -> PyResult<Self> {
        let d = RolloutParams::default();
        let step_length_m = step_length_m.unwrap_or(d.step_length);
        let max_substeps = max_substeps.unwrap_or(d.max_substeps);
        let pusher_height_m = pusher_height_m.unwrap_or(d.pusher_height);
        if !step_length_m.is_finite() || step_length_m <= 0.0 {
            return Err(value_error("step_length_m", &format!("must be positive and finite, got {step_length_m}")));
        }
        if max_substeps == 0 {
            return Err(value_error("max_substeps", "must be at least 1"));
        }
        if !pusher_height_m.is_finite() {
            return Err(value_error("pusher_height_m", "must be finite"));
        }
        let mut net = compute(py, || match &path {
            Some(p) => checkpoint::load(p),
            None => checkpoint::from_safetensors(SHIPPED),
        })?
        .to_py()?;
        net.set_threads(1);
        let rigid = match rigid {
            Some(true) => RigidProjection::PerInstance,
            Some(false) => RigidProjection::None,
            None => d.rigid,
        };
        Ok(Self {
            net,
            params: RolloutParams { step_length: step_length_m, max_substeps, pusher_height: pusher_height_m, rigid },
        })
    }

    /// apply(keypoints, instance_ids, start, end) -> (N, 3) float32
    ///
    /// The keypoints after one push of the pusher from `start` to `end`
    /// ((2,) table-plane x, y, metres): `keypoints` (N, 3) world, metres;
    /// `instance_ids` (N,) non-negative integers (keypoints with the same id
    /// belong to one object). GIL released. Raises `ValueError` for wrong
    /// shapes or non-finite values.
    fn apply<'py>(
        &self,
        py: Python<'py>,
        keypoints: &Bound<'py, PyAny>,
        instance_ids: &Bound<'py, PyAny>,
        start: &Bound<'py, PyAny>,
        end: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let k = convert::points(keypoints, "keypoints")?;
        let n = k.shape()[0];
        let ids = self::instance_ids(instance_ids, n)?;
        let push = PushAction { start: xy(start, "start")?, end: xy(end, "end")? };
        let mut out = k.as_slice()?.to_vec();
        if !out.iter().all(|v| v.is_finite()) {
            return Err(value_error("keypoints", "must be finite"));
        }
        let dynamics = self.for_instances(ids)?;
        compute(py, || {
            use d3fields_mppi::BatchDynamics;
            let mut ws = dynamics.workspace(1);
            dynamics.apply(&mut ws, &mut out, &push)
        })?
        .to_py()?;
        convert::owned(py, out, &[n, 3])
    }

    /// Pusher travel per sub-step, metres.
    #[getter]
    fn step_length_m(&self) -> f32 {
        self.params.step_length
    }
    /// At most this many sub-steps per push.
    #[getter]
    fn max_substeps(&self) -> usize {
        self.params.max_substeps
    }
    /// The pusher's height z, metres.
    #[getter]
    fn pusher_height_m(&self) -> f32 {
        self.params.pusher_height
    }
    /// Whether predictions are replaced by per-instance rigid motions.
    #[getter]
    fn rigid(&self) -> bool {
        self.params.rigid == RigidProjection::PerInstance
    }
    /// The network's hidden width H.
    #[getter]
    fn hidden(&self) -> usize {
        self.net.config().hidden
    }
    /// The network's number of parameters.
    #[getter]
    fn num_params(&self) -> usize {
        self.net.num_params()
    }

    /// substeps(start, end) -> int: the number of sub-steps of a push.
    fn substeps(&self, start: &Bound<'_, PyAny>, end: &Bound<'_, PyAny>) -> PyResult<usize> {
        let push = PushAction { start: xy(start, "start")?, end: xy(end, "end")? };
        Ok(push.substeps(self.params.step_length, self.params.max_substeps))
    }

    fn __repr__(&self) -> String {
        format!(
            "PushDynamics(hidden={}, step_length_m={}, max_substeps={}, pusher_height_m={}, rigid={})",
            self.net.config().hidden,
            self.params.step_length,
            self.params.max_substeps,
            self.params.pusher_height,
            if self.rigid() { "True" } else { "False" }
        )
    }
}
