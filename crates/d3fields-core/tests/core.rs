//! Integration tests of d3fields-core (one binary; modules by topic).
#![allow(clippy::unwrap_used)] // test code: a panic is a failed test

mod core {
    pub mod analytic;
    pub mod backward;
    pub mod errors;
    pub mod fast_vs_reference;
    pub mod goals;
    pub mod invariants;
    pub mod scenes;
    pub mod tracking;
}
