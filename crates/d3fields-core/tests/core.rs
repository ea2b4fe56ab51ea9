//! Integration tests of d3fields-core (one binary; modules by topic).
#![allow(clippy::unwrap_used)] // test code: a panic is a failed test

mod core {
    pub mod analytic;
    pub mod assignment;
    pub mod association;
    pub mod backward;
    #[cfg(all(feature = "png", feature = "npy"))]
    pub mod dataset;
    pub mod depth_smoothing;
    pub mod errors;
    pub mod fast_vs_reference;
    pub mod goal_region;
    pub mod goals;
    pub mod invariants;
    pub mod large_outputs;
    #[cfg(all(feature = "mcap", feature = "ros2"))]
    pub mod mcap_check;
    pub mod mesh;
    pub mod pca;
    pub mod projection;
    #[cfg(feature = "mcap")]
    pub mod record;
    pub mod room;
    #[cfg(feature = "ros2")]
    pub mod ros2;
    pub mod scenes;
    pub mod sparse;
    pub mod tracking;
}
