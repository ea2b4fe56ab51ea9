//! Which simulator object each of a controller's keypoints lies on, and
//! where in that object's frame: the ground truth the simulator's judges
//! ([`super::episode`], [`super::pick_place`]) measure tracking against.
//! The controller never sees it.

use nalgebra::Point3;
use sim_rapier::{Rendering, Scene};

use super::controller::Ids;
use super::sim_views::{simulator_objects, truth_instances};
use super::truth::{in_object_frames, tracking_error_m};
use crate::error::Result;

/// The keypoints' ground truth (see the module documentation).
pub(super) struct KeypointTruth {
    /// Per loop object, the simulator instance it is.
    truth_instance: Vec<u16>,
    /// Per keypoint, the index of the simulator object it lies on.
    pub(super) sim_of: Vec<usize>,
    /// Per keypoint, its position in that object's frame when it was last
    /// sampled.
    pub(super) in_object: Vec<Point3<f64>>,
}

impl KeypointTruth {
    /// After the first frame: the loop objects read from `labels` (the
    /// loop's, per view) against the true `renderings`, and the keypoints
    /// `keypoints_in_world` (flattened `N × 3`) on loop objects `object_of`.
    pub(super) fn new(
        ids: Ids,
        labels: &[Vec<u16>],
        renderings: &[Rendering],
        scene: &Scene,
        objects: usize,
        keypoints: (&[f32], &[usize]),
    ) -> Result<Self> {
        let truth_instance = truth_instances(ids, labels, renderings, objects, scene.objects().len());
        let mut truth = Self { truth_instance, sim_of: Vec::new(), in_object: Vec::new() };
        truth.resampled(scene, keypoints)?;
        Ok(truth)
    }

    /// For each keypoint on loop object `object_of[k]`, the simulator object.
    pub(super) fn sim_objects(&self, object_of: &[usize]) -> Vec<usize> {
        simulator_objects(&self.truth_instance, object_of.iter().copied())
    }

    /// After a re-detection: the new keypoints' objects and frames.
    pub(super) fn resampled(&mut self, scene: &Scene, (points, object_of): (&[f32], &[usize])) -> Result<()> {
        self.sim_of = self.sim_objects(object_of);
        self.in_object = in_object_frames(scene, points, &self.sim_of)?;
        Ok(())
    }

    /// Mean distance between the keypoints `points` (flattened `N × 3`, as
    /// last sampled) and where the true poses put them, metres.
    pub(super) fn tracking_error_m(&self, scene: &Scene, points: &[f32]) -> Result<f64> {
        tracking_error_m(scene, points, &self.sim_of, &self.in_object)
    }
}
