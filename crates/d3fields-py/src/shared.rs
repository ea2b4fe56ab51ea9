//! [`Shared`]: the mutable state of a Python object that several Python
//! threads may use at once.
//!
//! The classes holding mutable state (`Sim`, `Tracker`, `PushPlanner`, …)
//! are `frozen` pyclasses whose state sits in a `Shared`: calls that only
//! read take a shared lock (several renders run at once), calls that change
//! the state take the exclusive lock, and a call that finds the lock taken
//! **waits its turn** with the GIL released instead of failing with PyO3's
//! "Already borrowed". Locks are only ever taken without the GIL and never
//! held while re-acquiring it, so waiting cannot deadlock with the
//! interpreter.

use std::sync::{PoisonError, RwLock};

use pyo3::prelude::*;

use crate::error::{compute, compute_long};

/// A value behind a reader–writer lock, taken with the GIL released.
pub(crate) struct Shared<T>(RwLock<T>);

impl<T: Send + Sync> Shared<T> {
    /// Wraps `value`.
    pub(crate) fn new(value: T) -> Self {
        Self(RwLock::new(value))
    }

    /// `f` on the value under the shared lock, GIL released. For reads
    /// (also long ones: rendering); a panic inside becomes `RuntimeError`.
    pub(crate) fn read<R: Send>(&self, py: Python<'_>, f: impl Send + FnOnce(&T) -> R) -> PyResult<R> {
        compute(py, || f(&self.0.read().unwrap_or_else(PoisonError::into_inner)))
    }

    /// `f` on the value under the exclusive lock, GIL released, for quick
    /// changes.
    pub(crate) fn write<R: Send>(&self, py: Python<'_>, f: impl Send + FnOnce(&mut T) -> R) -> PyResult<R> {
        compute(py, || f(&mut self.0.write().unwrap_or_else(PoisonError::into_inner)))
    }

    /// `f` on the value under the exclusive lock through
    /// [`compute_long`]: Ctrl-C stops it at its next step with
    /// `KeyboardInterrupt`.
    pub(crate) fn write_long<R: Send>(&self, py: Python<'_>, f: impl Send + FnOnce(&mut T) -> R) -> PyResult<R> {
        compute_long(py, || f(&mut self.0.write().unwrap_or_else(PoisonError::into_inner)))
    }
}
