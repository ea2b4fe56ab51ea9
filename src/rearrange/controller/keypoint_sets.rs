//! The loops' objects' keypoints as one set: concatenated over objects
//! (flattened `N × 3`), with each keypoint's object.

use d3fields_core::keypoints::Keypoints;
use d3fields_core::tracking::Tracker;

/// The tracked keypoints, concatenated over objects, flattened `N × 3`.
pub(super) fn tracked_points(tracker: &Tracker) -> Vec<f32> {
    tracker.tracks().iter().flat_map(|t| t.points_in_world.iter().flatten().copied()).collect()
}

/// The keypoints concatenated over objects, flattened `N × 3`.
pub(super) fn concat(keypoints: &[Keypoints]) -> Vec<f32> {
    keypoints.iter().flat_map(|k| k.points_in_world.iter().flatten().copied()).collect()
}

/// For each keypoint (concatenated over objects), its object's index.
pub(super) fn object_of_keypoints(keypoints: &[Keypoints]) -> Vec<usize> {
    keypoints.iter().enumerate().flat_map(|(i, k)| std::iter::repeat_n(i, k.points_in_world.len())).collect()
}
