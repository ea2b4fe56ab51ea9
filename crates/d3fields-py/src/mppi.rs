//! `PushPlanner`: MPPI over pushes with the learned dynamics and the goal
//! cost (binds [`d3fields_mppi::Mppi`] with [`d3fields_mppi::PushDynamics`]
//! and [`d3fields_mppi::GoalBatchCost`]).

use d3fields_mppi::{Bounds, Covariance, GoalBatchCost, Mppi, MppiParams, NoiseShape, PushDynamics};
use numpy::prelude::*;
use pyo3::prelude::*;

use crate::convert::{self, Dim};
use crate::defaults;
use crate::dynamics::{PyPushDynamics, instance_ids};
use crate::error::{ToPyNamed, ToPyResult, compute, shape_error};
use crate::goal_cost::PyGoalCost;
use crate::shared::Shared;

/// Action components: a push `[start_x, start_y, end_x, end_y]` (metres).
const NU: usize = 4;

/// PushPlanner(dynamics, cost, instance_ids, samples=..., horizon=..., lambda_=..., noise_std_m=..., ...)
///
/// Model predictive path integral planning of pushes. An action is a push
/// `[start_x, start_y, end_x, end_y]` (world table plane, metres); the state
/// is the (N, 3) keypoints with their `instance_ids` (N,). Each `command`
/// samples `samples` sequences of `horizon` pushes around the nominal
/// sequence (Gaussian noise, clamped to `bounds`), rolls every one out with
/// `dynamics` and scores it with the goal `cost` (Eq. 8, pixels²):
/// `Σ_t running_weight · c(x_{t+1}) + terminal_weight · c(x_T)` plus MPPI's
/// action term; the nominal sequence moves to the exp(−S/λ)-weighted mean
/// (`iterations` times), its first push is returned and the sequence shifts
/// by one (warm start).
///
/// * `noise_std_m`: noise standard deviation per component, a float or
///   (4,); `noise_covariance`: a full (4, 4) covariance (m²) instead.
/// * `noise_mean`: (4,) noise mean (default 0).
/// * `noise_support_points`, `noise_bandwidth`: kernel-smoothed noise along
///   the horizon (`support_points` draws, RBF bandwidth in steps) instead of
///   independent draws.
/// * `bounds`: (2, 4) lower and upper limits of every action component.
/// * `u_init`: (4,) the push appended when shifting (default 0, clamped).
/// * `sample_null_action`, `sample_nominal`: make the last samples the zero
///   action and the unperturbed nominal.
/// * `chunk_size`: samples per parallel task; with `seed` it fixes every
///   random draw, so the same arguments give the same pushes on any number
///   of threads.
///
/// Raises `ValueError` for parameters out of range or shapes that disagree
/// (`cost.n_keypoints` must equal N), `TypeError` for wrong types, and
/// `MemoryError` beyond the planner's caps (`samples` ≤ 65 536, `horizon`
/// ≤ 1024).
///
/// A `PushPlanner` may be shared between Python threads: a call waits for
/// the one in progress. `command` stops between MPPI rounds on Ctrl-C and
/// raises `KeyboardInterrupt`.
#[pyclass(frozen, name = "PushPlanner", module = "d3fields")]
pub struct PyPushPlanner {
    inner: Shared<Mppi<PushDynamics, GoalBatchCost>>,
    n: usize,
    /// Samples K and horizon T (fixed at construction).
    samples: usize,
    horizon: usize,
}

/// The noise covariance: `full`, else from `std`, else `default`.
fn covariance(
    std: Option<&Bound<'_, PyAny>>,
    full: Option<&Bound<'_, PyAny>>,
    default: Covariance,
) -> PyResult<Covariance> {
    if let Some(full) = full.filter(|f| !f.is_none()) {
        let c = convert::floats(full, "noise_covariance", &[Dim::Is(NU), Dim::Is(NU)])?;
        return Ok(Covariance::Full(c.as_slice()?.to_vec()));
    }
    let Some(std) = std.filter(|s| !s.is_none()) else { return Ok(default) };
    let names = [("noise_std", "noise_std_m")];
    if let Ok(s) = std.extract::<f32>() {
        return Covariance::from_std(s).to_py_named(&names);
    }
    let s = convert::floats(std, "noise_std_m", &[Dim::Is(NU)])?;
    Covariance::from_stds(s.as_slice()?).to_py_named(&names)
}

fn vec4(obj: Option<&Bound<'_, PyAny>>, argument: &str) -> PyResult<Option<Vec<f32>>> {
    obj.filter(|o| !o.is_none())
        .map(|o| Ok(convert::floats(o, argument, &[Dim::Is(NU)])?.as_slice()?.to_vec()))
        .transpose()
}

#[pymethods]
impl PyPushPlanner {
    /// A planner; the nominal sequence starts at `u_init` everywhere.
    #[new]
    #[pyo3(signature = (
        dynamics, cost, instance_ids, samples = None, horizon = None, lambda_ = None, noise_std_m = None,
        noise_covariance = None, noise_mean = None, noise_support_points = None, noise_bandwidth = None,
        bounds = None, u_init = None, iterations = None, chunk_size = None, seed = None, running_weight = None,
        terminal_weight = None, sample_null_action = None, sample_nominal = None
    ))]
    // One keyword per planner setting: the Python constructor mirrors `MppiParams`.
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        dynamics: PyRef<'_, PyPushDynamics>,
        cost: PyRef<'_, PyGoalCost>,
        instance_ids: &Bound<'_, PyAny>,
        samples: Option<usize>,
        horizon: Option<usize>,
        lambda_: Option<f32>,
        noise_std_m: Option<&Bound<'_, PyAny>>,
        noise_covariance: Option<&Bound<'_, PyAny>>,
        noise_mean: Option<&Bound<'_, PyAny>>,
        noise_support_points: Option<usize>,
        noise_bandwidth: Option<f32>,
        bounds: Option<&Bound<'_, PyAny>>,
        u_init: Option<&Bound<'_, PyAny>>,
        iterations: Option<usize>,
        chunk_size: Option<usize>,
        seed: Option<u64>,
        running_weight: Option<f32>,
        terminal_weight: Option<f32>,
        sample_null_action: Option<bool>,
        sample_nominal: Option<bool>,
    ) -> PyResult<Self> {
        let d = defaults::planner_params();
        let n = cost.inner.n_keypoints();
        let ids_obj = convert::as_ndarray(instance_ids, "instance_ids")?;
        if ids_obj.shape() != [n] {
            return Err(shape_error(
                "instance_ids",
                &format!("({n},) (cost.n_keypoints)"),
                &convert::fmt_shape(ids_obj.shape()),
            ));
        }
        let ids = self::instance_ids(instance_ids, n)?;
        let bounds = bounds
            .filter(|b| !b.is_none())
            .map(|b| -> PyResult<Bounds> {
                let a = convert::floats(b, "bounds", &[Dim::Is(2), Dim::Is(NU)])?;
                let s = a.as_slice()?;
                Ok(Bounds { lower: s[..NU].to_vec(), upper: s[NU..].to_vec() })
            })
            .transpose()?;
        let noise_shape = match noise_support_points {
            Some(support_points) => NoiseShape::Kernel {
                support_points,
                bandwidth: noise_bandwidth.unwrap_or(defaults::PLANNER_NOISE_BANDWIDTH),
            },
            None => d.noise_shape,
        };
        let params = MppiParams {
            samples: samples.unwrap_or(d.samples),
            horizon: horizon.unwrap_or(d.horizon),
            lambda: lambda_.unwrap_or(d.lambda),
            covariance: covariance(noise_std_m, noise_covariance, d.covariance)?,
            noise_mean: vec4(noise_mean, "noise_mean")?.or(d.noise_mean),
            noise_shape,
            bounds: bounds.or(d.bounds),
            u_init: vec4(u_init, "u_init")?.or(d.u_init),
            sample_null_action: sample_null_action.unwrap_or(d.sample_null_action),
            sample_nominal: sample_nominal.unwrap_or(d.sample_nominal),
            iterations: iterations.unwrap_or(d.iterations),
            chunk_size: chunk_size.unwrap_or(d.chunk_size),
            seed: seed.unwrap_or(d.seed),
            ..d
        };
        let goal = GoalBatchCost::new(
            cost.inner.clone(),
            running_weight.unwrap_or(defaults::PLANNER_RUNNING_WEIGHT),
            terminal_weight.unwrap_or(defaults::PLANNER_TERMINAL_WEIGHT),
        )
        .to_py()?;
        let dynamics = dynamics.for_instances(ids)?;
        let (samples, horizon) = (params.samples, params.horizon);
        let inner = compute(py, || Mppi::new(dynamics, goal, params))?.to_py_named(&[
            ("lambda", "lambda_"),
            ("covariance", "noise_covariance"),
            ("support_points", "noise_support_points"),
            ("bandwidth", "noise_bandwidth"),
        ])?;
        Ok(Self { inner: Shared::new(inner), n, samples, horizon })
    }

    /// command(keypoints) -> (4,) float32
    ///
    /// Plans from the (N, 3) keypoints (world, metres) and returns the first
    /// push `[start_x, start_y, end_x, end_y]` of the improved nominal
    /// sequence, then shifts the sequence (warm start). GIL released. Raises
    /// `ValueError` for a wrong shape, non-finite keypoints, or when every
    /// sample's cost is non-finite.
    fn command<'py>(&self, py: Python<'py>, keypoints: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let k = convert::floats(keypoints, "keypoints", &[Dim::Is(self.n), Dim::Is(3)])?;
        let state = k.as_slice()?;
        let u = self
            .inner
            .write_long(py, |mppi| mppi.command(state).map(<[f32]>::to_vec))?
            .to_py_named(&[("state", "keypoints")])?;
        convert::owned(py, u, &[NU])
    }

    /// The nominal push sequence (T, 4) float32, metres (a copy).
    #[getter]
    fn nominal<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let nominal = self.inner.read(py, |m| m.nominal().to_vec())?;
        convert::owned(py, nominal, &[self.horizon, NU])
    }

    /// set_nominal(nominal: (T, 4)) -> None: replaces the nominal sequence
    /// (clamped to the bounds).
    fn set_nominal(&self, py: Python<'_>, nominal: &Bound<'_, PyAny>) -> PyResult<()> {
        let a = convert::floats(nominal, "nominal", &[Dim::Is(self.horizon), Dim::Is(NU)])?;
        let a = a.as_slice()?;
        self.inner.write(py, |m| m.set_nominal(a))?.to_py()
    }

    /// reset() -> None: the nominal sequence back to `u_init` and the random
    /// streams to their start, so the next commands repeat a fresh planner's.
    fn reset(&self, py: Python<'_>) -> PyResult<()> {
        self.inner.write(py, |m| m.reset())
    }

    /// The sample costs S_k of the last round (K,) float32 (a copy).
    #[getter]
    fn costs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let costs = self.inner.read(py, |m| m.costs().to_vec())?;
        convert::owned(py, costs, &[self.samples])
    }

    /// The normalised sample weights w_k of the last round (K,) float32 (a copy).
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let weights = self.inner.read(py, |m| m.weights().to_vec())?;
        convert::owned(py, weights, &[self.samples])
    }

    /// The sampled (clamped) push sequences of the last round (K, T, 4)
    /// float32, metres (a copy).
    #[getter]
    fn sampled_actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let actions = self.inner.read(py, |m| m.sampled_actions().to_vec())?;
        convert::owned(py, actions, &[self.samples, self.horizon, NU])
    }

    /// Number of samples K.
    #[getter]
    fn samples(&self) -> usize {
        self.samples
    }
    /// Horizon T (pushes per sequence).
    #[getter]
    fn horizon(&self) -> usize {
        self.horizon
    }
    /// Keypoints N.
    #[getter]
    fn n_keypoints(&self) -> usize {
        self.n
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let (lambda, seed) = self.inner.read(py, |m| (m.params().lambda, m.params().seed))?;
        Ok(format!(
            "PushPlanner(samples={}, horizon={}, lambda_={lambda}, seed={seed}, n_keypoints={})",
            self.samples, self.horizon, self.n
        ))
    }
}
