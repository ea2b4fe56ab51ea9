//! What the loop sees: a frame's views ([`CameraView`]), with instance ids
//! either consistent across views and frames ([`Ids::Consistent`], the
//! simulator's own) or as a per-view segmenter gives them ([`Ids::PerView`]:
//! renumbered per view and frame, each with its class).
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
//! The arm's pixels ([`CameraView::robot_mask`]) take the loop's robot
//! label `n + 1` (`n` objects) whatever the ids say.

use d3fields_core::assignment::assign;
use d3fields_core::association::{AssociationParams, ViewSegmentation, associate};
use d3fields_core::{Field, FieldParams, QueryOutputs};
use nalgebra::Point3;

use super::controller::{CameraView, Ids};
use crate::error::Result;

/// A keypoint votes only where its depth is within this of the reading, metres.
const VISIBLE_WITHIN_M: f64 = 0.015;

/// The loop's objects as perception knows them.
#[derive(Debug, Clone)]
pub(super) struct Perception {
    ids: Ids,
    association: AssociationParams,
    field: FieldParams,
    /// Per loop object, its class (category code).
    pub(super) classes: Vec<u32>,
}

/// One observation: the field (its views are [`Field::views`]).
pub(super) struct Perceived {
    pub(super) field: Field,
    /// Per view, the loop's labels (object `j` is `j + 1`, the arm `n + 1`).
    pub(super) labels: Vec<Vec<u16>>,
}

impl Perception {
    /// The first frame: which objects there are, and their views. With
    /// [`Ids::Consistent`] the objects are the goal's, of `goal_classes`.
    pub(super) fn first(
        views: Vec<CameraView>,
        ids: Ids,
        goal_classes: &[u32],
        association: AssociationParams,
        field: FieldParams,
    ) -> Result<(Self, Perceived)> {
        if ids == Ids::Consistent {
            let perception = Self { ids, association, field, classes: goal_classes.to_vec() };
            let labels = views.iter().map(|v| perception.with_robot(v.labels.clone(), v)).collect();
            let observation = perception.build(views, labels)?;
            return Ok((perception, observation));
        }
        let (consensus, classes) = associate_views(&views, &association)?;
        let perception = Self { ids, association, field, classes };
        let labels = consensus.into_iter().zip(&views).map(|(c, v)| perception.with_robot(c, v)).collect();
        let observation = perception.build(views, labels)?;
        Ok((perception, observation))
    }

    /// The number of objects.
    pub(super) fn len(&self) -> usize {
        self.classes.len()
    }

    /// A later frame; `tracked[j]` are object `j`'s keypoints as last
    /// tracked or predicted (world, metres).
    pub(super) fn observe(&self, views: Vec<CameraView>, tracked: &[Vec<[f32; 3]>]) -> Result<Perceived> {
        if self.ids == Ids::Consistent {
            let labels = views.iter().map(|v| self.with_robot(v.labels.clone(), v)).collect();
            return self.build(views, labels);
        }
        let (consensus, classes) = associate_views(&views, &self.association)?;
        let (k_count, n) = (classes.len(), self.len());
        let mut votes = vec![0usize; k_count * n];
        for (j, points) in tracked.iter().enumerate().take(n) {
            for p in points {
                for (view, labels) in views.iter().zip(&consensus) {
                    let cam = &view.camera;
                    let (width, height) = (cam.intrinsics().width, cam.intrinsics().height);
                    let (u, v, z) = cam.project(Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
                    let (ui, vi) = (u.round(), v.round());
                    if !(z > 0.0 && ui >= 0.0 && vi >= 0.0 && (ui as usize) < width && (vi as usize) < height) {
                        continue;
                    }
                    let idx = vi as usize * width + ui as usize;
                    let reading = view.depth_m[idx] as f64;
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
                let total = (tracked.get(j).map_or(0, |t| t.len()) * views.len()).max(1) as f64;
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
            .zip(&views)
            .map(|(c, v)| {
                let c = c.into_iter().map(|k| object_of.get(k as usize).copied().unwrap_or(0)).collect();
                self.with_robot(c, v)
            })
            .collect();
        self.build(views, labels)
    }

    /// `labels` with the arm's pixels set to the loop's robot label.
    fn with_robot(&self, mut labels: Vec<u16>, view: &CameraView) -> Vec<u16> {
        let robot = self.len() as u16 + 1;
        for (l, &arm) in labels.iter_mut().zip(&view.robot_mask) {
            if arm {
                *l = robot;
            }
        }
        labels
    }

    /// The field of `views` (moved into it) with the loop's `labels`.
    fn build(&self, views: Vec<CameraView>, labels: Vec<Vec<u16>>) -> Result<Perceived> {
        let instances = self.len() + 2;
        let core_views = views
            .into_iter()
            .zip(&labels)
            .map(|(v, l)| v.into_view(l.clone(), instances))
            .collect::<d3fields_core::Result<Vec<_>>>()?;
        let field = Field::new(core_views, self.field)?;
        Ok(Perceived { field, labels })
    }
}

/// The segmenter's labels of every view, associated into consensus ids:
/// per view the relabelled image, and the class of each consensus id `1..=K`.
fn associate_views(views: &[CameraView], params: &AssociationParams) -> Result<(Vec<Vec<u16>>, Vec<u32>)> {
    let segs: Vec<ViewSegmentation<'_>> = views
        .iter()
        .map(|v| ViewSegmentation { camera: &v.camera, depth_m: &v.depth_m, labels: &v.labels, classes: &v.classes })
        .collect();
    let a = associate(&segs, params)?;
    Ok((a.labels, a.classes.into_iter().skip(1).collect()))
}

/// Fraction of `points` the field sees on `instance`'s surface: valid,
/// `|d| < 1 cm` and normalised instance probability above ½.
pub(super) fn on_instance_fraction(field: &Field, points: &[[f32; 3]], instance: usize) -> Result<f32> {
    let s = field.query(points, None, QueryOutputs { features: false, masks: true, color: false })?;
    let m = field.instances();
    let p = s.masks.unwrap_or_default();
    let on = (0..points.len())
        .filter(|&k| {
            let row = &p[k * m..(k + 1) * m];
            let total: f32 = row.iter().sum();
            s.valid[k] && s.d[k].abs() < 0.01 && total > 0.0 && row.get(instance).is_some_and(|&q| q / total > 0.5)
        })
        .count();
    Ok(on as f32 / points.len().max(1) as f32)
}
