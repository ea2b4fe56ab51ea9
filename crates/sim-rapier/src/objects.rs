//! Object categories and their seeded instance variation.
//!
//! Every object is a set of primitive parts in its *object frame*: x forward,
//! y left, z up, origin at the centre of the axis-aligned bounding box of
//! its parts, so the object rests on its bottom face `z = −half_extents.z`.
//! An instance draws from its seed a uniform scale `s ∈ [0.8, 1.2]`, an
//! aspect `a ∈ [0.85, 1.15]` (lengths along x are multiplied by `s·a`, along
//! y by `s/a`, along z by `s`) and a colour jittered around the category's.
//! The *canonical normalised coordinates* of an object-frame point `p` are
//! `u = p ⊘ half_extents ∈ [−1, 1]³`, which agree part by part between
//! instances of a category whatever their size.

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use rand::Rng;
use rapier3d::prelude::RigidBodyHandle;

/// An object category.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Category {
    /// A cuboid, about 8 × 6 × 5 cm.
    Box,
    /// A T-shaped block: a 12 cm bar and a 9 cm stem, both 3 cm thick.
    TBlock,
    /// A mug: a cylinder with a handle.
    Mug,
    /// A shoe: sole, toe box and heel counter.
    Shoe,
    /// A granular collection of 50–300 small cubes and spheres.
    Debris,
}

impl Category {
    /// All object categories.
    pub const ALL: [Category; 5] = [Category::Box, Category::TBlock, Category::Mug, Category::Shoe, Category::Debris];

    /// The lowercase name (`box`, `t_block`, `mug`, `shoe`, `debris`).
    pub fn name(self) -> &'static str {
        match self {
            Category::Box => "box",
            Category::TBlock => "t_block",
            Category::Mug => "mug",
            Category::Shoe => "shoe",
            Category::Debris => "debris",
        }
    }

    /// A small integer code (0–4); the table is 5 and the robot 6 in the
    /// descriptor code book.
    pub fn code(self) -> usize {
        self as usize
    }

    /// Typical mass of one instance at scale 1, kg (a debris piece for
    /// [`Category::Debris`]).
    pub fn nominal_mass_kg(self) -> f64 {
        match self {
            Category::Box => 0.12,
            Category::TBlock => 0.15,
            Category::Mug => 0.30,
            Category::Shoe => 0.35,
            Category::Debris => 0.0005,
        }
    }

    fn base_rgb(self) -> [f64; 3] {
        match self {
            Category::Box => [0.85, 0.55, 0.2],
            Category::TBlock => [0.2, 0.45, 0.85],
            Category::Mug => [0.9, 0.9, 0.85],
            Category::Shoe => [0.7, 0.15, 0.15],
            Category::Debris => [0.35, 0.7, 0.3],
        }
    }
}

/// A primitive shape, axis-aligned in its part frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PartShape {
    /// A box with these half extents, metres.
    Cuboid {
        /// Half extents, metres.
        half_extents_m: Vector3<f64>,
    },
    /// A cylinder along the part frame's z axis.
    Cylinder {
        /// Half the height, metres.
        half_height_m: f64,
        /// Radius, metres.
        radius_m: f64,
    },
    /// A sphere.
    Ball {
        /// Radius, metres.
        radius_m: f64,
    },
}

impl PartShape {
    /// Half extents of the shape's bounding box in its own frame, metres.
    pub fn half_extents_m(&self) -> Vector3<f64> {
        match *self {
            PartShape::Cuboid { half_extents_m } => half_extents_m,
            PartShape::Cylinder { half_height_m, radius_m } => Vector3::new(radius_m, radius_m, half_height_m),
            PartShape::Ball { radius_m } => Vector3::repeat(radius_m),
        }
    }

    /// Volume, m³.
    pub fn volume_m3(&self) -> f64 {
        match *self {
            PartShape::Cuboid { half_extents_m: h } => 8.0 * h.x * h.y * h.z,
            PartShape::Cylinder { half_height_m, radius_m } => {
                std::f64::consts::PI * radius_m * radius_m * 2.0 * half_height_m
            }
            PartShape::Ball { radius_m } => 4.0 / 3.0 * std::f64::consts::PI * radius_m.powi(3),
        }
    }
}

/// One part of an object: a shape at a pose in the object frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Part {
    /// The shape.
    pub shape: PartShape,
    /// The part frame in the object frame.
    pub pose_in_object: Isometry3<f64>,
}

/// The canonical (object-frame) geometry of one rigid body of an object.
#[derive(Debug, Clone, PartialEq)]
pub struct CanonicalGeometry {
    /// The parts, object frame.
    pub parts: Vec<Part>,
    /// Half extents of the parts' bounding box, which is centred on the
    /// object-frame origin, metres.
    pub half_extents_m: Vector3<f64>,
}

impl CanonicalGeometry {
    /// Geometry from parts, translated so that their bounding box is
    /// centred on the origin.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Vector3};
    /// use sim_rapier::{CanonicalGeometry, Part, PartShape};
    /// let part = Part { shape: PartShape::Ball { radius_m: 0.1 }, pose_in_object: Isometry3::translation(1.0, 0.0, 0.0) };
    /// let g = CanonicalGeometry::centred(vec![part]);
    /// assert!(g.parts[0].pose_in_object.translation.vector.norm() < 1e-12);
    /// assert!((g.half_extents_m - Vector3::repeat(0.1)).norm() < 1e-12);
    /// ```
    pub fn centred(mut parts: Vec<Part>) -> Self {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for part in &parts {
            let (plo, phi) = part_aabb(part);
            lo = lo.inf(&plo);
            hi = hi.sup(&phi);
        }
        if parts.is_empty() {
            return Self { parts, half_extents_m: Vector3::zeros() };
        }
        let centre = (lo + hi) / 2.0;
        for part in &mut parts {
            part.pose_in_object = Translation3::from(-centre) * part.pose_in_object;
        }
        Self { parts, half_extents_m: (hi - lo) / 2.0 }
    }

    /// Canonical normalised coordinates `u = p ⊘ half_extents` of an
    /// object-frame point.
    pub fn normalised(&self, point_in_object: &Point3<f64>) -> Vector3<f64> {
        point_in_object.coords.component_div(&self.half_extents_m.map(|h| h.max(1e-9)))
    }

    /// Total volume of the parts (overlaps counted twice), m³.
    pub fn volume_m3(&self) -> f64 {
        self.parts.iter().map(|p| p.shape.volume_m3()).sum()
    }

    /// `n` points on the outer surface of the parts, object frame, spread
    /// evenly: `max(40·n, 2000)` area-weighted random surface samples (those
    /// inside another part dropped), then farthest-point subsampling from the
    /// first. Deterministic for a given `seed`. Fewer than `n` points only if
    /// the geometry has no surface.
    ///
    /// ```
    /// use sim_rapier::{category_geometry, Category, DebrisPiece, InstanceVariation};
    /// let g = category_geometry(Category::Box, &InstanceVariation::nominal(Category::Box), DebrisPiece::Cube);
    /// let points = g.surface_points(100, 7);
    /// assert_eq!(points.len(), 100);
    /// // Every point lies on a face of the 8 × 6 × 5 cm box.
    /// let h = g.half_extents_m;
    /// assert!(points.iter().all(|p| (0..3).any(|a| (p[a].abs() - h[a]).abs() < 1e-9)));
    /// assert_eq!(points, g.surface_points(100, 7));
    /// ```
    pub fn surface_points(&self, n: usize, seed: u64) -> Vec<Point3<f64>> {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let areas: Vec<f64> = self.parts.iter().map(|p| surface_area(&p.shape)).collect();
        let total: f64 = areas.iter().sum();
        // `total` is a sum of non-negative areas: zero, positive or NaN.
        if n == 0 || total.is_nan() || total <= 0.0 {
            return Vec::new();
        }
        let want = (40 * n).max(2000);
        let mut candidates = Vec::with_capacity(want);
        for _ in 0..want * 4 {
            if candidates.len() >= want {
                break;
            }
            let mut pick = rng.random_range(0.0..total);
            let mut index = 0;
            while index + 1 < areas.len() && pick >= areas[index] {
                pick -= areas[index];
                index += 1;
            }
            let part = &self.parts[index];
            let p = part.pose_in_object * sample_surface(&part.shape, &mut rng);
            let buried = self.parts.iter().enumerate().any(|(j, q)| j != index && strictly_inside(q, &p));
            if !buried {
                candidates.push(p);
            }
        }
        farthest_points(&candidates, n)
    }
}

fn surface_area(shape: &PartShape) -> f64 {
    match *shape {
        PartShape::Cuboid { half_extents_m: h } => 8.0 * (h.x * h.y + h.y * h.z + h.x * h.z),
        PartShape::Cylinder { half_height_m, radius_m } => {
            std::f64::consts::TAU * radius_m * (2.0 * half_height_m) + 2.0 * std::f64::consts::PI * radius_m * radius_m
        }
        PartShape::Ball { radius_m } => 4.0 * std::f64::consts::PI * radius_m * radius_m,
    }
}

/// A uniform random point on the surface of `shape`, in its part frame.
fn sample_surface(shape: &PartShape, rng: &mut impl Rng) -> Point3<f64> {
    match *shape {
        PartShape::Cuboid { half_extents_m: h } => {
            // Faces normal to x, y, z have areas 4·h_y·h_z, 4·h_x·h_z, 4·h_x·h_y.
            let face = [h.y * h.z, h.x * h.z, h.x * h.y];
            let mut pick = rng.random_range(0.0..face.iter().sum::<f64>().max(1e-18));
            let mut axis = 0;
            while axis < 2 && pick >= face[axis] {
                pick -= face[axis];
                axis += 1;
            }
            let mut p = [0.0; 3];
            for a in 0..3 {
                p[a] = if a == axis {
                    if rng.random_bool(0.5) { h[a] } else { -h[a] }
                } else {
                    rng.random_range(-1.0..=1.0) * h[a]
                };
            }
            Point3::from(p)
        }
        PartShape::Cylinder { half_height_m: hh, radius_m: r } => {
            let side = 2.0 * hh;
            let cap = r / 2.0; // each cap's area over 2πr
            let pick = rng.random_range(0.0..(side + 2.0 * cap).max(1e-18));
            let angle = rng.random_range(0.0..std::f64::consts::TAU);
            if pick < side {
                Point3::new(r * angle.cos(), r * angle.sin(), pick - hh)
            } else {
                let rho = r * rng.random_range(0.0f64..=1.0).sqrt();
                let z = if pick < side + cap { hh } else { -hh };
                Point3::new(rho * angle.cos(), rho * angle.sin(), z)
            }
        }
        PartShape::Ball { radius_m } => {
            let z: f64 = rng.random_range(-1.0..=1.0);
            let angle = rng.random_range(0.0..std::f64::consts::TAU);
            let rho = (1.0 - z * z).max(0.0).sqrt();
            Point3::new(radius_m * rho * angle.cos(), radius_m * rho * angle.sin(), radius_m * z)
        }
    }
}

/// Whether an object-frame point is inside `part` by more than 0.1 mm.
fn strictly_inside(part: &Part, p: &Point3<f64>) -> bool {
    let eps = 1e-4;
    let q = part.pose_in_object.inverse() * p;
    match part.shape {
        PartShape::Cuboid { half_extents_m: h } => (0..3).all(|a| q[a].abs() < h[a] - eps),
        PartShape::Cylinder { half_height_m, radius_m } => {
            q.z.abs() < half_height_m - eps && q.x.hypot(q.y) < radius_m - eps
        }
        PartShape::Ball { radius_m } => q.coords.norm() < radius_m - eps,
    }
}

/// Farthest-point subsampling of `points` to `n`, starting from the first.
fn farthest_points(points: &[Point3<f64>], n: usize) -> Vec<Point3<f64>> {
    let Some(first) = points.first() else {
        return Vec::new();
    };
    let mut chosen = vec![*first];
    let mut dist: Vec<f64> = points.iter().map(|p| (p - first).norm_squared()).collect();
    while chosen.len() < n.min(points.len()) {
        let (best, _) = dist.iter().enumerate().fold((0, -1.0), |acc, (i, &d)| if d > acc.1 { (i, d) } else { acc });
        let b = points[best];
        chosen.push(b);
        for (d, p) in dist.iter_mut().zip(points) {
            *d = d.min((p - b).norm_squared());
        }
    }
    chosen
}

fn part_aabb(part: &Part) -> (Vector3<f64>, Vector3<f64>) {
    let h = part.shape.half_extents_m();
    let r = part.pose_in_object.rotation.to_rotation_matrix();
    let abs = r.matrix().abs();
    let world_half = abs * h;
    let c = part.pose_in_object.translation.vector;
    (c - world_half, c + world_half)
}

/// Seeded variation of one instance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InstanceVariation {
    /// Uniform scale `s`.
    pub scale: f64,
    /// Aspect `a` (x lengths × `s·a`, y lengths × `s/a`).
    pub aspect: f64,
    /// Albedo, RGB in \[0, 1\].
    pub rgb: [f64; 3],
}

impl InstanceVariation {
    /// Draws `s ∈ [0.8, 1.2]`, `a ∈ [0.85, 1.15]` and a colour within ±0.1
    /// of the category's.
    ///
    /// ```
    /// use rand::SeedableRng;
    /// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    /// let v = sim_rapier::InstanceVariation::sample(sim_rapier::Category::Mug, &mut rng);
    /// assert!((0.8..=1.2).contains(&v.scale));
    /// ```
    pub fn sample(category: Category, rng: &mut impl Rng) -> Self {
        let scale = rng.random_range(0.8..=1.2);
        let aspect = rng.random_range(0.85..=1.15);
        let base = category.base_rgb();
        let rgb = base.map(|c| (c + rng.random_range(-0.1..=0.1)).clamp(0.0, 1.0));
        Self { scale, aspect, rgb }
    }

    /// The identity variation (scale 1, aspect 1) with the category colour.
    pub fn nominal(category: Category) -> Self {
        Self { scale: 1.0, aspect: 1.0, rgb: category.base_rgb() }
    }

    fn stretch(&self) -> Vector3<f64> {
        Vector3::new(self.scale * self.aspect, self.scale / self.aspect, self.scale)
    }
}

fn cuboid(hx: f64, hy: f64, hz: f64, x: f64, y: f64, z: f64, k: &Vector3<f64>) -> Part {
    Part {
        shape: PartShape::Cuboid { half_extents_m: Vector3::new(hx * k.x, hy * k.y, hz * k.z) },
        pose_in_object: Isometry3::translation(x * k.x, y * k.y, z * k.z),
    }
}

/// The shape of one debris piece.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DebrisPiece {
    /// A cube.
    #[default]
    Cube,
    /// A sphere.
    Ball,
}

/// The canonical geometry of one rigid body of `category` under
/// `variation` (for [`Category::Debris`], one piece of shape `piece`; other
/// categories ignore `piece`).
pub fn category_geometry(category: Category, variation: &InstanceVariation, piece: DebrisPiece) -> CanonicalGeometry {
    let k = variation.stretch();
    let parts = match category {
        Category::Box => vec![cuboid(0.04, 0.03, 0.025, 0.0, 0.0, 0.0, &k)],
        Category::TBlock => {
            vec![cuboid(0.06, 0.015, 0.015, 0.0, 0.045, 0.0, &k), cuboid(0.015, 0.045, 0.015, 0.0, -0.015, 0.0, &k)]
        }
        Category::Mug => {
            // Cylinders stay round: the radius takes the mean of the x and y stretch.
            let radius = 0.04 * (k.x + k.y) / 2.0;
            vec![
                Part {
                    shape: PartShape::Cylinder { half_height_m: 0.05 * k.z, radius_m: radius },
                    pose_in_object: Isometry3::identity(),
                },
                // The handle: an upright bar and two connectors to the body.
                Part {
                    shape: PartShape::Cuboid { half_extents_m: Vector3::new(0.007, 0.007, 0.028 * k.z) },
                    pose_in_object: Isometry3::translation(radius + 0.025, 0.0, 0.0),
                },
                Part {
                    shape: PartShape::Cuboid { half_extents_m: Vector3::new(0.016, 0.007, 0.006) },
                    pose_in_object: Isometry3::translation(radius + 0.012, 0.0, 0.022 * k.z),
                },
                Part {
                    shape: PartShape::Cuboid { half_extents_m: Vector3::new(0.016, 0.007, 0.006) },
                    pose_in_object: Isometry3::translation(radius + 0.012, 0.0, -0.022 * k.z),
                },
            ]
        }
        Category::Shoe => vec![
            // Sole, toe box (front, +x), heel counter (back, −x).
            cuboid(0.12, 0.042, 0.008, 0.0, 0.0, 0.008, &k),
            cuboid(0.055, 0.038, 0.022, 0.06, 0.0, 0.038, &k),
            cuboid(0.05, 0.04, 0.035, -0.065, 0.0, 0.051, &k),
        ],
        Category::Debris => {
            let size = 0.003 * variation.scale;
            if piece == DebrisPiece::Ball {
                vec![Part { shape: PartShape::Ball { radius_m: size }, pose_in_object: Isometry3::identity() }]
            } else {
                vec![Part {
                    shape: PartShape::Cuboid { half_extents_m: Vector3::repeat(size) },
                    pose_in_object: Isometry3::identity(),
                }]
            }
        }
    };
    CanonicalGeometry::centred(parts)
}

/// One rigid body of an object.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectBody {
    /// The rapier body.
    pub handle: RigidBodyHandle,
    /// Its geometry in its own (object) frame.
    pub geometry: CanonicalGeometry,
}

/// An object instance in the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    /// Instance id, 1-based (0 is the table/background); the label it has in
    /// rendered label images.
    pub instance_id: u16,
    /// The category.
    pub category: Category,
    /// Its seeded variation.
    pub variation: InstanceVariation,
    /// Its rigid bodies: one for every category but debris, one per piece for
    /// debris.
    pub bodies: Vec<ObjectBody>,
    /// Total mass, kg.
    pub mass_kg: f64,
}
