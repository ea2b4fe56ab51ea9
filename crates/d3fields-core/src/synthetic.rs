//! An analytic synthetic tabletop — a plane and a few boxes — rendered into
//! [`View`]s by exact ray casting, with no files and no simulator.
//!
//! It is the fixture of this crate's tests, benchmark and `fuse` example: the
//! depth is exact (so the field's signed distance can be checked against the
//! true surface), labels are box index + 1 (0 = table), and the descriptor of a
//! surface point is a fixed smooth function of its world position
//! (`sin(ω_c · x + φ_c)` with seeded random `ω_c`, `φ_c`), sampled at each
//! descriptor cell centre's ray. These descriptors are synthetic, not DINOv2.

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::camera::{Camera, Intrinsics};
use crate::error::{Error, Result};
use crate::view::{DescriptorMap, InstanceMasks, View};

/// An axis-aligned box resting on (or floating above) the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisBox {
    /// Minimum corner, metres.
    pub min: [f64; 3],
    /// Maximum corner, metres.
    pub max: [f64; 3],
}

/// A sphere. Rays from outside hit its outer surface; rays from inside hit it
/// from within, so a large sphere around the cameras acts as a "room" that
/// gives every ray a background reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    /// Centre, metres.
    pub center: [f64; 3],
    /// Radius, metres.
    pub radius: f64,
}

impl Sphere {
    /// The smallest positive `s` with `|origin + s·dir − center| = radius`
    /// (`dir` unit), if any.
    pub fn cast(&self, origin: Point3<f64>, dir: Vector3<f64>) -> Option<f64> {
        let oc = origin - Point3::from(self.center);
        let b = oc.dot(&dir);
        let c = oc.norm_squared() - self.radius * self.radius;
        let disc = b * b - c;
        if disc < 0.0 {
            return None;
        }
        let root = disc.sqrt();
        [-b - root, -b + root].into_iter().find(|&s| s > 0.0)
    }
}

/// A planar rigid motion of a box: a rotation by `yaw` about the vertical axis
/// through the box's centre, then a translation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// Rotation about +z, radians.
    pub yaw: f64,
    /// Translation, metres.
    pub translation: [f64; 3],
}

/// The tabletop: the plane `z = table_z`, boxes and spheres, with a
/// descriptor function.
#[derive(Debug, Clone, PartialEq)]
pub struct Tabletop {
    /// Height of the table plane, metres; NaN for no table.
    pub table_z: f64,
    /// The boxes in their object frames (the frame they were placed in); box
    /// `k` has instance label `k + 1`.
    pub boxes: Vec<AxisBox>,
    /// The spheres; sphere `k` has instance label `boxes.len() + k + 1`.
    pub spheres: Vec<Sphere>,
    /// Each box's motion from its object frame to the world (identity at first).
    pub motions: Vec<Motion>,
    /// Descriptor channels C.
    pub channels: usize,
    frequencies: Vec<[f64; 3]>,
    phases: Vec<f64>,
}

/// What to render for one camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderSpec {
    /// Descriptor grid rows h.
    pub grid_rows: usize,
    /// Descriptor grid columns w.
    pub grid_cols: usize,
    /// Attach an RGB image (colour by label).
    pub color: bool,
}

impl Default for RenderSpec {
    fn default() -> Self {
        Self { grid_rows: 48, grid_cols: 64, color: true }
    }
}

impl Tabletop {
    /// The default scene: a table at z = 0 with three boxes, descriptors of
    /// `channels` channels from `seed`.
    ///
    /// ```
    /// use d3fields_core::synthetic::Tabletop;
    /// let scene = Tabletop::new(16, 7);
    /// assert_eq!(scene.boxes.len(), 3);
    /// ```
    pub fn new(channels: usize, seed: u64) -> Self {
        let boxes = vec![
            AxisBox { min: [-0.20, -0.15, 0.0], max: [-0.05, 0.00, 0.10] },
            AxisBox { min: [0.05, 0.05, 0.0], max: [0.20, 0.15, 0.06] },
            AxisBox { min: [-0.05, -0.30, 0.0], max: [0.10, -0.20, 0.14] },
        ];
        Self::with_boxes(0.0, boxes, channels, seed)
    }

    /// A scene with the given table height and boxes.
    pub fn with_boxes(table_z: f64, boxes: Vec<AxisBox>, channels: usize, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let frequencies = (0..channels).map(|_| std::array::from_fn(|_| rng.random_range(-30.0..30.0))).collect();
        let phases = (0..channels).map(|_| rng.random_range(0.0..std::f64::consts::TAU)).collect();
        let motions = vec![Motion::default(); boxes.len()];
        Self { table_z, boxes, spheres: Vec::new(), motions, channels, frequencies, phases }
    }

    /// The same scene with `spheres` added (labelled after the boxes).
    ///
    /// ```
    /// use d3fields_core::synthetic::{Sphere, Tabletop};
    /// let scene = Tabletop::with_boxes(f64::NAN, vec![], 4, 0).with_spheres(vec![Sphere { center: [0.0; 3], radius: 0.05 }]);
    /// assert_eq!(scene.num_labels(), 2);
    /// ```
    pub fn with_spheres(mut self, spheres: Vec<Sphere>) -> Self {
        self.spheres.extend(spheres);
        self
    }

    /// Number of instance labels, background (the table, label 0) included.
    pub fn num_labels(&self) -> usize {
        self.boxes.len() + self.spheres.len() + 1
    }

    /// The first surface hit along `origin + s·dir` (`dir` unit): distance
    /// `s` and label (0 = table), or `None`.
    pub fn cast(&self, origin: Point3<f64>, dir: Vector3<f64>) -> Option<(f64, u16)> {
        let mut best: Option<(f64, u16)> = None;
        if dir.z.abs() > 1e-12 {
            let s = (self.table_z - origin.z) / dir.z;
            if s > 0.0 {
                best = Some((s, 0));
            }
        }
        for k in 0..self.boxes.len() {
            // Cast in the box's object frame; rigid motions keep distances.
            let o = self.world_to_object(k, origin);
            let d = self.rotation(k).transpose() * dir;
            if let Some(s) = slab(o, d, &self.boxes[k]).filter(|&s| best.is_none_or(|(sb, _)| s < sb)) {
                best = Some((s, k as u16 + 1));
            }
        }
        let first_sphere = self.boxes.len() as u16 + 1;
        for (k, sp) in self.spheres.iter().enumerate() {
            if let Some(s) = sp.cast(origin, dir).filter(|&s| best.is_none_or(|(sb, _)| s < sb)) {
                best = Some((s, first_sphere + k as u16));
            }
        }
        best
    }

    fn rotation(&self, k: usize) -> nalgebra::Rotation3<f64> {
        nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), self.motions.get(k).map_or(0.0, |m| m.yaw))
    }

    fn box_center(&self, k: usize) -> Vector3<f64> {
        let b = &self.boxes[k];
        Vector3::new((b.min[0] + b.max[0]) / 2.0, (b.min[1] + b.max[1]) / 2.0, 0.0)
    }

    /// A point of box `k`'s object frame in the world.
    pub fn object_to_world(&self, k: usize, p: Point3<f64>) -> Point3<f64> {
        let c = self.box_center(k);
        let t = self.motions.get(k).map_or([0.0; 3], |m| m.translation);
        Point3::from(self.rotation(k) * (p.coords - c) + c + Vector3::from(t))
    }

    /// A world point in box `k`'s object frame.
    pub fn world_to_object(&self, k: usize, p: Point3<f64>) -> Point3<f64> {
        let c = self.box_center(k);
        let t = self.motions.get(k).map_or([0.0; 3], |m| m.translation);
        Point3::from(self.rotation(k).transpose() * (p.coords - c - Vector3::from(t)) + c)
    }

    /// The synthetic descriptor of a surface point.
    pub fn descriptor(&self, x: Point3<f64>, out: &mut [f32]) {
        for ((o, w), p) in out.iter_mut().zip(&self.frequencies).zip(&self.phases) {
            *o = (w[0] * x.x + w[1] * x.y + w[2] * x.z + p).sin() as f32;
        }
    }

    /// Renders a [`View`]: exact z-depth (0 where nothing is hit), the label
    /// image, descriptors at each cell centre's ray, and colour if asked.
    pub fn render(&self, camera: &Camera, spec: &RenderSpec) -> Result<View> {
        for (argument, n) in [("grid_rows", spec.grid_rows), ("grid_cols", spec.grid_cols)] {
            if n == 0 {
                return Err(Error::InvalidValue {
                    location: String::new(),
                    argument,
                    reason: "the descriptor grid needs at least 1 cell".into(),
                });
            }
        }
        let k = *camera.intrinsics();
        let (h, w) = (k.height, k.width);
        let center = camera.center_in_world();
        let mut depth = vec![0.0f32; h * w];
        let mut labels = vec![0u16; h * w];
        for v in 0..h {
            for u in 0..w {
                let (dir, scale) = camera.pixel_ray_in_world(u as f64, v as f64);
                if let Some((s, label)) = self.cast(center, dir) {
                    depth[v * w + u] = (s / scale) as f32;
                    labels[v * w + u] = label;
                }
            }
        }
        let (gh, gw) = (spec.grid_rows.min(h), spec.grid_cols.min(w));
        crate::limits::check_count("channels", self.channels, crate::limits::MAX_CHANNELS, "MAX_CHANNELS")?;
        let len = crate::limits::buffer_len("grid_rows", "the descriptor map", &[gh, gw, self.channels], 4)?;
        let mut desc = crate::limits::try_filled("grid_rows", len, 0.0f32)?;
        for i in 0..gh {
            for j in 0..gw {
                let u = (j as f64 + 0.5) * w as f64 / gw as f64 - 0.5;
                let v = (i as f64 + 0.5) * h as f64 / gh as f64 - 0.5;
                let (dir, _) = camera.pixel_ray_in_world(u, v);
                // Descriptors live in the hit object's frame (the table's is the world).
                let hit = match self.cast(center, dir) {
                    Some((s, label)) if label >= 1 && (label as usize) <= self.boxes.len() => {
                        self.world_to_object(label as usize - 1, center + dir * s)
                    }
                    // The table and the (static) spheres use the world frame.
                    Some((s, _)) => center + dir * s,
                    None => center + dir,
                };
                let off = (i * gw + j) * self.channels;
                self.descriptor(hit, &mut desc[off..off + self.channels]);
            }
        }
        let masks = InstanceMasks::labels(labels.clone(), self.num_labels())?;
        let view = View::new(camera.clone(), depth, DescriptorMap::new(gh, gw, self.channels.max(1), desc)?, masks)?;
        if spec.color {
            let rgb = labels.iter().flat_map(|&l| label_color(l)).collect();
            return view.with_color(rgb);
        }
        Ok(view)
    }
}

/// A fixed colour per label.
pub fn label_color(label: u16) -> [f32; 3] {
    const PALETTE: [[f32; 3]; 8] = [
        [0.8, 0.8, 0.8],
        [0.9, 0.2, 0.2],
        [0.2, 0.7, 0.3],
        [0.2, 0.4, 0.9],
        [0.9, 0.7, 0.1],
        [0.7, 0.3, 0.8],
        [0.1, 0.8, 0.8],
        [0.6, 0.4, 0.2],
    ];
    PALETTE[label as usize % PALETTE.len()]
}

/// Ray–box intersection by slabs: the entry distance if positive.
fn slab(o: Point3<f64>, d: Vector3<f64>, b: &AxisBox) -> Option<f64> {
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for a in 0..3 {
        if d[a].abs() < 1e-15 {
            if o[a] < b.min[a] || o[a] > b.max[a] {
                return None;
            }
            continue;
        }
        let (mut lo, mut hi) = ((b.min[a] - o[a]) / d[a], (b.max[a] - o[a]) / d[a]);
        if lo > hi {
            std::mem::swap(&mut lo, &mut hi);
        }
        t0 = t0.max(lo);
        t1 = t1.min(hi);
    }
    (t0 <= t1 && t0 > 0.0).then_some(t0)
}

/// The four corner cameras of the reference workload: `width × height`
/// images, focal length `f`, at `distance` from the table centre horizontally
/// and `height_m` above it, looking at `(0, 0, 0)`.
pub fn corner_cameras(width: usize, height: usize, f: f64, distance: f64, height_m: f64) -> Result<Vec<Camera>> {
    let invalid =
        |argument: &'static str, reason: String| Err(Error::InvalidValue { location: String::new(), argument, reason });
    if !(distance.is_finite() && distance > 0.0) {
        return invalid("distance", format!("must be positive and finite, got {distance}"));
    }
    if !height_m.is_finite() {
        return invalid("height_m", format!("must be finite, got {height_m}"));
    }
    let k = Intrinsics::new(f, f, (width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0, width, height)?;
    let s = distance / std::f64::consts::SQRT_2;
    [(s, s), (-s, s), (-s, -s), (s, -s)]
        .iter()
        .map(|&(x, y)| Camera::look_at(k, Point3::new(x, y, height_m), Point3::origin(), Vector3::z()))
        .collect()
}

/// The W1 tabletop: table top at z = −0.15 m with four boxes on it.
pub fn w1_scene(channels: usize, seed: u64) -> Tabletop {
    let table_z = -0.15;
    let boxes = vec![
        AxisBox { min: [-0.25, -0.20, table_z], max: [-0.10, -0.05, table_z + 0.10] },
        AxisBox { min: [0.05, 0.02, table_z], max: [0.22, 0.14, table_z + 0.06] },
        AxisBox { min: [-0.05, -0.33, table_z], max: [0.10, -0.22, table_z + 0.12] },
        AxisBox { min: [0.18, -0.25, table_z], max: [0.30, -0.10, table_z + 0.04] },
    ];
    Tabletop::with_boxes(table_z, boxes, channels, seed)
}

/// The W1 cameras at another resolution: 4 corner cameras 0.8 m from the
/// table centre horizontally and 0.6 m above the table, looking at its centre,
/// `width × height` pixels with focal length `f` (W1: 640 × 480, f = 600).
pub fn w1_cameras(width: usize, height: usize, f: f64) -> Result<Vec<Camera>> {
    let table_z = -0.15;
    let k = Intrinsics::new(f, f, (width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0, width, height)?;
    let s = 0.8 / std::f64::consts::SQRT_2;
    let target = Point3::new(0.0, 0.0, table_z);
    [(s, s), (-s, s), (-s, -s), (s, -s)]
        .iter()
        .map(|&(x, y)| Camera::look_at(k, Point3::new(x, y, table_z + 0.6), target, Vector3::z()))
        .collect()
}

/// Workload W1, the reference implementation's default visualisation
/// workload: [`w1_scene`] seen by [`w1_cameras`] at 480×640 (f = 600 px), with
/// 48×64×`channels` descriptor maps (DINOv2 ViT-L/14 patch grid size at
/// `channels = 1024`).
pub fn w1_views(channels: usize, seed: u64) -> Result<Vec<View>> {
    let scene = w1_scene(channels, seed);
    let spec = RenderSpec { grid_rows: 48, grid_cols: 64, color: true };
    w1_cameras(640, 480, 600.0)?.iter().map(|cam| scene.render(cam, &spec)).collect()
}

/// The W1 query grid: x ∈ [−0.4, 0.4), y ∈ [−0.4, 0.3), z ∈ [−0.2, 0.02) m at
/// 4 mm, 200 × 175 × 55 = 1.925 M points.
pub fn w1_grid() -> crate::grid::Grid {
    crate::grid::Grid { min: [-0.4, -0.4, -0.2], step: 0.004, dims: [200, 175, 55] }
}
