//! The one error adapter between the core crate and Python.
//!
//! * A core [`d3fields_core::Error`] becomes `ValueError` carrying the core's
//!   message (it names the argument and, for shapes, the expected and actual
//!   shape), except an I/O failure (`Error::Io`: a missing or unwritable
//!   file), which becomes `OSError`.
//! * A planner/dynamics [`d3fields_mppi::Error`] becomes `ValueError` (bad
//!   parameters, shapes, an unreadable checkpoint, every sample's cost
//!   non-finite) or `OSError` (a checkpoint file that cannot be read).
//! * Problems found while converting Python objects become `ValueError`
//!   (wrong shape or value) or `TypeError` (wrong dtype or type), built by the
//!   helpers here so every message has the same form.
//! * A simulator [`sim_rapier::SimError`] becomes `ValueError` for bad
//!   arguments, unknown instances, unreachable push targets and core errors,
//!   and `RuntimeError` otherwise (a diverged physics state, a broken URDF,
//!   an image write), always with the simulator's message.
//! * A rearrangement [`d3fields::rearrange::RearrangeError`] is mapped by
//!   its source (core, planner, simulator as above); an invalid argument
//!   becomes `ValueError`, a failed output write `OSError`; a push-data
//!   [`d3fields::push_data::PushDataError`] likewise.
//! * Heavy calls run through [`compute`], which releases the GIL and turns a
//!   Rust panic (a bug: the core promises not to panic) into `RuntimeError`
//!   instead of letting it reach Python as a `PanicException`.

use std::panic::{AssertUnwindSafe, catch_unwind};

use pyo3::exceptions::{PyOSError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;

/// Converts a core result into a Python result.
pub(crate) trait ToPyResult<T> {
    /// The value, or the core error as `ValueError`.
    fn to_py(self) -> PyResult<T>;
}

impl<T> ToPyResult<T> for d3fields_core::Result<T> {
    fn to_py(self) -> PyResult<T> {
        self.map_err(core_error)
    }
}

impl<T> ToPyResult<T> for d3fields_mppi::Result<T> {
    fn to_py(self) -> PyResult<T> {
        self.map_err(mppi_error)
    }
}

impl<T> ToPyResult<T> for sim_rapier::Result<T> {
    fn to_py(self) -> PyResult<T> {
        self.map_err(sim_error)
    }
}

impl<T> ToPyResult<T> for d3fields::rearrange::Result<T> {
    fn to_py(self) -> PyResult<T> {
        self.map_err(rearrange_error)
    }
}

impl<T> ToPyResult<T> for d3fields::push_data::Result<T> {
    fn to_py(self) -> PyResult<T> {
        self.map_err(push_data_error)
    }
}

/// A push-data error, mapped by its source; an invalid argument becomes
/// `ValueError`, a failed read or write `OSError`.
pub(crate) fn push_data_error(err: d3fields::push_data::PushDataError) -> PyErr {
    use d3fields::push_data::PushDataError;
    match err {
        PushDataError::Mppi(e) => mppi_error(e),
        PushDataError::Sim(e) => sim_error(e),
        e @ PushDataError::InvalidArgument { .. } => PyValueError::new_err(e.to_string()),
        e @ (PushDataError::Io { .. } | PushDataError::Read { .. }) => PyOSError::new_err(e.to_string()),
    }
}

/// A rearrangement error, mapped by its source.
pub(crate) fn rearrange_error(err: d3fields::rearrange::RearrangeError) -> PyErr {
    use d3fields::rearrange::RearrangeError;
    match err {
        RearrangeError::Core(e) => core_error(e),
        RearrangeError::Mppi(e) => mppi_error(e),
        RearrangeError::Sim(e) => sim_error(e),
        e @ RearrangeError::InvalidArgument { .. } => PyValueError::new_err(e.to_string()),
        e @ RearrangeError::Io { .. } => PyOSError::new_err(e.to_string()),
    }
}

/// A simulator error as `ValueError` (caller input) or `RuntimeError`, with
/// the simulator's message.
pub(crate) fn sim_error(err: sim_rapier::SimError) -> PyErr {
    use sim_rapier::SimError;
    match err {
        SimError::Core(e) => core_error(e),
        e @ (SimError::InvalidArgument { .. } | SimError::Unreachable { .. } | SimError::UnknownInstance(_)) => {
            PyValueError::new_err(e.to_string())
        }
        e => PyRuntimeError::new_err(e.to_string()),
    }
}

/// A core error as `ValueError` (`OSError` for I/O) with the core's message.
pub(crate) fn core_error(err: d3fields_core::Error) -> PyErr {
    match err {
        e @ d3fields_core::Error::Io { .. } => PyOSError::new_err(e.to_string()),
        e => PyValueError::new_err(e.to_string()),
    }
}

/// A planner/dynamics error as `ValueError` (`OSError` for I/O) with the
/// crate's message.
pub(crate) fn mppi_error(err: d3fields_mppi::Error) -> PyErr {
    match err {
        e @ d3fields_mppi::Error::Io(_) => PyOSError::new_err(e.to_string()),
        e => PyValueError::new_err(e.to_string()),
    }
}

/// `` `argument` has shape (actual), expected (expected)`` as `ValueError`.
pub(crate) fn shape_error(argument: &str, expected: &str, actual: &str) -> PyErr {
    PyValueError::new_err(format!("`{argument}` has shape {actual}, expected {expected}"))
}

/// `` `argument` has dtype actual, expected expected`` as `TypeError`.
pub(crate) fn dtype_error(argument: &str, expected: &str, actual: &str) -> PyErr {
    PyTypeError::new_err(format!("`{argument}` has dtype {actual}, expected {expected}"))
}

/// `` `argument`: reason`` as `ValueError`.
pub(crate) fn value_error(argument: &str, reason: &str) -> PyErr {
    PyValueError::new_err(format!("`{argument}`: {reason}"))
}

/// `` `argument`: reason`` as `TypeError`.
pub(crate) fn type_error(argument: &str, reason: &str) -> PyErr {
    PyTypeError::new_err(format!("`{argument}`: {reason}"))
}

/// Runs `f` with the GIL released, turning a panic into `RuntimeError`.
pub(crate) fn compute<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    F: Send + FnOnce() -> T,
    T: Send,
{
    py.detach(|| catch_unwind(AssertUnwindSafe(f))).map_err(|payload| {
        let msg = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        PyRuntimeError::new_err(format!("d3fields internal error (please report): {msg}"))
    })
}
