//! Integration tests of d3fields-core (one binary; modules by topic).
#![allow(clippy::unwrap_used)] // test code: a panic is a failed test

mod core {
    pub mod analytic;
    pub mod backward;
    pub mod errors;
    pub mod fast_vs_reference;
    pub mod goals;
    pub mod goal_region;
    pub mod invariants;
    pub mod scenes;
    pub mod tracking;
    pub mod mesh;
    pub mod pca;
    pub mod association;
    #[cfg(all(feature = "png", feature = "npy"))]
    pub mod dataset;
    #[cfg(feature = "mcap")]
    pub mod record;
}
