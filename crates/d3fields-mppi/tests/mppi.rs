//! Integration tests of d3fields-mppi (one binary; the modules are below).

mod mppi {
    pub mod common;
    pub mod network;
    pub mod noise;
    pub mod planner;
    pub mod train;
}
