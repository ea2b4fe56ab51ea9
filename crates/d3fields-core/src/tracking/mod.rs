//! Tracking keypoints frame to frame (paper Sec. 3.3): [`Tracker`] and the
//! Gram-matrix form of its descriptor loss.

mod gram;
mod tracker;

pub use tracker::{Track, TrackStep, Tracker, TrackerParams, TrackingMode};
