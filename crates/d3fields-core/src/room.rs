//! A room-scale synthetic RGB-D scene: walls, floor, ceiling, a table with
//! objects on it, objects on the floor and a cabinet, seen by five
//! PrimeSense-like cameras, with a seeded sensor noise model.
//!
//! It is built on [`Tabletop`] (no table plane: `table_z = NaN`), so it
//! renders with the same exact ray caster, and labels are box index + 1
//! (spheres after the boxes, 0 = nothing hit). The interior is
//!
//! ```text
//! x ∈ [−Lx/2, Lx/2],  y ∈ [−Ly/2, Ly/2],  z ∈ [0, Lz]     (floor top at z = 0)
//! ```
//!
//! enclosed by 0.1 m thick axis-aligned boxes (floor, ceiling, four walls).
//! The table (a 1.2 × 0.8 × 0.04 m top at 0.71–0.75 m on four 5 × 5 cm legs)
//! stands at the centre; two boxes and a sphere lie on it; a crate and a box
//! stand on the floor; a 0.45 × 1.0 × 1.8 m cabinet stands against the +x
//! wall.
//!
//! Depth noise ([`DepthNoise`]) follows the usual structured-light model:
//! Gaussian with `σ(z) = σ₀ + σ₂·z²`, then dropout, then quantisation.

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::camera::{Camera, Intrinsics};
use crate::error::{Error, Result};
use crate::synthetic::{AxisBox, RenderSpec, Sphere, Tabletop};
use crate::view::View;

/// Thickness of the walls, floor and ceiling, metres.
pub const WALL_M: f64 = 0.1;

/// The smallest interior [`RoomParams::size_m`] the furniture and the camera
/// poses fit in, metres.
pub const MIN_SIZE_M: [f64; 3] = [3.0, 3.0, 2.2];

/// Height of the table top's upper face, metres.
pub const TABLE_TOP_Z_M: f64 = 0.75;

/// The room's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoomParams {
    /// Interior size `[Lx, Ly, Lz]`, metres (at least [`MIN_SIZE_M`]).
    pub size_m: [f64; 3],
    /// Descriptor channels C of the rendered views (≥ 1).
    pub channels: usize,
    /// Seed of the synthetic descriptor function.
    pub seed: u64,
}

impl Default for RoomParams {
    /// A 4.4 × 4.2 × 2.6 m room, 16 descriptor channels, seed 0.
    fn default() -> Self {
        Self { size_m: [4.4, 4.2, 2.6], channels: 16, seed: 0 }
    }
}

impl RoomParams {
    /// A long room, 4 × 10.5 × 2.6 m: [`Room::far_camera`] sees its far wall
    /// at about 10.3 m.
    ///
    /// ```
    /// use d3fields_core::room::RoomParams;
    /// assert_eq!(RoomParams::long().size_m, [4.0, 10.5, 2.6]);
    /// ```
    pub fn long() -> Self {
        Self { size_m: [4.0, 10.5, 2.6], ..Self::default() }
    }
}

/// A depth sensor's noise model, applied to an exact z-depth `z > 0` pixel by
/// pixel, in this order:
///
/// ```text
/// z₁ = z + σ(z)·n,   n ~ N(0, 1),   σ(z) = sigma_0_m + sigma_per_m2 · z²
/// z₂ = 0 with probability `dropout`, else z₁ (and 0 if z₁ ≤ 0)
/// z₃ = quantum_m · round(z₂ / quantum_m)   (unchanged when quantum_m = 0)
/// ```
///
/// Pixels without a reading (0) stay 0. The normal deviates come from a
/// Box–Muller transform of seeded ChaCha8 uniforms; every pixel draws the same
/// number of uniforms, so a pixel's noise depends only on the seed and its
/// index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthNoise {
    /// Constant part σ₀ of the standard deviation, metres.
    pub sigma_0_m: f64,
    /// Quadratic part σ₂ of the standard deviation, metres per metre².
    pub sigma_per_m2: f64,
    /// Fraction of readings set to 0 (no reading), in \[0, 1\].
    pub dropout: f64,
    /// Quantisation step of the readings, metres (0.001 = a 16-bit
    /// millimetre PNG; 0 = none).
    pub quantum_m: f64,
}

impl Default for DepthNoise {
    /// A structured-light sensor (PrimeSense / Kinect v1 class, optimistic):
    /// `σ(z) = 0.5 mm + 0.5 mm/m² · z²` (1 mm at 1 m, 2.5 mm at 2 m, 8.5 mm at
    /// 4 m), 2 % dropout, millimetre quantisation.
    fn default() -> Self {
        Self { sigma_0_m: 0.0005, sigma_per_m2: 0.0005, dropout: 0.02, quantum_m: 0.001 }
    }
}

impl DepthNoise {
    /// No noise, no dropout, no quantisation: the exact depth.
    ///
    /// ```
    /// use d3fields_core::room::DepthNoise;
    /// let mut depth = vec![1.23456f32, 0.0];
    /// DepthNoise::none().apply(&mut depth, 0).unwrap();
    /// assert_eq!(depth, vec![1.23456, 0.0]);
    /// ```
    pub fn none() -> Self {
        Self { sigma_0_m: 0.0, sigma_per_m2: 0.0, dropout: 0.0, quantum_m: 0.0 }
    }

    /// The standard deviation `σ(z) = σ₀ + σ₂·z²` at z-depth `z_m`, metres.
    pub fn sigma_m(&self, z_m: f64) -> f64 {
        self.sigma_0_m + self.sigma_per_m2 * z_m * z_m
    }

    /// Checks that every parameter is finite and non-negative and `dropout ≤ 1`.
    pub fn validate(&self) -> Result<()> {
        for (argument, value) in [
            ("sigma_0_m", self.sigma_0_m),
            ("sigma_per_m2", self.sigma_per_m2),
            ("dropout", self.dropout),
            ("quantum_m", self.quantum_m),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(Error::InvalidValue {
                    location: String::new(),
                    argument,
                    reason: format!("{value} is not a finite non-negative number"),
                });
            }
        }
        if self.dropout > 1.0 {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "dropout",
                reason: format!("{} is not a fraction in [0, 1]", self.dropout),
            });
        }
        Ok(())
    }

    /// Applies the model to a z-depth image in place (row-major; any size),
    /// from `seed`. Readings that are 0, negative or non-finite become 0.
    ///
    /// ```
    /// use d3fields_core::room::DepthNoise;
    /// let mut a = vec![2.0f32; 1000];
    /// let mut b = a.clone();
    /// DepthNoise::default().apply(&mut a, 7).unwrap();
    /// DepthNoise::default().apply(&mut b, 7).unwrap();
    /// assert_eq!(a, b);
    /// assert!(a.iter().all(|&z| z == 0.0 || (z - 2.0).abs() < 0.02));
    /// ```
    pub fn apply(&self, depth_m: &mut [f32], seed: u64) -> Result<()> {
        self.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for z in depth_m.iter_mut() {
            // Three uniforms per pixel whatever happens to it.
            let drop: f64 = rng.random();
            let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
            let u2: f64 = rng.random();
            let z0 = *z as f64;
            if !(z0.is_finite() && z0 > 0.0) {
                *z = 0.0;
                continue;
            }
            let n = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            let mut z1 = z0 + self.sigma_m(z0) * n;
            if drop < self.dropout || z1 <= 0.0 {
                z1 = 0.0;
            } else if self.quantum_m > 0.0 {
                z1 = (z1 / self.quantum_m).round() * self.quantum_m;
            }
            *z = z1 as f32;
        }
        Ok(())
    }
}

/// The seed [`Room::views`] gives view `i`'s noise: a SplitMix64 mix of
/// `seed` and `i`, so views get unrelated noise and a view's noise does not
/// depend on how many views there are.
pub fn view_noise_seed(seed: u64, i: usize) -> u64 {
    let mut z = seed ^ (i as u64).wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The room scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Room {
    params: RoomParams,
    scene: Tabletop,
}

impl Room {
    /// Builds the room. Errors if a size is non-finite or below
    /// [`MIN_SIZE_M`], or `channels` is 0.
    ///
    /// ```
    /// use d3fields_core::room::{Room, RoomParams};
    /// let room = Room::new(&RoomParams::default())?;
    /// assert_eq!(room.scene().boxes.len(), 16);
    /// assert!(Room::new(&RoomParams { size_m: [2.0, 4.0, 2.6], ..RoomParams::default() }).is_err());
    /// # Ok::<(), d3fields_core::Error>(())
    /// ```
    pub fn new(params: &RoomParams) -> Result<Self> {
        for a in 0..3 {
            let s = params.size_m[a];
            if !(s.is_finite() && s >= MIN_SIZE_M[a]) {
                return Err(Error::InvalidValue {
                    location: String::new(),
                    argument: "size_m",
                    reason: format!(
                        "size along {} is {s} m, expected a finite size of at least {} m",
                        ["x", "y", "z"][a],
                        MIN_SIZE_M[a]
                    ),
                });
            }
        }
        if params.channels == 0 {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "channels",
                reason: "a room needs at least one descriptor channel".into(),
            });
        }
        let [lx, ly, lz] = params.size_m;
        let (hx, hy, t) = (lx / 2.0, ly / 2.0, WALL_M);
        let b = |min: [f64; 3], max: [f64; 3]| AxisBox { min, max };
        // A box of size `s` standing on `z0` centred at (x, y).
        let stand = |x: f64, y: f64, z0: f64, s: [f64; 3]| {
            b([x - s[0] / 2.0, y - s[1] / 2.0, z0], [x + s[0] / 2.0, y + s[1] / 2.0, z0 + s[2]])
        };
        let (top_lo, top_hi) = (TABLE_TOP_Z_M - 0.04, TABLE_TOP_Z_M);
        let mut boxes = vec![
            // 0 floor, 1 ceiling (spanning the walls), 2–3 x walls (full y), 4–5 y walls (interior x).
            b([-hx - t, -hy - t, -t], [hx + t, hy + t, 0.0]),
            b([-hx - t, -hy - t, lz], [hx + t, hy + t, lz + t]),
            b([-hx - t, -hy - t, 0.0], [-hx, hy + t, lz]),
            b([hx, -hy - t, 0.0], [hx + t, hy + t, lz]),
            b([-hx, -hy - t, 0.0], [hx, -hy, lz]),
            b([-hx, hy, 0.0], [hx, hy + t, lz]),
            // 6 the table top, 1.2 × 0.8 m.
            b([-0.6, -0.4, top_lo], [0.6, 0.4, top_hi]),
        ];
        // 7–10 its legs, 5 cm inset from the corners.
        for (x, y) in [(-0.525, -0.325), (0.525, -0.325), (0.525, 0.325), (-0.525, 0.325)] {
            boxes.push(stand(x, y, 0.0, [0.05, 0.05, top_lo]));
        }
        boxes.extend([
            // 11–12 objects on the table.
            stand(-0.25, 0.1, top_hi, [0.20, 0.15, 0.12]),
            stand(0.3, -0.15, top_hi, [0.08, 0.08, 0.25]),
            // 13–14 objects on the floor.
            stand(-0.6 * hx, 0.55 * hy, 0.0, [0.4, 0.3, 0.3]),
            stand(0.5 * hx, -0.55 * hy, 0.0, [0.3, 0.3, 0.5]),
            // 15 a cabinet against the +x wall.
            b([hx - 0.45, -0.5, 0.0], [hx, 0.5, 1.8]),
        ]);
        let spheres = vec![Sphere { center: [0.1, 0.2, top_hi + 0.08], radius: 0.08 }];
        let scene = Tabletop::with_boxes(f64::NAN, boxes, params.channels, params.seed).with_spheres(spheres);
        Ok(Self { params: *params, scene })
    }

    /// The parameters it was built from.
    pub fn params(&self) -> &RoomParams {
        &self.params
    }

    /// The underlying analytic scene (boxes, spheres, descriptor function).
    pub fn scene(&self) -> &Tabletop {
        &self.scene
    }

    /// The outer box of the room, walls included: `(min, max)`, metres.
    pub fn bounds_m(&self) -> ([f64; 3], [f64; 3]) {
        let [lx, ly, lz] = self.params.size_m;
        let t = WALL_M;
        ([-lx / 2.0 - t, -ly / 2.0 - t, -t], [lx / 2.0 + t, ly / 2.0 + t, lz + t])
    }

    /// The interior (free space before furniture): `(min, max)`, metres.
    pub fn interior_m(&self) -> ([f64; 3], [f64; 3]) {
        let [lx, ly, lz] = self.params.size_m;
        ([-lx / 2.0, -ly / 2.0, 0.0], [lx / 2.0, ly / 2.0, lz])
    }

    /// The five cameras: `width × height` pixels with PrimeSense intrinsics
    /// scaled to the size, `fx = 525·W/640`, `fy = 525·H/480`, principal point
    /// at the image centre `((W − 1)/2, (H − 1)/2)` (640 × 480: 525, 525,
    /// 319.5, 239.5). With `(hx, hy) = (Lx/2, Ly/2)`, eyes and targets are
    ///
    /// ```text
    /// 0  (−0.8hx, −0.8hy, 1.6) → the floor box at (0.5hx, −0.55hy), past the table's −y side
    /// 1  ( 0.8hx, −0.8hy, 1.8) → the table top's centre
    /// 2  ( 0.8hx,  0.8hy, 1.4) → the floor crate at (−0.6hx, 0.55hy), past the table's +y side
    /// 3  (−0.8hx,  0.8hy, 2.0) → the objects on the table
    /// 4  (−0.85hx, 0.1,   1.2) → the cabinet on the +x wall, over the table
    /// ```
    ///
    /// so together they see the walls, floor, table, objects and cabinet (the
    /// ceiling only at the edges).
    pub fn cameras(&self, width: usize, height: usize) -> Result<Vec<Camera>> {
        let k = primesense(width, height)?;
        let [lx, ly, _] = self.params.size_m;
        let (hx, hy) = (lx / 2.0, ly / 2.0);
        let poses = [
            ([-0.8 * hx, -0.8 * hy, 1.6], [0.5 * hx, -0.55 * hy, 0.25]),
            ([0.8 * hx, -0.8 * hy, 1.8], [0.0, 0.0, TABLE_TOP_Z_M]),
            ([0.8 * hx, 0.8 * hy, 1.4], [-0.6 * hx, 0.55 * hy, 0.15]),
            ([-0.8 * hx, 0.8 * hy, 2.0], [0.0, 0.0, TABLE_TOP_Z_M + 0.08]),
            ([-0.85 * hx, 0.1, 1.2], [hx - 0.45, 0.0, 1.0]),
        ];
        poses.iter().map(|&(eye, target)| Camera::look_at(k, eye.into(), target.into(), Vector3::z())).collect()
    }

    /// One camera 0.15 m in front of the −y wall at 1.5 m height, looking down
    /// the room's y axis at `(0, Ly/2, 1.3)`: in [`RoomParams::long`] it sees
    /// the far wall at about `Ly − 0.15 = 10.35` m. Intrinsics as in
    /// [`Room::cameras`].
    pub fn far_camera(&self, width: usize, height: usize) -> Result<Camera> {
        let k = primesense(width, height)?;
        let hy = self.params.size_m[1] / 2.0;
        Camera::look_at(k, Point3::new(0.0, -hy + 0.15, 1.5), Point3::new(0.0, hy, 1.3), Vector3::z())
    }

    /// Renders each camera with [`Tabletop::render`] (48 × 64 descriptor grid,
    /// colour by label), then applies `noise` to view `i` with seed
    /// [`view_noise_seed`]`(seed, i)`. Views render in parallel; the result
    /// does not depend on the thread count.
    pub fn views(&self, cameras: &[Camera], noise: &DepthNoise, seed: u64) -> Result<Vec<View>> {
        noise.validate()?;
        let spec = RenderSpec { grid_rows: 48, grid_cols: 64, color: true };
        cameras
            .par_iter()
            .enumerate()
            .map(|(i, cam)| {
                let view = self.scene.render(cam, &spec)?;
                if *noise == DepthNoise::none() {
                    return Ok(view);
                }
                let mut depth = view.depth_m().to_vec();
                noise.apply(&mut depth, view_noise_seed(seed, i))?;
                let noisy = View::new(cam.clone(), depth, view.descriptors().clone(), view.masks().clone())?;
                match view.color() {
                    Some(rgb) => noisy.with_color(rgb.to_vec()),
                    None => Ok(noisy),
                }
            })
            .collect()
    }

    /// The signed distances of `p` to every solid (boxes, then spheres):
    /// exact Euclidean distance outside a solid, minus the distance to its
    /// boundary inside.
    fn solid_sdfs(&self, p: [f64; 3]) -> impl Iterator<Item = f64> + '_ {
        let boxes = self.scene.boxes.iter().map(move |b| box_sdf(b, p));
        let spheres = self.scene.spheres.iter().map(move |s| {
            let d: f64 = (0..3).map(|a| (p[a] - s.center[a]).powi(2)).sum();
            d.sqrt() - s.radius
        });
        boxes.chain(spheres)
    }

    /// Unsigned distance from `p` to the surface of the union of the solids,
    /// metres: `|min_k sdf_k(p)|` over the boxes and spheres.
    ///
    /// Outside every solid this is exact (the distance to a union is the
    /// smallest distance to its members). Inside, it is the largest depth
    /// below the boundary of any one solid containing `p`, which is exact when
    /// `p` lies in a single solid and a lower bound where solids overlap or
    /// touch; faces where two solids touch (a leg on the floor, a wall on the
    /// floor) count as surface although they are not on the union's boundary.
    pub fn distance_to_surface(&self, p: [f64; 3]) -> f64 {
        self.solid_sdfs(p).fold(f64::INFINITY, f64::min).abs()
    }

    /// `n` points drawn uniformly by area on the observed surface: the faces
    /// of the boxes and the spheres' surfaces, keeping a point only if it is
    /// not inside (or on) another solid and some camera sees it — it projects
    /// into the image (`u ∈ [−0.5, W − 0.5)`, `v ∈ [−0.5, H − 0.5)`) in front
    /// of the camera, and the camera ray towards it hits the scene no more
    /// than 1 mm before it. Rejection sampling from `seed`; errors if fewer
    /// than one draw in 1000 is kept (e.g. no camera sees the room).
    pub fn sample_observed_surface(&self, cameras: &[Camera], n: usize, seed: u64) -> Result<Vec<[f64; 3]>> {
        let scene = &self.scene;
        // Cumulative areas: 6 faces per box, then one surface per sphere.
        let mut cumulative = Vec::with_capacity(scene.boxes.len() * 6 + scene.spheres.len());
        let mut total = 0.0;
        for b in &scene.boxes {
            let e = [b.max[0] - b.min[0], b.max[1] - b.min[1], b.max[2] - b.min[2]];
            for axis in 0..3 {
                let area = e[(axis + 1) % 3] * e[(axis + 2) % 3];
                for _ in 0..2 {
                    total += area;
                    cumulative.push(total);
                }
            }
        }
        for s in &scene.spheres {
            total += 4.0 * std::f64::consts::PI * s.radius * s.radius;
            cumulative.push(total);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::with_capacity(n);
        let max_draws = n.saturating_mul(1000).max(10_000);
        let mut draws = 0usize;
        while out.len() < n {
            if draws >= max_draws {
                return Err(Error::InvalidValue {
                    location: String::new(),
                    argument: "cameras",
                    reason: format!(
                        "only {} of {draws} surface samples are seen by the cameras, fewer than 1 in 1000",
                        out.len()
                    ),
                });
            }
            draws += 1;
            let r = rng.random::<f64>() * total;
            let face = cumulative.partition_point(|&c| c <= r).min(cumulative.len() - 1);
            let (solid, p) = if face < scene.boxes.len() * 6 {
                let b = &scene.boxes[face / 6];
                let (axis, side) = ((face % 6) / 2, face % 2);
                let mut p = [0.0; 3];
                p[axis] = if side == 0 { b.min[axis] } else { b.max[axis] };
                for a in [(axis + 1) % 3, (axis + 2) % 3] {
                    p[a] = b.min[a] + rng.random::<f64>() * (b.max[a] - b.min[a]);
                }
                (face / 6, p)
            } else {
                // Archimedes: z uniform on [−1, 1] and longitude uniform is uniform by area.
                let k = face - scene.boxes.len() * 6;
                let s = &scene.spheres[k];
                let z = 2.0 * rng.random::<f64>() - 1.0;
                let phi = std::f64::consts::TAU * rng.random::<f64>();
                let rho = (1.0 - z * z).max(0.0).sqrt();
                let d = [rho * phi.cos(), rho * phi.sin(), z];
                (scene.boxes.len() + k, std::array::from_fn(|a| s.center[a] + s.radius * d[a]))
            };
            let covered = self.solid_sdfs(p).enumerate().any(|(j, d)| j != solid && d <= 1e-9);
            if !covered && self.seen(cameras, p) {
                out.push(p);
            }
        }
        Ok(out)
    }

    /// Whether some camera sees the surface point `p` (see
    /// [`Room::sample_observed_surface`]).
    fn seen(&self, cameras: &[Camera], p: [f64; 3]) -> bool {
        let p = Point3::from(p);
        cameras.iter().any(|cam| {
            let k = cam.intrinsics();
            let (u, v, z) = cam.project(p);
            if !(z > 0.0 && u >= -0.5 && u < k.width as f64 - 0.5 && v >= -0.5 && v < k.height as f64 - 0.5) {
                return false;
            }
            let c = cam.center_in_world();
            let to = p - c;
            let dist = to.norm();
            let Some(dir) = to.try_normalize(1e-12) else { return false };
            self.scene.cast(c, dir).is_some_and(|(s, _)| s >= dist - 1e-3)
        })
    }
}

/// PrimeSense intrinsics scaled to `width × height` (see [`Room::cameras`]).
fn primesense(width: usize, height: usize) -> Result<Intrinsics> {
    let (w, h) = (width as f64, height as f64);
    Intrinsics::new(525.0 * w / 640.0, 525.0 * h / 480.0, (w - 1.0) / 2.0, (h - 1.0) / 2.0, width, height)
}

/// Signed distance to an axis-aligned box: with `q = |p − c| − e/2` (centre
/// `c`, extent `e`, per axis), `|max(q, 0)| + min(max_a q_a, 0)`.
fn box_sdf(b: &AxisBox, p: [f64; 3]) -> f64 {
    let q: [f64; 3] = std::array::from_fn(|a| (p[a] - (b.min[a] + b.max[a]) / 2.0).abs() - (b.max[a] - b.min[a]) / 2.0);
    let outside = q.iter().map(|v| v.max(0.0).powi(2)).sum::<f64>().sqrt();
    outside + q[0].max(q[1]).max(q[2]).min(0.0)
}
