//! Interrupting long calls: a stop flag the caller raises, checked between
//! steps.
//!
//! Long loops (physics steps, pushes, tracking iterations, MPPI rounds,
//! rearrangement episodes) call [`check`] between steps. It reads the flag
//! that the caller installed for the current thread with [`with_flag`] and
//! returns [`Error::Interrupted`] once the flag is raised. Work split over
//! rayon's threads takes the flag along: read [`token`] on the calling
//! thread and run the parallel closure under [`with_token`] (or call
//! [`Token::check`] in it).
//!
//! Without a flag, `check` never interrupts: Rust callers see no change. The
//! Python bindings run long calls on a worker thread with a flag installed
//! while the interpreter's thread waits, running `Python::check_signals`
//! every few tens of milliseconds; Ctrl-C raises the flag, the call stops at
//! its next step and Python raises `KeyboardInterrupt`.

use std::cell::RefCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::error::{Error, Result};

thread_local! {
    static FLAG: RefCell<Token> = const { RefCell::new(Token(None)) };
}

/// A handle on the current call's stop flag (none: never interrupted),
/// cheap to clone into parallel closures.
#[derive(Debug, Clone, Default)]
pub struct Token(Option<Arc<AtomicBool>>);

impl Token {
    /// [`Error::Interrupted`] if the flag is raised, else `Ok`.
    pub fn check(&self) -> Result<()> {
        match &self.0 {
            Some(flag) if flag.load(Ordering::Relaxed) => Err(Error::Interrupted),
            _ => Ok(()),
        }
    }
}

/// Runs `f` with `flag` installed for this thread, then restores the flag
/// installed before (flags nest; the previous one comes back on every exit,
/// unwinding included).
///
/// ```
/// use std::sync::Arc;
/// use std::sync::atomic::{AtomicBool, Ordering};
/// use d3fields_core::interrupt::{check, with_flag};
/// let flag = Arc::new(AtomicBool::new(false));
/// assert!(with_flag(flag.clone(), check).is_ok());
/// flag.store(true, Ordering::Relaxed);
/// assert!(with_flag(flag, check).is_err());
/// assert!(check().is_ok()); // no flag outside
/// ```
pub fn with_flag<R>(flag: Arc<AtomicBool>, f: impl FnOnce() -> R) -> R {
    with_token(Token(Some(flag)), f)
}

/// Runs `f` with `token` (from [`token`] on another thread) installed for
/// this thread: how work moved to rayon's threads keeps its caller's flag.
pub fn with_token<R>(token: Token, f: impl FnOnce() -> R) -> R {
    struct Restore(Token);
    impl Drop for Restore {
        fn drop(&mut self) {
            let previous = std::mem::take(&mut self.0);
            FLAG.with(|t| *t.borrow_mut() = previous);
        }
    }
    let _restore = Restore(FLAG.with(|t| t.replace(token)));
    f()
}

/// This thread's token, to carry into work on other threads.
pub fn token() -> Token {
    FLAG.with(|t| t.borrow().clone())
}

/// [`Error::Interrupted`] if this thread's flag is raised, else `Ok`.
pub fn check() -> Result<()> {
    FLAG.with(|t| t.borrow().check())
}
