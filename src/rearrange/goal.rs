//! Goals given as 2D images, turned into the planning cost (paper Eq. 7–8).
//!
//! A [`GoalView`] is a goal image's descriptor map (and optional instance
//! labels) seen by a known reference camera, plus which goal label shows
//! which task object. [`goal_cost`] matches each object's keypoint
//! descriptors to the cells of that object's label (Eq. 7) and sums, over
//! views and objects, the squared pixel distances between the projected
//! keypoints and their goal points (Eq. 8). Keypoint `j` of one of the `m`
//! constrained objects is weighted `w_j = (σ_j² + σ₀²)⁻¹ / (m Σ_k (σ_k² + σ₀²)⁻¹)`,
//! with `σ_j` the spread of its match (Eq. 7's softmax, pixels) and `σ₀` half
//! a goal-image patch: keypoints on faces the goal image does not show match
//! diffusely and count little. The cost is a weighted mean squared pixel
//! error, in pixels².

use d3fields_core::correspondence::{CorrespondenceParams, GoalImage, goal_correspondence};
use d3fields_core::goal_cost::{GoalCost, GoalTerm};
use d3fields_core::goal_region::GoalRegion;
use d3fields_core::keypoints::Keypoints;
use d3fields_core::{Camera, DescriptorMap};
use nalgebra::Point3;
use sim_rapier::{CameraRig, RenderParams, Rendering, Scene, centred_intrinsics};

use super::planar_fit::RobustGoal;
use super::task::{Task, TaskSpec};
use crate::error::{Error, Result};

/// How the debris task's goal region is drawn into the goal image: this
/// colour, blended half and half with the table.
const REGION_RGB: [f32; 3] = [0.95, 0.85, 0.2];

/// One goal image as the planner uses it.
#[derive(Debug, Clone)]
pub struct GoalView {
    /// The reference camera the goal image is seen from.
    pub camera: Camera,
    /// Its descriptor map (and labels, if any).
    pub image: GoalImage,
    /// `(goal label, task object index)`: which cells show which object.
    /// With no labels in the image, the label is ignored and every cell is a
    /// candidate.
    pub objects: Vec<(u16, usize)>,
}

/// The virtual reference camera: 0.75 m straight above the workspace centre,
/// 640 × 480 pixels, focal length 600 px; image right = world `+x`.
///
/// ```
/// let cam = d3fields::rearrange::reference_camera().unwrap();
/// let (u, v, z) = cam.project(nalgebra::Point3::new(-0.04, 0.0, 0.0));
/// assert!((u - 319.5).abs() < 1e-9 && (v - 239.5).abs() < 1e-9 && (z - 0.75).abs() < 1e-12);
/// ```
pub fn reference_camera() -> Result<Camera> {
    Ok(CameraRig::top_down(centred_intrinsics(600.0, 640, 480)?, Point3::new(-0.04, 0.0, 0.0), 0.75)?)
}

/// A rendered goal: the rendering (for pictures) and its [`GoalView`].
#[derive(Debug, Clone)]
pub struct RenderedGoal {
    /// What the reference camera saw in the goal scene.
    pub rendering: Rendering,
    /// The goal view made from it.
    pub view: GoalView,
}

/// Renders every goal image of `task` from `camera`: the goal scene (other
/// instances at the goal poses) with the simulator's synthetic descriptors.
/// For [`Task::Debris`], the empty table with the goal region (a disc of
/// [`TaskSpec::goal_radius_m`] around the goal centre) drawn in: blended
/// colour, and label 1 on its pixels.
pub fn render_goals(task: &TaskSpec, camera: &Camera, params: &RenderParams) -> Result<Vec<RenderedGoal>> {
    (0..task.goal_images.len())
        .map(|g| {
            let scene = Scene::new(&task.goal_scene_spec(g)?)?;
            let mut rendering = scene.render(camera, params)?;
            if task.task == Task::Debris {
                let o = &task.objects[0];
                let region = GoalRegion::disc(camera.clone(), [o.goal.x_m, o.goal.y_m], task.goal_radius_m, 0.0)?;
                for (i, _) in region.inside().iter().enumerate().filter(|(_, b)| **b) {
                    rendering.labels[i] = 1;
                    for (c, &r) in rendering.rgb[3 * i..3 * i + 3].iter_mut().zip(&REGION_RGB) {
                        *c = 0.5 * *c + 0.5 * r;
                    }
                }
            }
            let map = DescriptorMap::new(
                rendering.grid_rows,
                rendering.grid_cols,
                rendering.channels,
                rendering.descriptors.clone(),
            )?;
            let image = GoalImage::new(map, rendering.width, rendering.height, Some(rendering.labels.clone()))?;
            let objects = task.goal_images[g].objects.iter().enumerate().map(|(k, &i)| ((k + 1) as u16, i)).collect();
            Ok(RenderedGoal { rendering, view: GoalView { camera: camera.clone(), image, objects } })
        })
        .collect()
}

/// The caller's goal views, or the task's rendered goal images from
/// `camera` (with their renderings, for pictures).
pub(super) fn goal_views_or_rendered(
    task: &TaskSpec,
    goal_views: Option<Vec<GoalView>>,
    camera: &Camera,
    params: &RenderParams,
) -> Result<(Vec<GoalView>, Vec<Rendering>)> {
    Ok(match goal_views {
        Some(v) => (v, Vec::new()),
        None => {
            let rendered = render_goals(task, camera, params)?;
            let renderings = rendered.iter().map(|g| g.rendering.clone()).collect();
            (rendered.into_iter().map(|g| g.view).collect(), renderings)
        }
    })
}

/// The goal region of a debris goal view: the pixels its labels give its
/// first `(label, object)` pair. The image's size must be the camera's.
pub fn goal_region(view: &GoalView) -> Result<GoalRegion> {
    let &(label, _) = view
        .objects
        .first()
        .ok_or_else(|| Error::InvalidArgument { argument: "views", reason: "the goal view names no object".into() })?;
    let labels = view.image.labels().ok_or_else(|| Error::InvalidArgument {
        argument: "views",
        reason: "a debris goal image needs labels: the goal region's pixels carry its label".into(),
    })?;
    let k = view.camera.intrinsics();
    if view.image.size_px() != (k.width, k.height) {
        return Err(Error::InvalidArgument {
            argument: "views",
            reason: format!("goal image {:?} px, but its camera is {} × {}", view.image.size_px(), k.width, k.height),
        });
    }
    Ok(GoalRegion::new(view.camera.clone(), labels.iter().map(|&l| l == label).collect())?)
}

/// The goal region on the plane `z = height_m`: the centre (where its pixel
/// centroid's ray meets the plane) and the radius of the disc of equal area,
/// metres; `None` if the rays miss the plane.
pub fn region_on_table(region: &GoalRegion, height_m: f64) -> Option<([f64; 2], f64)> {
    let c = region.centroid_px();
    let r_px = (region.area_px() as f64 / std::f64::consts::PI).sqrt();
    let centre = ray_at_height(region.camera(), [c[0] as f32, c[1] as f32], height_m)?;
    let edge = ray_at_height(region.camera(), [(c[0] + r_px) as f32, c[1] as f32], height_m)?;
    Some((centre, (edge[0] - centre[0]).hypot(edge[1] - centre[1])))
}

/// The goal of one rearrangement: the cost over the concatenated keypoints of
/// all objects and, per keypoint, its goal point on the table (the goal
/// pixel's ray cut at the keypoint's height) for push proposals.
#[derive(Debug, Clone)]
pub struct Goal {
    /// Eq. 8 over all keypoints.
    pub cost: GoalCost,
    /// Per keypoint: its goal position `(x, y)` (world, metres), if some view
    /// constrains it.
    pub targets_xy: Vec<Option<[f32; 2]>>,
}

/// Builds the goal from `views` for the objects' keypoints (`keypoints[i]`
/// belongs to task object `i`; the cost indexes their concatenation).
///
/// With `robust`, each object's matches are weighted by how well they agree
/// with its rigid motion ([`RobustGoal`]).
pub fn goal_cost(
    views: &[GoalView],
    keypoints: &[Keypoints],
    params: &CorrespondenceParams,
    robust: Option<&RobustGoal>,
) -> Result<Goal> {
    let mut matches = Vec::new();
    for view in views {
        for &(label, object) in &view.objects {
            matches.push(ObjectMatch::new(view, label, object, keypoints, params, robust)?);
        }
    }
    let total: usize = keypoints.iter().map(|k| k.points_in_world.len()).sum();
    assemble_goal(&matches.iter().collect::<Vec<_>>(), total)
}

/// One object's keypoints matched to its label in one goal view (Eq. 7),
/// before the `m` constrained objects share the weights.
#[derive(Debug, Clone)]
pub(super) struct ObjectMatch {
    camera: Camera,
    /// The object's keypoints in the concatenation.
    indices: std::ops::Range<usize>,
    goal_px: Vec<[f32; 2]>,
    /// Per keypoint, `(σ_j² + σ₀²)⁻¹`.
    inverse_variance: Vec<f32>,
    /// Per keypoint, its goal position `(x, y)` at its own height, metres.
    targets_xy: Vec<Option<[f32; 2]>>,
}

impl ObjectMatch {
    /// Matches object `object`'s keypoints to goal label `label` of `view`.
    pub(super) fn new(
        view: &GoalView,
        label: u16,
        object: usize,
        keypoints: &[Keypoints],
        params: &CorrespondenceParams,
        robust: Option<&RobustGoal>,
    ) -> Result<Self> {
        let kp = keypoints.get(object).ok_or_else(|| Error::InvalidArgument {
            argument: "views",
            reason: format!("goal view names object {object}, but there are {} keypoint sets", keypoints.len()),
        })?;
        let offset: usize = keypoints[..object].iter().map(|k| k.points_in_world.len()).sum();
        let corr = goal_correspondence(
            &view.image,
            &kp.descriptors,
            &CorrespondenceParams { instance: Some(label), ..*params },
        )?;
        // Inverse-variance weights: a keypoint whose match is spread over
        // the image (a face the goal image does not show) counts little.
        let floor_px = 0.5 * view.image.cell_width_px();
        let mut inverse_variance: Vec<f32> =
            corr.spread_px.iter().map(|s| 1.0 / (s * s + floor_px * floor_px)).collect();
        let mut targets_xy: Vec<Option<[f32; 2]>> = corr
            .points_px
            .iter()
            .zip(&kp.points_in_world)
            .map(|(px, p)| ray_at_height(&view.camera, *px, p[2] as f64).map(|q| [q[0] as f32, q[1] as f32]))
            .collect();
        if let Some(robust) = robust {
            // Down-weight the matches the object's rigid motion disagrees with.
            let pairs: Vec<([f32; 2], [f32; 2], f32)> = kp
                .points_in_world
                .iter()
                .zip(&targets_xy)
                .zip(&inverse_variance)
                .map(|((p, t), &w)| match t {
                    Some(t) => ([p[0], p[1]], *t, w),
                    None => ([p[0], p[1]], [p[0], p[1]], 0.0),
                })
                .collect();
            if let Some(rho) = super::planar_fit::robust_weights(&pairs, robust) {
                for (w, r) in inverse_variance.iter_mut().zip(rho) {
                    *w *= r;
                }
            }
        }
        let mut goal_px = corr.points_px;
        if robust.is_some_and(|r| r.rigid_targets) {
            rigid_targets(&view.camera, &kp.points_in_world, &inverse_variance, &mut targets_xy, &mut goal_px);
        }
        Ok(Self {
            camera: view.camera.clone(),
            indices: offset..offset + kp.points_in_world.len(),
            goal_px,
            inverse_variance,
            targets_xy,
        })
    }
}

/// Moves every matched goal point onto the weighted planar rigid fit of the
/// object's keypoints `points` onto them ([`super::planar_fit::PlanarFit`],
/// weights `weights`): `q_j ← fit(p_j)` at the keypoint's own height, and
/// its goal pixel to where `camera` sees it. Leaves them as they are when
/// the fit needs more matches, and a point the camera does not see in
/// front of it.
fn rigid_targets(
    camera: &Camera,
    points: &[[f32; 3]],
    weights: &[f32],
    targets_xy: &mut [Option<[f32; 2]>],
    goal_px: &mut [[f32; 2]],
) {
    let pairs =
        points.iter().zip(targets_xy.iter()).zip(weights).filter_map(|((p, t), &w)| t.map(|t| ([p[0], p[1]], t, w)));
    let Some(fit) = super::planar_fit::PlanarFit::weighted(pairs) else { return };
    for ((t, px), p) in targets_xy.iter_mut().zip(goal_px.iter_mut()).zip(points) {
        if t.is_none() {
            continue;
        }
        let q = fit.apply([p[0], p[1]]);
        let (u, v, z) = camera.project(Point3::new(q[0] as f64, q[1] as f64, p[2] as f64));
        if z > 0.0 && u.is_finite() && v.is_finite() {
            *t = Some(q);
            *px = [u as f32, v as f32];
        }
    }
}

/// The goal (Eq. 8) over `matches`, the `m` constrained objects, for a
/// concatenation of `total` keypoints: keypoint `j` weighted
/// `w_j = (σ_j² + σ₀²)⁻¹ / (m Σ_k (σ_k² + σ₀²)⁻¹)` within its object; a later
/// match's goal positions replace an earlier one's.
pub(super) fn assemble_goal(matches: &[&ObjectMatch], total: usize) -> Result<Goal> {
    if matches.is_empty() {
        return Err(Error::InvalidArgument { argument: "views", reason: "no goal view constrains any object".into() });
    }
    let constrained = matches.len();
    let mut targets_xy = vec![None; total];
    let mut terms = Vec::with_capacity(constrained);
    for m in matches {
        for (k, t) in m.indices.clone().zip(&m.targets_xy) {
            if let Some(slot) = targets_xy.get_mut(k) {
                *slot = *t;
            }
        }
        let total_inv: f32 = m.inverse_variance.iter().sum();
        terms.push(GoalTerm {
            camera: m.camera.clone(),
            keypoint_indices: m.indices.clone().collect(),
            goal_px: m.goal_px.clone(),
            weights: m.inverse_variance.iter().map(|w| w / (total_inv * constrained as f32)).collect(),
        });
    }
    Ok(Goal { cost: GoalCost::new(total, terms)?, targets_xy })
}

/// Where the ray through pixel `px` of `camera` meets the plane `z = height_m`
/// (world frame), if it does in front of the camera.
pub fn ray_at_height(camera: &Camera, px: [f32; 2], height_m: f64) -> Option<[f64; 2]> {
    camera.pixel_on_plane_z(px[0] as f64, px[1] as f64, height_m).map(|p| [p.x, p.y])
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a panic is a failed test

    use super::*;

    /// Keypoints of a 12 × 6 cm object at two heights, turned 0.4 rad and
    /// moved (−6, +3) cm; their matches that motion plus a different error
    /// each.
    fn object() -> (Vec<[f32; 3]>, Vec<[f32; 2]>) {
        let points: Vec<[f32; 3]> = (0..12)
            .map(|k| {
                let (i, j) = (k % 4, k / 4);
                [-0.06 + 0.04 * i as f32, -0.03 + 0.03 * j as f32, if k % 2 == 0 { 0.02 } else { 0.04 }]
            })
            .collect();
        let (s, c) = 0.4f32.sin_cos();
        let moved = points
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let e = 0.004 * (k as f32 * 1.7).sin();
                [c * p[0] - s * p[1] - 0.06 + e, s * p[0] + c * p[1] + 0.03 - 0.5 * e]
            })
            .collect();
        (points, moved)
    }

    #[test]
    fn rigid_targets_lie_on_one_rigid_motion_and_the_goal_camera_sees_them_at_their_pixels() {
        let camera = reference_camera().unwrap();
        let (points, matched) = object();
        let mut targets: Vec<Option<[f32; 2]>> = matched.iter().map(|q| Some(*q)).collect();
        targets[5] = None; // a keypoint with no goal point keeps none
        let mut px = vec![[0.0f32; 2]; points.len()];
        let weights = vec![1.0f32; points.len()];
        rigid_targets(&camera, &points, &weights, &mut targets, &mut px);
        assert!(targets[5].is_none() && px[5] == [0.0, 0.0]);
        // Every pair of targets is as far apart as its keypoints: one rigid
        // motion, which the matches' errors alone would not give.
        let d = |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        let mut moved_any = false;
        for i in (0..points.len()).filter(|&i| i != 5) {
            let ti = targets[i].unwrap();
            moved_any |= d(ti, matched[i]) > 1e-4;
            for j in (0..points.len()).filter(|&j| j != 5) {
                let tj = targets[j].unwrap();
                let pd = d([points[i][0], points[i][1]], [points[j][0], points[j][1]]);
                assert!((d(ti, tj) - pd).abs() < 1e-5, "{i} {j}: {} against {pd}", d(ti, tj));
            }
            // Its pixel is where the goal camera sees the target at the keypoint's height.
            let back = ray_at_height(&camera, px[i], points[i][2] as f64).unwrap();
            assert!(d([back[0] as f32, back[1] as f32], ti) < 1e-5, "{i}");
            // And it is near the match: the fit's motion is the true one.
            assert!(d(ti, matched[i]) < 0.006, "{i}: {}", d(ti, matched[i]));
        }
        assert!(moved_any, "the matches were not all on a rigid motion, the targets must have moved");
        // Matches already on a rigid motion stay where they are.
        let mut exact: Vec<Option<[f32; 2]>> = targets.clone();
        let mut px2 = px.clone();
        rigid_targets(&camera, &points, &weights, &mut exact, &mut px2);
        for (a, b) in exact.iter().zip(&targets) {
            if let (Some(a), Some(b)) = (a, b) {
                assert!(d(*a, *b) < 1e-6);
            }
        }
    }
}
