//! Umbrella crate of the d3fields workspace: it re-exports the member crates,
//! holds the end-to-end [`rearrange`] loop that uses all of them, and owns the
//! workspace-level `examples/`, `benches/` and `tests/`.
#![warn(missing_docs)]

pub use d3fields_core as core;
pub use d3fields_mppi as mppi;
pub use sim_rapier as sim;

pub use error::{Error, Result};

pub mod error;
pub mod push_data;
pub mod rearrange;
