//! What the simulator's corner cameras show, as the controller's views
//! ([`sim_views`]: the simulator's ids, or a simulated per-view
//! segmenter's), and the ground-truth bookkeeping around them: which
//! simulator object each loop object is ([`truth_instances`]).

use d3fields_core::DescriptorMap;
use sim_rapier::{Rendering, Scene};

use super::controller::{CameraView, Ids};
use super::params::RearrangeParams;
use super::task::TaskSpec;
use crate::error::Result;

/// How the loop reads the simulator's ids under `params`.
pub(super) fn ids_of(params: &RearrangeParams) -> Ids {
    if params.segmenter.is_some() { Ids::PerView } else { Ids::Consistent }
}

/// The class (category code) of each of `task`'s objects.
pub(super) fn task_classes(task: &TaskSpec) -> Vec<u32> {
    task.objects.iter().map(|o| o.category.code() as u32).collect()
}

/// The corner rig's views of `scene`, with the simulator's ids or, with
/// `params.segmenter`, a per-view segmenter's; and the renderings behind
/// them (ground truth).
pub(super) fn sim_views(scene: &Scene, params: &RearrangeParams) -> Result<(Vec<CameraView>, Vec<Rendering>)> {
    let renderings = scene.render_rig(&params.render)?;
    let cameras = scene.camera_rig().cameras();
    let robot = scene.robot_label();
    let views = cameras
        .iter()
        .zip(&renderings)
        .enumerate()
        .map(|(v, (c, r))| {
            let (labels, classes) = match &params.segmenter {
                None => (r.labels.clone(), Vec::new()),
                Some(ids) => {
                    let local = scene.segment(r, v, ids);
                    (local.labels, local.classes)
                }
            };
            Ok(CameraView {
                camera: c.camera.clone(),
                depth_m: r.depth_m.clone(),
                rgb: r.rgb.clone(),
                descriptors: DescriptorMap::new(r.grid_rows, r.grid_cols, r.channels, r.descriptors.clone())?,
                labels,
                classes,
                robot_mask: r.labels.iter().map(|&t| t == robot).collect(),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((views, renderings))
}

/// Per loop object, the simulator instance it is (for judging only): with
/// consistent ids, itself; with a segmenter's, the majority of the true
/// labels under its first-frame labels `loop_labels`.
pub(super) fn truth_instances(
    ids: Ids,
    loop_labels: &[Vec<u16>],
    renderings: &[Rendering],
    objects: usize,
    sim_objects: usize,
) -> Vec<u16> {
    if ids == Ids::Consistent {
        return (1..=objects as u16).collect();
    }
    let mut votes = vec![vec![0usize; sim_objects + 2]; objects + 1];
    for (labels, r) in loop_labels.iter().zip(renderings) {
        for (&k, &t) in labels.iter().zip(&r.labels) {
            if let Some(row) = votes.get_mut(k as usize)
                && let Some(v) = row.get_mut(t as usize)
            {
                *v += 1;
            }
        }
    }
    (1..=objects)
        .map(|k| votes[k].iter().enumerate().skip(1).max_by_key(|(_, v)| **v).map_or(0, |(t, _)| t as u16))
        .collect()
}

/// For each keypoint on loop object `object_of[k]`, the index of the
/// simulator object it is (`truth_instance − 1`; itself where the loop
/// object has no truth instance): for judging and for the oracle only.
pub(super) fn simulator_objects(truth_instance: &[u16], object_of: impl IntoIterator<Item = usize>) -> Vec<usize> {
    object_of.into_iter().map(|j| truth_instance.get(j).map_or(j, |&t| (t as usize).saturating_sub(1))).collect()
}
