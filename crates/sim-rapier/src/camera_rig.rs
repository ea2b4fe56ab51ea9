//! The camera rig: four RGB-D cameras at the table corners looking at its
//! centre, plus any number of user cameras (e.g. a top-down reference).
//!
//! Corner camera `k ∈ {0, 1, 2, 3}` sits at
//!
//! ```text
//! eye_k = ( r·cos θ_k , r·sin θ_k , h ),   θ_k = atan2(±W/2, ±L/2)
//! ```
//!
//! i.e. on the horizontal ray from the table centre through corner `k`, at
//! horizontal distance `r` and height `h` above the table, looking at
//! `target` with world `+z` as the image's up. The intrinsics are pinhole
//! with `fx = fy = f` and the principal point at the image centre
//! `((W−1)/2, (H−1)/2)`.

use d3fields_core::{Camera, Intrinsics};
use nalgebra::{Point3, Vector3};

use crate::error::{Result, SimError};

/// Settings of the four corner cameras.
#[derive(Debug, Clone, PartialEq)]
pub struct CornerRigParams {
    /// Image height H, pixels.
    pub height_px: usize,
    /// Image width W, pixels.
    pub width_px: usize,
    /// Focal length `fx = fy`, pixels.
    pub focal_px: f64,
    /// Horizontal distance `r` from the table centre, metres.
    pub horizontal_distance_m: f64,
    /// Height `h` above the table top, metres.
    pub height_above_table_m: f64,
    /// The point the cameras look at, world frame.
    pub target_in_world: Point3<f64>,
    /// Table length along x, metres (sets the corner directions).
    pub table_length_m: f64,
    /// Table width along y, metres.
    pub table_width_m: f64,
}

impl Default for CornerRigParams {
    fn default() -> Self {
        Self {
            height_px: 480,
            width_px: 640,
            focal_px: 600.0,
            horizontal_distance_m: 0.8,
            height_above_table_m: 0.6,
            target_in_world: Point3::origin(),
            table_length_m: 1.0,
            table_width_m: 0.8,
        }
    }
}

/// A named camera.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedCamera {
    /// A name, e.g. `corner_0` or `reference`.
    pub name: String,
    /// The camera.
    pub camera: Camera,
}

/// The cameras of a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraRig {
    cameras: Vec<NamedCamera>,
}

/// Pinhole intrinsics with `fx = fy = focal_px` and a centred principal point.
pub fn centred_intrinsics(focal_px: f64, width_px: usize, height_px: usize) -> Result<Intrinsics> {
    Ok(Intrinsics::new(
        focal_px,
        focal_px,
        (width_px as f64 - 1.0) / 2.0,
        (height_px as f64 - 1.0) / 2.0,
        width_px,
        height_px,
    )?)
}

impl CameraRig {
    /// The four corner cameras `corner_0..3` (corners `(+,+)`, `(−,+)`,
    /// `(−,−)`, `(+,−)`). Errors on invalid intrinsics or a degenerate pose.
    ///
    /// ```
    /// use sim_rapier::{CameraRig, CornerRigParams};
    /// let rig = CameraRig::corners(&CornerRigParams::default()).unwrap();
    /// assert_eq!(rig.cameras().len(), 4);
    /// let c = rig.cameras()[0].camera.center_in_world();
    /// assert!((c.z - 0.6).abs() < 1e-12);
    /// ```
    pub fn corners(params: &CornerRigParams) -> Result<Self> {
        let k = centred_intrinsics(params.focal_px, params.width_px, params.height_px)?;
        let (hl, hw) = (params.table_length_m / 2.0, params.table_width_m / 2.0);
        let mut cameras = Vec::with_capacity(4);
        for (i, (sx, sy)) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)].into_iter().enumerate() {
            let theta = f64::atan2(sy * hw, sx * hl);
            let eye = Point3::new(
                params.target_in_world.x + params.horizontal_distance_m * theta.cos(),
                params.target_in_world.y + params.horizontal_distance_m * theta.sin(),
                params.height_above_table_m,
            );
            let camera = Camera::look_at(k, eye, params.target_in_world, Vector3::z())?;
            cameras.push(NamedCamera { name: format!("corner_{i}"), camera });
        }
        Ok(Self { cameras })
    }

    /// A rig with no cameras.
    pub fn empty() -> Self {
        Self { cameras: Vec::new() }
    }

    /// A camera straight above `target_in_world` at `height_m`, looking down,
    /// with image right = world `+x` and image up = world `+y`.
    ///
    /// ```
    /// let k = sim_rapier::centred_intrinsics(600.0, 640, 480).unwrap();
    /// let cam = sim_rapier::CameraRig::top_down(k, [0.0, 0.0, 0.0].into(), 1.2).unwrap();
    /// assert!((cam.center_in_world().z - 1.2).abs() < 1e-12);
    /// ```
    pub fn top_down(intrinsics: Intrinsics, target_in_world: Point3<f64>, height_m: f64) -> Result<Camera> {
        if !target_in_world.iter().all(|c| c.is_finite()) {
            return Err(SimError::InvalidArgument {
                argument: "target",
                reason: format!("{:?} is not finite", target_in_world.coords.as_slice()),
            });
        }
        if !(height_m.is_finite() && height_m > 0.0) {
            return Err(SimError::InvalidArgument {
                argument: "height_m",
                reason: format!("must be positive and finite, got {height_m}"),
            });
        }
        let eye = Point3::new(target_in_world.x, target_in_world.y, target_in_world.z + height_m);
        Ok(Camera::look_at(intrinsics, eye, target_in_world, Vector3::y())?)
    }

    /// Adds a camera under `name`.
    pub fn add(&mut self, name: impl Into<String>, camera: Camera) {
        self.cameras.push(NamedCamera { name: name.into(), camera });
    }

    /// All cameras, corner cameras first.
    pub fn cameras(&self) -> &[NamedCamera] {
        &self.cameras
    }

    /// The camera named `name`.
    pub fn get(&self, name: &str) -> Option<&Camera> {
        self.cameras.iter().find(|c| c.name == name).map(|c| &c.camera)
    }
}
