//! Ray-cast rendering of the rapier collider set: z-depth, instance labels,
//! Lambertian RGB and the synthetic descriptor map.
//!
//! Pixel `(u, v)` casts the ray `x(t) = c + t·d` from the camera centre `c`
//! along the unit direction `d` of [`Camera::pixel_ray_in_world`] into the
//! broad-phase BVH of the collider set (parry's BVH ray traversal with each
//! leaf's exact shape ray cast; cylinders in closed form); rows are
//! rendered in parallel with rayon. At the first hit `t*` with unit normal
//! `n`:
//!
//! - z-depth `z = t* / s`, where `s = ‖K⁻¹(u, v, 1)ᵀ‖` (so `z` is the
//!   optical-axis depth, metres; 0 = no hit);
//! - label: the hit collider's instance id (0 = table, the robot its own id);
//! - colour `ρ · (a + (1 − a)·max(0, n·ℓ))` with the albedo `ρ` of the
//!   instance, ambient `a` and light direction `ℓ`;
//! - descriptor: the [synthetic descriptor](crate::descriptors) of the hit
//!   point's canonical normalised coordinates, average-pooled over the cells
//!   of an `h × w` patch grid (default 48 × 64, DINOv2's ViT-14 grid for a
//!   672 × 896 input) from `m × m` stratified samples per cell; a sample
//!   whose ray misses everything contributes zeros. The
//!   [error model](crate::descriptor_realism) (off by default) perturbs
//!   each sample's descriptor, widens the pooling window and adds noise
//!   per cell.

use d3fields_core::{Camera, DescriptorMap, InstanceMasks, View};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::parry::partitioning::Bvh;
use rapier3d::parry::shape::Cylinder;
use rapier3d::prelude::*;
use rayon::prelude::*;

use crate::convert::vector_from_glam;
use crate::descriptor_realism::{DescriptorRealism, SmoothField, gaussian, mirror_axis, mix_seed};
use crate::descriptors::{DescriptorCodebook, DescriptorParams};
use crate::error::{Result, SimError};

/// What a collider looks like to the renderer; a collider's user data is
/// the index of its material in the scene's material table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceMaterial {
    /// Instance label (0 = table/background).
    pub label: u16,
    /// Descriptor category code.
    pub descriptor_category: usize,
    /// Albedo, RGB in \[0, 1\].
    pub rgb: [f32; 3],
    /// Half extents that normalise body-frame points into canonical
    /// coordinates, metres.
    pub half_extents_m: Vector3<f32>,
}

/// Gaussian depth noise and dropout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthNoise {
    /// Standard deviation of the additive z-depth noise, metres (0 = none).
    pub sigma_m: f64,
    /// Probability that a valid pixel reads 0 (no reading).
    pub dropout_probability: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for DepthNoise {
    fn default() -> Self {
        Self { sigma_m: 0.0, dropout_probability: 0.0, seed: 0 }
    }
}

/// Rendering settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderParams {
    /// The synthetic descriptor.
    pub descriptor: DescriptorParams,
    /// Descriptor grid rows h.
    pub grid_rows: usize,
    /// Descriptor grid columns w.
    pub grid_cols: usize,
    /// Samples per cell axis m (m × m samples per cell).
    pub descriptor_samples_per_axis: usize,
    /// Depth noise (none by default).
    pub depth_noise: DepthNoise,
    /// Rays stop at this distance, metres.
    pub max_distance_m: f64,
    /// Direction towards the light, world frame (normalised internally).
    pub light_dir_in_world: Vector3<f64>,
    /// Ambient fraction `a`.
    pub ambient: f64,
    /// The descriptor error model (exact by default).
    pub descriptor_realism: DescriptorRealism,
}

impl Default for RenderParams {
    fn default() -> Self {
        Self {
            descriptor: DescriptorParams::default(),
            grid_rows: 48,
            grid_cols: 64,
            descriptor_samples_per_axis: 3,
            depth_noise: DepthNoise::default(),
            max_distance_m: 10.0,
            light_dir_in_world: Vector3::new(0.3, 0.2, 1.0),
            ambient: 0.3,
            descriptor_realism: DescriptorRealism::exact(),
        }
    }
}

/// The images one camera sees.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendering {
    /// Image width W, pixels.
    pub width: usize,
    /// Image height H, pixels.
    pub height: usize,
    /// `H × W` z-depth, metres (0 = no reading).
    pub depth_m: Vec<f32>,
    /// `H × W` instance labels (0 = table/background).
    pub labels: Vec<u16>,
    /// `H × W × 3` RGB in \[0, 1\].
    pub rgb: Vec<f32>,
    /// `h × w × C` synthetic descriptors, row-major, channels last.
    pub descriptors: Vec<f32>,
    /// Grid rows h.
    pub grid_rows: usize,
    /// Grid columns w.
    pub grid_cols: usize,
    /// Channels C.
    pub channels: usize,
}

impl Rendering {
    /// A core [`View`]: depth, the descriptor grid as a [`DescriptorMap`],
    /// the label image as [`InstanceMasks::labels`] with `num_instances`
    /// channels (background included; every label must be smaller), and the
    /// colour attached.
    pub fn to_view(&self, camera: &Camera, num_instances: usize) -> d3fields_core::Result<View> {
        let descriptors = DescriptorMap::new(self.grid_rows, self.grid_cols, self.channels, self.descriptors.clone())?;
        let masks = InstanceMasks::labels(self.labels.clone(), num_instances)?;
        View::new(camera.clone(), self.depth_m.clone(), descriptors, masks)?.with_color(self.rgb.clone())
    }
}

#[derive(Debug, Clone, Copy)]
struct Pixel {
    depth_m: f32,
    label: u16,
    rgb: [f32; 3],
    /// Material index + 1 (0 = miss).
    material: u32,
    canonical: Vector3<f32>,
}

const MISS: Pixel =
    Pixel { depth_m: 0.0, label: 0, rgb: [0.0; 3], material: 0, canonical: Vector3::new(0.0, 0.0, 0.0) };

/// What seeds the descriptor error model's draws besides
/// [`DescriptorRealism::seed`]: the scene and the frame (the camera's pose
/// is mixed in by the renderer).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RenderKey {
    /// The scene's seed (per-instance draws).
    pub scene_seed: u64,
    /// The frame, e.g. the scene's step count (per-view draws).
    pub frame: u64,
}

/// Renders `camera`'s view of `world`. Colliders whose user data is not a
/// valid index into `materials` render as label 0 in grey without
/// descriptor. Errors on a degenerate grid or out-of-range settings.
pub fn render_world(
    world: &PhysicsWorld,
    materials: &[SurfaceMaterial],
    codebook: &DescriptorCodebook,
    camera: &Camera,
    params: &RenderParams,
    key: RenderKey,
) -> Result<Rendering> {
    let k = camera.intrinsics();
    let (w, h) = (k.width, k.height);
    check_params(params, w, h)?;
    let grid = [params.grid_rows, params.grid_cols, codebook.channels()];
    d3fields_core::limits::buffer_len("channels", "the descriptor map", &grid, 4)?;
    let centre = camera.center_in_world();
    let origin = Vector::new(centre.x as f32, centre.y as f32, centre.z as f32);
    let light = params.light_dir_in_world.try_normalize(1e-12).unwrap_or(Vector3::z()).cast::<f32>();
    let ambient = params.ambient as f32;
    let max_toi = params.max_distance_m as f32;
    let noise = params.depth_noise;
    let dispatcher = world.narrow_phase.query_dispatcher();

    let mut pixels = vec![MISS; w * h];
    pixels.par_chunks_mut(w).enumerate().for_each(|(row, out)| {
        let bvh = world
            .broad_phase
            .as_query_pipeline(dispatcher, &world.bodies, &world.colliders, QueryFilter::default())
            .bvh;
        let mut rng = ChaCha8Rng::seed_from_u64(noise.seed ^ (row as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        for (col, px) in out.iter_mut().enumerate() {
            let (dir, scale) = camera.pixel_ray_in_world(col as f64, row as f64);
            let ray = Ray::new(origin, Vector::new(dir.x as f32, dir.y as f32, dir.z as f32));
            let Some((handle, toi, normal)) = cast(world, bvh, &ray, max_toi) else {
                continue;
            };
            let mut depth = toi as f64 / scale;
            if noise.sigma_m > 0.0 {
                depth += noise.sigma_m * gaussian(&mut rng);
            }
            if noise.dropout_probability > 0.0 && rng.random::<f64>() < noise.dropout_probability {
                depth = 0.0;
            }
            *px = shade(world, materials, handle, &ray, toi, normal, depth as f32, light, ambient);
        }
    });

    let mut depth_m = Vec::with_capacity(w * h);
    let mut labels = Vec::with_capacity(w * h);
    let mut rgb = Vec::with_capacity(w * h * 3);
    for px in &pixels {
        depth_m.push(px.depth_m);
        labels.push(px.label);
        rgb.extend_from_slice(&px.rgb);
    }
    let descriptors = if params.descriptor_realism.is_exact() {
        pool_descriptors(&pixels, materials, codebook, w, h, params)
    } else {
        pool_realistic_descriptors(&pixels, materials, codebook, camera, w, h, params, key)
    };
    Ok(Rendering {
        width: w,
        height: h,
        depth_m,
        labels,
        rgb,
        descriptors,
        grid_rows: params.grid_rows,
        grid_cols: params.grid_cols,
        channels: codebook.channels(),
    })
}

fn check_params(params: &RenderParams, w: usize, h: usize) -> Result<()> {
    if params.grid_rows == 0 || params.grid_cols == 0 || params.grid_rows > h || params.grid_cols > w {
        return Err(SimError::InvalidArgument {
            argument: "RenderParams::grid_rows/grid_cols",
            reason: format!(
                "grid {}×{} must be non-empty and at most the image {h}×{w}",
                params.grid_rows, params.grid_cols
            ),
        });
    }
    if params.descriptor_samples_per_axis == 0 {
        return Err(SimError::InvalidArgument {
            argument: "RenderParams::descriptor_samples_per_axis",
            reason: "must be ≥ 1".into(),
        });
    }
    let noise = &params.depth_noise;
    if !(noise.sigma_m.is_finite() && noise.sigma_m >= 0.0) {
        return Err(SimError::InvalidArgument {
            argument: "RenderParams::depth_noise.sigma_m",
            reason: format!("must be finite and ≥ 0, got {}", noise.sigma_m),
        });
    }
    if !(0.0..=1.0).contains(&noise.dropout_probability) {
        return Err(SimError::InvalidArgument {
            argument: "RenderParams::depth_noise.dropout_probability",
            reason: format!("must be in [0, 1], got {}", noise.dropout_probability),
        });
    }
    if !(params.max_distance_m.is_finite() && params.max_distance_m > 0.0) {
        return Err(SimError::InvalidArgument {
            argument: "RenderParams::max_distance_m",
            reason: "must be positive".into(),
        });
    }
    if !(0.0..=1.0).contains(&params.ambient) {
        return Err(SimError::InvalidArgument {
            argument: "RenderParams::ambient",
            reason: "must be in [0, 1]".into(),
        });
    }
    params.descriptor_realism.validate()
}

/// The first hit of `ray` in the broad-phase BVH: `(collider, t, normal)`.
/// Cylinders are intersected in closed form ([`cylinder_hit`]) instead of
/// parry's iterative (GJK) ray cast, which is slower and can stop a few
/// millimetres off the surface or report grazing rays that miss.
fn cast(world: &PhysicsWorld, bvh: &Bvh, ray: &Ray, max_toi: f32) -> Option<(ColliderHandle, f32, Vector)> {
    let check = |id: u32, best: f32| -> Option<f32> {
        let (collider, _) = world.colliders.get_unknown_gen(id)?;
        match collider.shape().as_cylinder() {
            Some(cylinder) => cylinder_hit(collider.position(), cylinder, ray).map(|(t, _)| t).filter(|&t| t <= best),
            None => collider.shape().cast_ray(collider.position(), ray, best, true),
        }
    };
    let (id, toi) = bvh.cast_ray(ray, max_toi, check)?;
    let (collider, handle) = world.colliders.get_unknown_gen(id)?;
    let normal = match collider.shape().as_cylinder() {
        Some(cylinder) => cylinder_hit(collider.position(), cylinder, ray).map(|(_, n)| n),
        None => {
            collider.shape().cast_ray_and_get_normal(collider.position(), ray, toi + 1e-4, true).map(|hit| hit.normal)
        }
    };
    Some((handle, toi, normal.unwrap_or(-ray.dir)))
}

/// In the cylinder's frame (axis y, half height `h`, radius `r`) the ray
/// `o + t·d` meets the side where `(o_x + t d_x)² + (o_z + t d_z)² = r²`
/// with `|o_y + t d_y| ≤ h`, and a cap where `o_y + t d_y = ±h` with
/// `(o_x + t d_x)² + (o_z + t d_z)² ≤ r²`; the smallest `t ≥ 0` wins (a ray
/// starting inside hits at `t = 0`). Returns `t` and the world normal.
fn cylinder_hit(pose: &Pose, cylinder: &Cylinder, ray: &Ray) -> Option<(f32, Vector)> {
    let o = pose.inverse_transform_point(ray.origin).as_dvec3();
    let d = pose.inverse_transform_vector(ray.dir).as_dvec3();
    let (h, r) = (cylinder.half_height as f64, cylinder.radius as f64);
    if o.y.abs() <= h && o.x * o.x + o.z * o.z <= r * r {
        return Some((0.0, -ray.dir));
    }
    let mut best: Option<(f64, [f64; 3])> = None;
    let mut consider = |t: f64, n: [f64; 3]| {
        if t >= 0.0 && best.is_none_or(|(b, _)| t < b) {
            best = Some((t, n));
        }
    };
    let a = d.x * d.x + d.z * d.z;
    if a > 1e-18 {
        let b = o.x * d.x + o.z * d.z;
        let c = o.x * o.x + o.z * o.z - r * r;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / a;
            let y = o.y + t * d.y;
            if y.abs() <= h {
                consider(t, [(o.x + t * d.x) / r, 0.0, (o.z + t * d.z) / r]);
            }
        }
    }
    if d.y.abs() > 1e-18 {
        for cap in [-h, h] {
            let t = (cap - o.y) / d.y;
            let (x, z) = (o.x + t * d.x, o.z + t * d.z);
            if x * x + z * z <= r * r {
                consider(t, [0.0, cap.signum(), 0.0]);
            }
        }
    }
    best.map(|(t, n)| (t as f32, pose.transform_vector(Vector::new(n[0] as f32, n[1] as f32, n[2] as f32))))
}

#[allow(clippy::too_many_arguments)]
fn shade(
    world: &PhysicsWorld,
    materials: &[SurfaceMaterial],
    handle: ColliderHandle,
    ray: &Ray,
    toi: f32,
    normal: Vector,
    depth_m: f32,
    light: Vector3<f32>,
    ambient: f32,
) -> Pixel {
    let Some(collider) = world.colliders.get(handle) else {
        return MISS;
    };
    let index = usize::try_from(collider.user_data).ok();
    let material = index.and_then(|i| materials.get(i));
    let normal = vector_from_glam(normal).cast::<f32>();
    let lambert = normal.dot(&light).max(0.0);
    let intensity = ambient + (1.0 - ambient) * lambert;
    let Some((i, material)) = index.zip(material) else {
        return Pixel { depth_m, label: 0, rgb: [0.5 * intensity; 3], material: 0, canonical: Vector3::zeros() };
    };
    let point = ray.point_at(toi);
    let body_pose = collider.parent().and_then(|b| world.bodies.get(b)).map_or(*collider.position(), |b| *b.position());
    let local = body_pose.inverse_transform_point(point);
    let canonical =
        Vector3::new(local.x, local.y, local.z).component_div(&material.half_extents_m.map(|v| v.max(1e-6)));
    Pixel {
        depth_m,
        label: material.label,
        rgb: material.rgb.map(|c| (c * intensity).clamp(0.0, 1.0)),
        material: i as u32 + 1,
        canonical,
    }
}

fn pool_descriptors(
    pixels: &[Pixel],
    materials: &[SurfaceMaterial],
    codebook: &DescriptorCodebook,
    w: usize,
    h: usize,
    params: &RenderParams,
) -> Vec<f32> {
    let (rows, cols, c) = (params.grid_rows, params.grid_cols, codebook.channels());
    let m = params.descriptor_samples_per_axis;
    let mut out = vec![0.0f32; rows * cols * c];
    out.par_chunks_mut(cols * c).enumerate().for_each(|(i, row_out)| {
        for (j, cell) in row_out.chunks_mut(c).enumerate() {
            let weight = 1.0 / (m * m) as f32;
            for a in 0..m {
                for b in 0..m {
                    // Stratified sample (a, b) of the cell's pixel footprint.
                    let y = ((i as f64 + (a as f64 + 0.5) / m as f64) * h as f64 / rows as f64).floor() as usize;
                    let x = ((j as f64 + (b as f64 + 0.5) / m as f64) * w as f64 / cols as f64).floor() as usize;
                    let px = &pixels[y.min(h - 1) * w + x.min(w - 1)];
                    if px.material == 0 {
                        continue;
                    }
                    if let Some(mat) = materials.get(px.material as usize - 1) {
                        codebook.accumulate(mat.descriptor_category, px.canonical, weight, cell);
                    }
                }
            }
        }
    });
    out
}

/// The error model's draws for one material in one view.
struct MaterialModel {
    category: usize,
    warp: Option<SmoothField>,
    view: Option<SmoothField>,
    mirror: Option<usize>,
}

impl MaterialModel {
    fn warped(&self, u: Vector3<f32>, amplitude: f32) -> Vector3<f32> {
        let mut out = u;
        if let Some(warp) = &self.warp {
            warp.add_to(&u, amplitude, out.as_mut_slice());
        }
        out
    }
}

/// A seed word for the camera's pose and intrinsics.
fn camera_seed(camera: &Camera) -> u64 {
    let k = camera.intrinsics();
    let words: Vec<u64> = camera
        .world_to_camera()
        .iter()
        .chain([k.fx, k.fy, k.cx, k.cy].iter())
        .map(|v| v.to_bits())
        .chain([k.width as u64, k.height as u64])
        .collect();
    mix_seed(&words)
}

/// [`pool_descriptors`] under the [error model](crate::descriptor_realism):
/// each sample's descriptor is warped, mixed with its mirror point's and
/// perturbed by the view's field; the window is `p` cells wide with
/// `⌈m·p⌉²` samples (outside the image: misses); then channel noise.
#[allow(clippy::too_many_arguments)]
fn pool_realistic_descriptors(
    pixels: &[Pixel],
    materials: &[SurfaceMaterial],
    codebook: &DescriptorCodebook,
    camera: &Camera,
    w: usize,
    h: usize,
    params: &RenderParams,
    key: RenderKey,
) -> Vec<f32> {
    let r = &params.descriptor_realism;
    let (rows, cols, c) = (params.grid_rows, params.grid_cols, codebook.channels());
    let view_seed = mix_seed(&[r.seed, key.scene_seed, key.frame, camera_seed(camera)]);
    let models: Vec<MaterialModel> = materials
        .iter()
        .map(|mat| {
            let instance_seed = mix_seed(&[r.seed, key.scene_seed, u64::from(mat.label), 1]);
            MaterialModel {
                category: mat.descriptor_category,
                warp: (r.instance_deviation > 0.0).then(|| SmoothField::new(instance_seed, 3, true)),
                view: (r.view_noise > 0.0)
                    .then(|| SmoothField::new(mix_seed(&[view_seed, u64::from(mat.label), 2]), c, false)),
                mirror: if r.symmetry_mix > 0.0 { mirror_axis(mat.descriptor_category) } else { None },
            }
        })
        .collect();
    let a = r.instance_deviation as f32;
    let s = r.symmetry_mix as f32;
    let view_gain = (r.view_noise * std::f64::consts::SQRT_2) as f32;
    let channel_sigma = r.channel_noise * std::f64::consts::SQRT_2 / (c as f64).sqrt();
    let footprint = r.patch_footprint_cells;
    let m = (params.descriptor_samples_per_axis as f64 * footprint).ceil().max(1.0) as usize;
    let weight = 1.0 / (m * m) as f32;
    let (cell_h, cell_w) = (h as f64 / rows as f64, w as f64 / cols as f64);
    let mut out = vec![0.0f32; rows * cols * c];
    out.par_chunks_mut(cols * c).enumerate().for_each(|(i, row_out)| {
        let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(&[view_seed, i as u64, 3]));
        for (j, cell) in row_out.chunks_mut(c).enumerate() {
            let mut hits = 0usize;
            for sa in 0..m {
                for sb in 0..m {
                    // Stratified sample (sa, sb) of a window `footprint` cells wide
                    // around the cell's centre.
                    let fy = i as f64 + 0.5 + ((sa as f64 + 0.5) / m as f64 - 0.5) * footprint;
                    let fx = j as f64 + 0.5 + ((sb as f64 + 0.5) / m as f64 - 0.5) * footprint;
                    let (y, x) = ((fy * cell_h).floor(), (fx * cell_w).floor());
                    if y < 0.0 || x < 0.0 || y >= h as f64 || x >= w as f64 {
                        continue;
                    }
                    let px = &pixels[y as usize * w + x as usize];
                    let Some(model) = (px.material as usize).checked_sub(1).and_then(|k| models.get(k)) else {
                        continue;
                    };
                    hits += 1;
                    let u = model.warped(px.canonical, a);
                    match model.mirror {
                        Some(axis) => {
                            let mut mirrored = px.canonical;
                            mirrored[axis] = -mirrored[axis];
                            codebook.accumulate(model.category, u, (1.0 - s) * weight, cell);
                            codebook.accumulate(model.category, model.warped(mirrored, a), s * weight, cell);
                        }
                        None => codebook.accumulate(model.category, u, weight, cell),
                    }
                    if let Some(view) = &model.view {
                        view.add_to(&u, view_gain * weight, cell);
                    }
                }
            }
            if hits > 0 && channel_sigma > 0.0 {
                for v in cell.iter_mut() {
                    *v += (channel_sigma * gaussian(&mut rng)) as f32;
                }
            }
        }
    });
    out
}
