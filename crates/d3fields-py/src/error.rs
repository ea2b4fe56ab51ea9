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
//! * A rearrangement or push-data [`d3fields::Error`] is mapped by its
//!   source (core, planner, simulator as above); an invalid argument becomes
//!   `ValueError`, a failed read or write `OSError`.
//! * A size over a documented cap ([`d3fields_core::limits`]) becomes
//!   `MemoryError`; an interrupted call (Ctrl-C) `KeyboardInterrupt`.
//! * Heavy calls run through [`compute`], which releases the GIL and turns a
//!   Rust panic (a bug: the core promises not to panic) into `RuntimeError`
//!   instead of letting it reach Python as a `PanicException`; long ones
//!   through [`compute_long`], which also lets Ctrl-C stop them.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::Duration;

use d3fields_core::interrupt;

use pyo3::exceptions::{PyKeyboardInterrupt, PyMemoryError, PyOSError, PyRuntimeError, PyTypeError, PyValueError};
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

impl<T> ToPyResult<T> for d3fields::Result<T> {
    fn to_py(self) -> PyResult<T> {
        self.map_err(root_error)
    }
}

/// `(library name, Python name)` pairs: the library's name for an argument
/// and what the Python call calls it (`("iou_threshold", "iou")`).
pub(crate) type Names = [(&'static str, &'static str)];

fn python_name(names: &Names, argument: &'static str) -> &'static str {
    names.iter().find(|(lib, _)| *lib == argument).map_or(argument, |(_, py)| py)
}

/// A core error whose argument is renamed to the Python call's name.
pub(crate) fn rename_core(err: d3fields_core::Error, names: &Names) -> d3fields_core::Error {
    use d3fields_core::Error;
    match err {
        Error::InvalidValue { location, argument, reason } => {
            Error::InvalidValue { location, argument: python_name(names, argument), reason }
        }
        Error::Shape { location, argument, expected, actual } => {
            Error::Shape { location, argument: python_name(names, argument), expected, actual }
        }
        Error::InvalidPose { argument, reason } => {
            Error::InvalidPose { argument: python_name(names, argument), reason }
        }
        Error::InvalidIntrinsics { name, value, expected } => {
            Error::InvalidIntrinsics { name: python_name(names, name), value, expected }
        }
        e => e,
    }
}

/// A planner/dynamics error whose parameter is renamed to the Python call's name.
pub(crate) fn rename_mppi(err: d3fields_mppi::Error, names: &Names) -> d3fields_mppi::Error {
    use d3fields_mppi::Error;
    match err {
        Error::Shape { argument, actual, expected } => {
            Error::Shape { argument: python_name(names, argument), actual, expected }
        }
        Error::InvalidParameter { name, reason } => Error::InvalidParameter { name: python_name(names, name), reason },
        Error::NotPositiveDefinite { name } => Error::NotPositiveDefinite { name: python_name(names, name) },
        Error::Core(e) => Error::Core(rename_core(e, names)),
        e => e,
    }
}

/// A simulator error whose argument is renamed to the Python call's name.
pub(crate) fn rename_sim(err: sim_rapier::SimError, names: &Names) -> sim_rapier::SimError {
    use sim_rapier::SimError;
    match err {
        SimError::InvalidArgument { argument, reason } => {
            SimError::InvalidArgument { argument: python_name(names, argument), reason }
        }
        SimError::Core(e) => SimError::Core(rename_core(e, names)),
        e => e,
    }
}

/// Converts a result into a Python result, naming arguments as the Python call does.
pub(crate) trait ToPyNamed<T> {
    /// The value, or the error with its argument renamed by `names`.
    fn to_py_named(self, names: &Names) -> PyResult<T>;
}

impl<T> ToPyNamed<T> for d3fields_core::Result<T> {
    fn to_py_named(self, names: &Names) -> PyResult<T> {
        self.map_err(|e| core_error(rename_core(e, names)))
    }
}

impl<T> ToPyNamed<T> for sim_rapier::Result<T> {
    fn to_py_named(self, names: &Names) -> PyResult<T> {
        self.map_err(|e| sim_error(rename_sim(e, names)))
    }
}

impl<T> ToPyNamed<T> for d3fields_mppi::Result<T> {
    fn to_py_named(self, names: &Names) -> PyResult<T> {
        self.map_err(|e| mppi_error(rename_mppi(e, names)))
    }
}

impl<T> ToPyNamed<T> for d3fields::Result<T> {
    fn to_py_named(self, names: &Names) -> PyResult<T> {
        self.map_err(|e| {
            root_error(match e {
                d3fields::Error::InvalidArgument { argument, reason } => {
                    d3fields::Error::InvalidArgument { argument: python_name(names, argument), reason }
                }
                e => e,
            })
        })
    }
}

/// A rearrangement or push-data error, mapped by its source (core, planner,
/// simulator as their own errors); an invalid argument becomes `ValueError`,
/// a failed read or write `OSError`.
pub(crate) fn root_error(err: d3fields::Error) -> PyErr {
    use d3fields::Error;
    match err {
        Error::Core(e) => core_error(e),
        Error::Mppi(e) => mppi_error(e),
        Error::Sim(e) => sim_error(e),
        e @ Error::InvalidArgument { .. } => PyValueError::new_err(e.to_string()),
        e @ (Error::Io { .. } | Error::Read { .. }) => PyOSError::new_err(e.to_string()),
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
    use d3fields_core::Error;
    match err {
        e @ Error::Io { .. } => PyOSError::new_err(e.to_string()),
        e @ Error::TooLarge { .. } => PyMemoryError::new_err(e.to_string()),
        e @ Error::Interrupted => PyKeyboardInterrupt::new_err(e.to_string()),
        e => PyValueError::new_err(e.to_string()),
    }
}

/// A planner/dynamics error as `ValueError` (`OSError` for I/O) with the
/// crate's message.
pub(crate) fn mppi_error(err: d3fields_mppi::Error) -> PyErr {
    match err {
        d3fields_mppi::Error::Core(e) => core_error(e),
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

/// How often [`compute_long`] wakes to run the interpreter's signal
/// handlers: often enough that Ctrl-C feels immediate, rarely enough that
/// the waiting costs nothing measurable.
const SIGNAL_CHECK_INTERVAL: Duration = Duration::from_millis(50);

/// Runs `f` with the GIL released, turning a panic into `RuntimeError`.
/// For calls that end quickly; long ones go through [`compute_long`].
pub(crate) fn compute<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    F: Send + FnOnce() -> T,
    T: Send,
{
    py.detach(|| catch_unwind(AssertUnwindSafe(f))).map_err(panic_error)
}

/// [`compute`] for calls that may run long (physics, pushes, tracking,
/// planning, rearrangement): `f` runs on a scoped worker thread with a stop
/// flag installed (see [`d3fields_core::interrupt`]) while this thread waits
/// without the GIL, waking every [`SIGNAL_CHECK_INTERVAL`] to run
/// `Python::check_signals`. When a signal handler raises (Ctrl-C:
/// `KeyboardInterrupt`), the flag is raised, the loop inside `f` stops at
/// its next step, and this returns that exception whatever `f` returned.
pub(crate) fn compute_long<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    F: Send + FnOnce() -> T,
    T: Send,
{
    let flag = Arc::new(AtomicBool::new(false));
    // Set by the worker when `f` has returned (or unwound), with a wake-up.
    let done = (Mutex::new(false), Condvar::new());
    let mut pending: Option<PyErr> = None;
    let result = std::thread::scope(|scope| {
        let worker_flag = Arc::clone(&flag);
        let done = &done;
        let worker = scope.spawn(move || {
            let result = interrupt::with_flag(worker_flag, || catch_unwind(AssertUnwindSafe(f)));
            *done.0.lock().unwrap_or_else(PoisonError::into_inner) = true;
            done.1.notify_all();
            result
        });
        loop {
            let finished = py.detach(|| {
                let guard = done.0.lock().unwrap_or_else(PoisonError::into_inner);
                let (guard, _) = done
                    .1
                    .wait_timeout_while(guard, SIGNAL_CHECK_INTERVAL, |finished| !*finished)
                    .unwrap_or_else(PoisonError::into_inner);
                *guard
            });
            if finished {
                break;
            }
            if pending.is_none()
                && let Err(e) = py.check_signals()
            {
                flag.store(true, Ordering::Relaxed);
                pending = Some(e);
            }
        }
        worker.join()
    });
    if let Some(err) = pending {
        return Err(err);
    }
    match result {
        Ok(Ok(value)) => Ok(value),
        Ok(Err(payload)) | Err(payload) => Err(panic_error(payload)),
    }
}

/// A Rust panic (a bug: the core promises not to panic) as `RuntimeError`.
fn panic_error(payload: Box<dyn std::any::Any + Send>) -> PyErr {
    let msg = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    PyRuntimeError::new_err(format!("d3fields internal error (please report): {msg}"))
}
