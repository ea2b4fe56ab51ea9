//! Cross-instance correspondence accuracy of descriptor maps, following
//! SPair-71k's protocol, on the simulator's renders.
//!
//! A **pair** is two *different* instances of one category (two scenes of
//! different seeds, so scale, aspect, colour, pose and the error model's
//! instance draws all differ), each seen by its own random camera: azimuth
//! uniform, elevation in [`PckProtocol::elevation_rad`], looking at the
//! object from the distance at which its bounding sphere spans a fraction
//! in [`PckProtocol::framing`] of the image height (SPair's images are
//! object-centred).
//!
//! - **Source points** are the source view's *foreground cells*: cells
//!   whose centre pixel shows the object. A cell's true canonical
//!   coordinates `u = (T⁻¹ x) ⊘ h` come from back-projecting that pixel's
//!   depth (`x`) into the object frame (`T`, half extents `h`).
//! - **Its true match** is `x' = T' (u ⊙ h')` on the target instance,
//!   projected into the target view. A point counts only when it is
//!   visible there (SPair only scores keypoints visible in both images):
//!   inside the image, on the object's mask, and within
//!   `max(5 mm, 3 % of the object's longest side)` of the depth.
//! - **The prediction** is the centre of the target's foreground cell whose
//!   descriptor has the largest cosine similarity with the source cell's.
//! - It is **correct at α** when it lies within `α · max(w, h)` pixels of
//!   the true match, `w × h` the target mask's bounding box (PCK@α_bbox).
//!
//! PCK is pooled over the points of a category; the overall figure is the
//! mean over categories. [`render_pair`] and [`score_pair`] are separate so
//! that descriptors from a real model, on its own grid (a DINOv2 patch grid),
//! can be scored on the same renders ([`measure_pck_with`]).

use d3fields_core::{Camera, DescriptorMap};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::camera_rig::centred_intrinsics;
use crate::descriptor_realism::mix_seed;
use crate::error::{Result, SimError};
use crate::objects::Category;
use crate::render::{RenderParams, Rendering};
use crate::scene::{ObjectSpec, PhysicsParams, Scene, SceneSpec};

/// The PCK thresholds α, fractions of the bounding box's longer side.
pub const PCK_THRESHOLDS: [f64; 3] = [0.05, 0.1, 0.15];

/// How the pairs are drawn and rendered.
#[derive(Debug, Clone, PartialEq)]
pub struct PckProtocol {
    /// Categories measured (debris has no single-body instances).
    pub categories: Vec<Category>,
    /// Pairs per category.
    pub pairs_per_category: usize,
    /// Image height, pixels.
    pub image_height: usize,
    /// Image width, pixels.
    pub image_width: usize,
    /// Focal length, pixels.
    pub focal_px: f64,
    /// Fraction of the image height the object's bounding sphere spans, range.
    pub framing: [f64; 2],
    /// Camera elevation above the object's centre, radians, range.
    pub elevation_rad: [f64; 2],
    /// Seed of the pairs (scene seeds, cameras).
    pub seed: u64,
}

impl Default for PckProtocol {
    /// Four categories, 16 pairs each, 144 × 192 images with the default
    /// corner cameras' field of view. With the default 48 × 64 grid a cell
    /// is 3 × 3 pixels, so the 3 × 3 samples per cell are the same sample
    /// pattern as a 480 × 640 render's (10 px cells), at a tenth of the rays.
    fn default() -> Self {
        Self {
            categories: vec![Category::Box, Category::TBlock, Category::Mug, Category::Shoe],
            pairs_per_category: 16,
            image_height: 144,
            image_width: 192,
            focal_px: 180.0,
            framing: [0.45, 0.75],
            elevation_rad: [0.35, 1.05],
            seed: 71,
        }
    }
}

/// One rendered view of a pair.
#[derive(Debug, Clone, PartialEq)]
pub struct PairView {
    /// The camera.
    pub camera: Camera,
    /// What it saw (the descriptors are the renderer's).
    pub rendering: Rendering,
    /// The object's instance id (its label).
    pub instance_id: u16,
    /// The object's pose, world frame.
    pub object_pose_in_world: Isometry3<f64>,
    /// The object's half extents, metres.
    pub half_extents_m: Vector3<f64>,
}

/// Two different instances of one category, each in its own view.
#[derive(Debug, Clone, PartialEq)]
pub struct PckPair {
    /// The category.
    pub category: Category,
    /// The source view.
    pub source: PairView,
    /// The target view.
    pub target: PairView,
}

/// Scored points of one or more pairs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PckCounts {
    /// Source points whose true match is visible in the target.
    pub points: usize,
    /// Of those, correct at each of [`PCK_THRESHOLDS`].
    pub correct: [usize; 3],
}

impl PckCounts {
    /// PCK at each threshold, percent (0 without points).
    pub fn pck_percent(&self) -> [f64; 3] {
        self.correct.map(|k| if self.points == 0 { 0.0 } else { 100.0 * k as f64 / self.points as f64 })
    }

    fn add(&mut self, other: &PckCounts) {
        self.points += other.points;
        for (a, b) in self.correct.iter_mut().zip(other.correct) {
            *a += b;
        }
    }
}

/// The PCK of one category.
#[derive(Debug, Clone, PartialEq)]
pub struct CategoryPck {
    /// The category.
    pub category: Category,
    /// Pairs measured.
    pub pairs: usize,
    /// Pooled counts.
    pub counts: PckCounts,
    /// PCK@0.1 of each pair, percent (its spread gives the sampling error).
    pub pair_pck01_percent: Vec<f64>,
}

/// PCK per category.
#[derive(Debug, Clone, PartialEq)]
pub struct PckReport {
    /// One entry per protocol category, in order.
    pub categories: Vec<CategoryPck>,
}

impl PckReport {
    /// Mean over categories of the PCK at each threshold, percent.
    pub fn mean_pck_percent(&self) -> [f64; 3] {
        let n = self.categories.len().max(1) as f64;
        let mut mean = [0.0; 3];
        for c in &self.categories {
            for (m, p) in mean.iter_mut().zip(c.counts.pck_percent()) {
                *m += p / n;
            }
        }
        mean
    }
}

fn check_protocol(protocol: &PckProtocol) -> Result<()> {
    let bad = |argument: &'static str, reason: String| Err(SimError::InvalidArgument { argument, reason });
    if protocol.categories.contains(&Category::Debris) {
        return bad("PckProtocol::categories", "debris has no single-body instances".into());
    }
    if protocol.pairs_per_category == 0 || protocol.pairs_per_category > 10_000 {
        return bad("PckProtocol::pairs_per_category", format!("{} is not in 1..=10000", protocol.pairs_per_category));
    }
    let [f0, f1] = protocol.framing;
    if !(f0.is_finite() && f1.is_finite() && 0.05 <= f0 && f0 <= f1 && f1 <= 1.0) {
        return bad("PckProtocol::framing", format!("{:?} must be 0.05 ≤ lo ≤ hi ≤ 1", protocol.framing));
    }
    let [e0, e1] = protocol.elevation_rad;
    if !(e0.is_finite() && e1.is_finite() && 0.05 <= e0 && e0 <= e1 && e1 <= 1.5) {
        return bad("PckProtocol::elevation_rad", format!("{:?} must be 0.05 ≤ lo ≤ hi ≤ 1.5", protocol.elevation_rad));
    }
    if !(protocol.focal_px.is_finite() && protocol.focal_px > 0.0) {
        return bad("PckProtocol::focal_px", format!("{} must be positive", protocol.focal_px));
    }
    Ok(())
}

/// One view of a fresh instance of `category`: a scene of seed
/// `scene_seed` and a camera drawn from `rng`.
fn render_view(
    protocol: &PckProtocol,
    category: Category,
    scene_seed: u64,
    rng: &mut ChaCha8Rng,
    params: &RenderParams,
) -> Result<PairView> {
    // Objects spawn resting on the table; one step lets the colliders settle
    // into place (the pose is read back, so physics is not needed).
    let spec = SceneSpec {
        physics: PhysicsParams { settle_steps: 1, ..PhysicsParams::default() },
        ..SceneSpec::with_objects(scene_seed, vec![ObjectSpec::new(category)])
    };
    let scene = Scene::new(&spec)?;
    let object = scene.objects().first().ok_or(SimError::UnknownInstance(1))?;
    let instance_id = object.instance_id;
    let half_extents_m = object.bodies.first().map(|b| b.geometry.half_extents_m).unwrap_or_default();
    let pose = scene.pose_in_world(instance_id)?;
    let radius = half_extents_m.norm();
    let framing = rng.random_range(protocol.framing[0]..=protocol.framing[1]);
    let distance = 2.0 * radius * protocol.focal_px / (framing * protocol.image_height as f64);
    let azimuth = rng.random_range(0.0..std::f64::consts::TAU);
    let elevation = rng.random_range(protocol.elevation_rad[0]..=protocol.elevation_rad[1]);
    let centre = Point3::from(pose.translation.vector);
    let eye = centre
        + distance * Vector3::new(elevation.cos() * azimuth.cos(), elevation.cos() * azimuth.sin(), elevation.sin());
    let intrinsics = centred_intrinsics(protocol.focal_px, protocol.image_width, protocol.image_height)?;
    let camera = Camera::look_at(intrinsics, eye, centre, Vector3::z())?;
    let rendering = scene.render(&camera, params)?;
    Ok(PairView { camera, rendering, instance_id, object_pose_in_world: pose, half_extents_m })
}

/// Renders pair `index` of `category` with `params` (its descriptor error
/// model included). Deterministic in the protocol's seed.
pub fn render_pair(protocol: &PckProtocol, category: Category, index: usize, params: &RenderParams) -> Result<PckPair> {
    check_protocol(protocol)?;
    let base = mix_seed(&[protocol.seed, category.code() as u64, index as u64]);
    let mut rng = ChaCha8Rng::seed_from_u64(base);
    let source = render_view(protocol, category, mix_seed(&[base, 1]), &mut rng, params)?;
    let target = render_view(protocol, category, mix_seed(&[base, 2]), &mut rng, params)?;
    Ok(PckPair { category, source, target })
}

/// A descriptor map's cells on an image of `width × height` pixels: the
/// centre pixel `(x, y)` of cell `(i, j)` of a `rows × cols` grid that tiles
/// it.
fn cell_pixel(rows: usize, cols: usize, width: usize, height: usize, i: usize, j: usize) -> (usize, usize) {
    let y = (((i as f64 + 0.5) * height as f64 / rows as f64).floor() as usize).min(height - 1);
    let x = (((j as f64 + 0.5) * width as f64 / cols as f64).floor() as usize).min(width - 1);
    (x, y)
}

/// The foreground cells of a view on a `rows × cols` grid: `(cell index,
/// centre pixel x, y)`.
fn foreground_cells(view: &PairView, rows: usize, cols: usize) -> Vec<(usize, usize, usize)> {
    let r = &view.rendering;
    let mut cells = Vec::new();
    for i in 0..rows {
        for j in 0..cols {
            let (x, y) = cell_pixel(rows, cols, r.width, r.height, i, j);
            if r.labels[y * r.width + x] == view.instance_id && r.depth_m[y * r.width + x] > 0.0 {
                cells.push((i * cols + j, x, y));
            }
        }
    }
    cells
}

/// The cell's descriptor, normalised (`None` for a zero vector).
fn unit_descriptor(descriptors: &[f32], channels: usize, cell: usize) -> Option<Vec<f32>> {
    let d = descriptors.get(cell * channels..(cell + 1) * channels)?;
    let norm = d.iter().map(|v| v * v).sum::<f32>().sqrt();
    (norm > 1e-12).then(|| d.iter().map(|v| v / norm).collect())
}

/// The renderer's own descriptors of a view, as a map on its grid.
pub fn rendered_descriptors(view: &PairView) -> Result<DescriptorMap> {
    let r = &view.rendering;
    Ok(DescriptorMap::new(r.grid_rows, r.grid_cols, r.channels, r.descriptors.clone())?)
}

/// Scores one pair with descriptor maps `source` and `target`, e.g. the
/// renderer's own ([`rendered_descriptors`]) or a real model's. Each map
/// tiles its view's image on its own grid (at most one cell per pixel);
/// both have the same channels. A point's prediction is the centre of the
/// target cell whose descriptor is nearest in cosine. Errors if the grids
/// are larger than the images or the channels differ.
pub fn score_pair(pair: &PckPair, source: &DescriptorMap, target: &DescriptorMap) -> Result<PckCounts> {
    for (argument, view, d) in
        [("source descriptors", &pair.source, source), ("target descriptors", &pair.target, target)]
    {
        let r = &view.rendering;
        if d.rows() > r.height || d.cols() > r.width {
            return Err(SimError::InvalidArgument {
                argument,
                reason: format!(
                    "a {} × {} grid is finer than the {} × {} image",
                    d.rows(),
                    d.cols(),
                    r.height,
                    r.width
                ),
            });
        }
    }
    if source.channels() != target.channels() {
        return Err(SimError::InvalidArgument {
            argument: "target descriptors",
            reason: format!("have {} channels, the source's {}", target.channels(), source.channels()),
        });
    }
    let channels = source.channels();
    let (source_values, target_values) = (source.values_f32(), target.values_f32());
    let (src, tgt) = (&pair.source, &pair.target);
    let targets: Vec<(usize, usize, Vec<f32>)> = foreground_cells(tgt, target.rows(), target.cols())
        .into_iter()
        .filter_map(|(cell, x, y)| unit_descriptor(&target_values, channels, cell).map(|d| (x, y, d)))
        .collect();
    let mut counts = PckCounts::default();
    let Some(bbox_px) = mask_bbox_side_px(tgt) else {
        return Ok(counts);
    };
    let (tr, sr) = (&tgt.rendering, &src.rendering);
    let depth_tol = (0.03 * 2.0 * tgt.half_extents_m.max()).max(0.005);
    let cell_centre = |x: usize, y: usize| {
        // The centre of the target cell whose centre pixel is (x, y), pixel coordinates.
        let (cw, ch) = (tr.width as f64 / target.cols() as f64, tr.height as f64 / target.rows() as f64);
        let (j, i) = ((x as f64 / cw).floor(), (y as f64 / ch).floor());
        ((j + 0.5) * cw - 0.5, (i + 0.5) * ch - 0.5)
    };
    for (cell, x, y) in foreground_cells(src, source.rows(), source.cols()) {
        let Some(query) = unit_descriptor(&source_values, channels, cell) else { continue };
        let z = f64::from(sr.depth_m[y * sr.width + x]);
        let (dir, scale) = src.camera.pixel_ray_in_world(x as f64, y as f64);
        let point = src.camera.center_in_world() + dir * (z * scale);
        let u = (src.object_pose_in_world.inverse() * point).coords.component_div(&src.half_extents_m);
        let truth = tgt.object_pose_in_world * Point3::from(u.component_mul(&tgt.half_extents_m));
        let (tx, ty, tz) = tgt.camera.project(truth);
        let (px, py) = (tx.round(), ty.round());
        if tz <= 0.0 || px < 0.0 || py < 0.0 || px >= tr.width as f64 || py >= tr.height as f64 {
            continue;
        }
        let k = py as usize * tr.width + px as usize;
        if tr.labels[k] != tgt.instance_id || (f64::from(tr.depth_m[k]) - tz).abs() > depth_tol {
            continue;
        }
        let best = targets
            .iter()
            .map(|(bx, by, d)| (*bx, *by, d.iter().zip(&query).map(|(a, b)| a * b).sum::<f32>()))
            .max_by(|a, b| a.2.total_cmp(&b.2));
        let Some((bx, by, _)) = best else { continue };
        let (cx, cy) = cell_centre(bx, by);
        let error_px = (cx - tx).hypot(cy - ty);
        counts.points += 1;
        for (correct, alpha) in counts.correct.iter_mut().zip(PCK_THRESHOLDS) {
            if error_px <= alpha * bbox_px {
                *correct += 1;
            }
        }
    }
    Ok(counts)
}

/// The longer side of the bounding box of a view's object mask, pixels.
fn mask_bbox_side_px(view: &PairView) -> Option<f64> {
    let r = &view.rendering;
    let (mut lo, mut hi) = ([usize::MAX; 2], [0usize; 2]);
    for (k, _) in r.labels.iter().enumerate().filter(|(_, l)| **l == view.instance_id) {
        let (x, y) = (k % r.width, k / r.width);
        lo = [lo[0].min(x), lo[1].min(y)];
        hi = [hi[0].max(x), hi[1].max(y)];
    }
    (lo[0] <= hi[0]).then(|| ((hi[0] - lo[0] + 1).max(hi[1] - lo[1] + 1)) as f64)
}

/// PCK per category of the renderer's descriptors under `params` (its
/// [`RenderParams::descriptor_realism`] included), over the protocol's pairs.
///
/// ```no_run
/// use sim_rapier::{PckProtocol, RenderParams, measure_pck};
/// let report = measure_pck(&PckProtocol::default(), &RenderParams::default()).unwrap();
/// println!("PCK@0.1 {:.1} %", report.mean_pck_percent()[1]);
/// ```
pub fn measure_pck(protocol: &PckProtocol, params: &RenderParams) -> Result<PckReport> {
    measure_pck_with(protocol, params, rendered_descriptors)
}

/// PCK per category of the descriptors `describe` gives each view of the
/// protocol's pairs (rendered with `params`): a real model's, from the
/// view's colour image, on the model's own grid.
pub fn measure_pck_with(
    protocol: &PckProtocol,
    params: &RenderParams,
    mut describe: impl FnMut(&PairView) -> Result<DescriptorMap>,
) -> Result<PckReport> {
    check_protocol(protocol)?;
    let mut categories = Vec::with_capacity(protocol.categories.len());
    for &category in &protocol.categories {
        let mut counts = PckCounts::default();
        let mut pair_pck01_percent = Vec::with_capacity(protocol.pairs_per_category);
        for index in 0..protocol.pairs_per_category {
            let pair = render_pair(protocol, category, index, params)?;
            let pair_counts = score_pair(&pair, &describe(&pair.source)?, &describe(&pair.target)?)?;
            if pair_counts.points > 0 {
                pair_pck01_percent.push(pair_counts.pck_percent()[1]);
            }
            counts.add(&pair_counts);
        }
        categories.push(CategoryPck { category, pairs: protocol.pairs_per_category, counts, pair_pck01_percent });
    }
    Ok(PckReport { categories })
}
