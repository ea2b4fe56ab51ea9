//! What the loop sees: the corner views, with instance ids either as the
//! simulator gives them (the same in every view and frame) or as a per-view
//! segmenter gives them ([`sim_rapier::SegmenterIds`]: renumbered per view
//! and frame, small masks dropped, each with its class).
//!
//! With a segmenter, every frame runs
//!
//! 1. the instance association across views ([`associate`]: voxel IoU,
//!    classes must agree) into consensus instances `k = 1..K`;
//! 2. on the first frame, the consensus instances *are* the loop's objects
//!    (object `j` ↔ instance `j + 1`, its class the segmenter's);
//! 3. on later frames, the ids are kept from the tracked keypoints: each
//!    object's keypoints are projected into every view, and where a
//!    keypoint is visible (its depth within 1.5 cm of the reading) it votes
//!    for the consensus id under it; consensus instances are matched to
//!    objects by the minimum-cost assignment on `1 − votes/(keypoints · views)`
//!    (only within a class, only with at least one vote); an unmatched
//!    instance becomes background.
//!
//! The arm's pixels keep the robot label: a robot knows its own mask from
//! its joint angles. Which simulator instance each object is, is worked out
//! once (majority of the true labels under it on the first frame) and used
//! only to judge the episode.

use d3fields_core::assignment::assign;
use d3fields_core::association::{AssociationParams, ViewSegmentation, associate};
use d3fields_core::{Field, View};
use nalgebra::Point3;
use sim_rapier::{Rendering, Scene, SegmenterIds};

use super::params::RearrangeParams;
use super::task::TaskSpec;
use crate::error::{Error, Result};

/// A keypoint votes only where its depth is within this of the reading, metres.
const VISIBLE_WITHIN_M: f64 = 0.015;

/// The loop's objects as perception knows them.
#[derive(Debug, Clone)]
pub(super) struct Perception {
    segmenter: Option<SegmenterIds>,
    association: AssociationParams,
    /// Per loop object, its class (category code).
    pub(super) classes: Vec<u32>,
    /// Per loop object, the simulator instance it is (for judging only).
    pub(super) truth_instance: Vec<u16>,
}

/// One observation: the field, its views and the renderings behind them.
pub(super) struct Observation {
    pub(super) field: Field,
    pub(super) views: Vec<View>,
    /// Per view, the loop's labels (object `j` is `j + 1`, the arm `n + 1`).
    pub(super) labels: Vec<Vec<u16>>,
    pub(super) renderings: Vec<Rendering>,
}

impl Perception {
    /// The first frame: which objects there are, and their views.
    pub(super) fn first(task: &TaskSpec, scene: &Scene, params: &RearrangeParams) -> Result<(Self, Observation)> {
        let renderings = scene.render_rig(&params.render)?;
        let Some(ids) = params.segmenter else {
            let perception = Self {
                segmenter: None,
                association: params.association,
                classes: task.objects.iter().map(|o| o.category.code() as u32).collect(),
                truth_instance: (1..=task.objects.len() as u16).collect(),
            };
            let labels = renderings.iter().map(|r| r.labels.clone()).collect();
            let observation = perception.build(scene, params, renderings, labels)?;
            return Ok((perception, observation));
        };
        let (consensus, classes) = associate_views(scene, &renderings, &ids, &params.association)?;
        let n = classes.len();
        // The true instance under each consensus id, by majority.
        let mut votes = vec![vec![0usize; scene.objects().len() + 2]; n + 1];
        for (labels, r) in consensus.iter().zip(&renderings) {
            for (&k, &t) in labels.iter().zip(&r.labels) {
                if let Some(row) = votes.get_mut(k as usize)
                    && let Some(v) = row.get_mut(t as usize)
                {
                    *v += 1;
                }
            }
        }
        let truth_instance = (1..=n)
            .map(|k| votes[k].iter().enumerate().skip(1).max_by_key(|(_, v)| **v).map_or(0, |(t, _)| t as u16))
            .collect();
        let perception = Self { segmenter: Some(ids), association: params.association, classes, truth_instance };
        let labels = consensus.into_iter().zip(&renderings).map(|(c, r)| perception.with_robot(scene, c, r)).collect();
        let observation = perception.build(scene, params, renderings, labels)?;
        Ok((perception, observation))
    }

    /// For each entry of `instance_of` (a loop object index), the index of
    /// the simulator object it is (`instance id − 1`).
    pub(super) fn simulator_instances(&self, instance_of: &[usize]) -> Vec<usize> {
        instance_of.iter().map(|&j| self.truth_instance.get(j).map_or(j, |&t| (t as usize).saturating_sub(1))).collect()
    }

    /// The number of objects.
    pub(super) fn len(&self) -> usize {
        self.classes.len()
    }

    /// A later frame; `tracked[j]` are object `j`'s keypoints as last
    /// tracked or predicted (world, metres).
    pub(super) fn observe(
        &self,
        scene: &Scene,
        params: &RearrangeParams,
        tracked: &[Vec<[f32; 3]>],
    ) -> Result<Observation> {
        let renderings = scene.render_rig(&params.render)?;
        let Some(ids) = self.segmenter else {
            let labels = renderings.iter().map(|r| r.labels.clone()).collect();
            return self.build(scene, params, renderings, labels);
        };
        let (consensus, classes) = associate_views(scene, &renderings, &ids, &self.association)?;
        let (k_count, n) = (classes.len(), self.len());
        let mut votes = vec![0usize; k_count * n];
        let cameras = scene.camera_rig().cameras();
        for (j, points) in tracked.iter().enumerate().take(n) {
            for p in points {
                for ((cam, labels), r) in cameras.iter().zip(&consensus).zip(&renderings) {
                    let (u, v, z) = cam.camera.project(Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
                    let (ui, vi) = (u.round(), v.round());
                    if !(z > 0.0 && ui >= 0.0 && vi >= 0.0 && (ui as usize) < r.width && (vi as usize) < r.height) {
                        continue;
                    }
                    let idx = vi as usize * r.width + ui as usize;
                    let reading = r.depth_m[idx] as f64;
                    let k = labels[idx] as usize;
                    if k > 0 && reading > 0.0 && (reading - z).abs() <= VISIBLE_WITHIN_M {
                        votes[(k - 1) * n + j] += 1;
                    }
                }
            }
        }
        let costs: Vec<f64> = (0..k_count * n)
            .map(|idx| {
                let (k, j) = (idx / n, idx % n);
                // A keypoint votes once per view it is seen in.
                let total = (tracked.get(j).map_or(0, |t| t.len()) * cameras.len()).max(1) as f64;
                if votes[idx] == 0 || classes[k] != self.classes[j] {
                    f64::INFINITY
                } else {
                    (1.0 - votes[idx] as f64 / total).max(0.0)
                }
            })
            .collect();
        let matched = assign(&costs, k_count, n)?;
        let mut object_of = vec![0u16; k_count + 1];
        for (k, j) in matched.row_to_column.iter().enumerate() {
            object_of[k + 1] = j.map_or(0, |j| j as u16 + 1);
        }
        let labels = consensus
            .into_iter()
            .zip(&renderings)
            .map(|(c, r)| {
                let c = c.into_iter().map(|k| object_of.get(k as usize).copied().unwrap_or(0)).collect();
                self.with_robot(scene, c, r)
            })
            .collect();
        self.build(scene, params, renderings, labels)
    }

    /// `labels` with the arm's pixels (from the renderer, as a robot knows
    /// them from its joint angles) set to the loop's robot label.
    fn with_robot(&self, scene: &Scene, mut labels: Vec<u16>, rendering: &Rendering) -> Vec<u16> {
        let robot = self.len() as u16 + 1;
        for (l, &t) in labels.iter_mut().zip(&rendering.labels) {
            if t == scene.robot_label() {
                *l = robot;
            }
        }
        labels
    }

    fn build(
        &self,
        scene: &Scene,
        params: &RearrangeParams,
        renderings: Vec<Rendering>,
        labels: Vec<Vec<u16>>,
    ) -> Result<Observation> {
        let instances = self.len() + 2;
        let views = scene
            .camera_rig()
            .cameras()
            .iter()
            .zip(&renderings)
            .zip(&labels)
            .map(|((c, r), l)| Rendering { labels: l.clone(), ..r.clone() }.to_view(&c.camera, instances))
            .collect::<d3fields_core::Result<Vec<_>>>()?;
        let field = Field::new(views.clone(), params.field)?;
        Ok(Observation { field, views, labels, renderings })
    }
}

/// The segmenter's labels of every view, associated into consensus ids:
/// per view the relabelled image, and the class of each consensus id `1..=K`.
fn associate_views(
    scene: &Scene,
    renderings: &[Rendering],
    ids: &SegmenterIds,
    params: &AssociationParams,
) -> Result<(Vec<Vec<u16>>, Vec<u32>)> {
    let local: Vec<_> = renderings.iter().enumerate().map(|(v, r)| scene.segment(r, v, ids)).collect();
    let cameras = scene.camera_rig().cameras();
    if cameras.len() != renderings.len() {
        return Err(Error::InvalidArgument {
            argument: "renderings",
            reason: format!("{} renderings for {} cameras", renderings.len(), cameras.len()),
        });
    }
    let segs: Vec<ViewSegmentation<'_>> = cameras
        .iter()
        .zip(renderings)
        .zip(&local)
        .map(|((c, r), l)| ViewSegmentation {
            camera: &c.camera,
            depth_m: &r.depth_m,
            labels: &l.labels,
            classes: &l.classes,
        })
        .collect();
    let a = associate(&segs, params)?;
    Ok((a.labels, a.classes.into_iter().skip(1).collect()))
}
