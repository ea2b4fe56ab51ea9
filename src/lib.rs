//! Umbrella crate of the d3fields workspace: it re-exports the member crates and
//! owns the workspace-level `examples/`, `benches/` and `tests/`.
pub use d3fields_core as core;
pub use d3fields_mppi as mppi;
pub use sim_rapier as sim;
