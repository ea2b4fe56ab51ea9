//! Workspace integration tests: the core field, tracking and correspondence
//! on scenes rendered by the simulator, whose ground truth is known.
#![allow(clippy::unwrap_used)] // test code: a panic is a failed test

mod d3fields {
    pub mod common;
    pub mod controller_sim;
    pub mod correspondence_sim;
    pub mod dynamics_sim;
    pub mod fuzz_corpus;
    pub mod pick_place_sim;
    pub mod push_data;
    pub mod rearrange_sim;
    pub mod reconstruct_cli;
    pub mod tracking_sim;
}
