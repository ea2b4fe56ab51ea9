//! Pinhole cameras in the OpenCV optical frame.
//!
//! A point `x_w` in the world frame maps to the camera frame by the rigid
//! world→camera transform `T = [R | t]`: `x_c = R x_w + t`. The optical frame
//! has x right, y down and z forward, so a point in front of the camera has
//! `z_c > 0`, and projects to the pixel
//!
//! ```text
//! u = fx · x_c / z_c + cx,    v = fy · y_c / z_c + cy,
//! ```
//!
//! with pixel centres at integer coordinates: pixel `(u, v) = (0, 0)` covers
//! `[-0.5, 0.5)²`.

use nalgebra::{Matrix3, Matrix4, Point3, Rotation3, Vector3, Vector4};

use crate::error::{Error, Result};

/// Pinhole intrinsics and the image size they belong to, in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels (pixel centres at integers).
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Image width W, pixels.
    pub width: usize,
    /// Image height H, pixels.
    pub height: usize,
}

impl Intrinsics {
    /// Validated intrinsics: focal lengths positive and finite, principal
    /// point finite, image size non-zero.
    ///
    /// ```
    /// use d3fields_core::Intrinsics;
    /// let k = Intrinsics::new(600.0, 600.0, 319.5, 239.5, 640, 480).unwrap();
    /// assert_eq!(k.width, 640);
    /// assert!(Intrinsics::new(0.0, 600.0, 319.5, 239.5, 640, 480).is_err());
    /// // More than `limits::MAX_IMAGE_PIXELS` (8192 × 8192) pixels:
    /// assert!(Intrinsics::new(600.0, 600.0, 8191.5, 8191.5, 16384, 16384).is_err());
    /// ```
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, width: usize, height: usize) -> Result<Self> {
        for (name, value) in [("fx", fx), ("fy", fy)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::InvalidIntrinsics { name, value, expected: "a positive finite focal length" });
            }
        }
        for (name, value) in [("cx", cx), ("cy", cy)] {
            if !value.is_finite() {
                return Err(Error::InvalidIntrinsics { name, value, expected: "a finite principal point" });
            }
        }
        for (name, value) in [("width", width), ("height", height)] {
            if value == 0 || value > (1 << 24) {
                return Err(Error::InvalidIntrinsics {
                    name,
                    value: value as f64,
                    expected: "an image size in 1..=2^24",
                });
            }
        }
        crate::limits::check_count(
            "width × height",
            width * height,
            crate::limits::MAX_IMAGE_PIXELS,
            "MAX_IMAGE_PIXELS = 8192 × 8192",
        )?;
        Ok(Self { fx, fy, cx, cy, width, height })
    }

    /// The 3×3 matrix `K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`.
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }
}

/// A calibrated camera: intrinsics and the rigid world→camera transform.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    intrinsics: Intrinsics,
    world_to_camera: Matrix4<f64>,
}

impl Camera {
    /// A camera from intrinsics and a 4×4 world→camera transform whose
    /// rotation block is orthonormal with determinant +1 (within 1e-4), last
    /// row `[0, 0, 0, 1]`, and all entries finite.
    ///
    /// ```
    /// use d3fields_core::{Camera, Intrinsics};
    /// use nalgebra::Matrix4;
    /// let k = Intrinsics::new(600.0, 600.0, 319.5, 239.5, 640, 480).unwrap();
    /// let cam = Camera::new(k, Matrix4::identity()).unwrap();
    /// let (u, v, z) = cam.project([0.0, 0.0, 2.0].into());
    /// assert_eq!((u, v, z), (319.5, 239.5, 2.0));
    /// ```
    pub fn new(intrinsics: Intrinsics, world_to_camera: Matrix4<f64>) -> Result<Self> {
        validate_rigid(&world_to_camera, "world_to_camera")?;
        Ok(Self { intrinsics, world_to_camera })
    }

    /// A camera at `eye` (world frame, metres) looking at `target`, with the
    /// image's "up" (−y of the optical frame) as close to `up` as possible.
    ///
    /// ```
    /// use d3fields_core::{Camera, Intrinsics};
    /// let k = Intrinsics::new(600.0, 600.0, 319.5, 239.5, 640, 480).unwrap();
    /// let cam = Camera::look_at(k, [0.8, 0.0, 0.6].into(), [0.0, 0.0, 0.0].into(), [0.0, 0.0, 1.0].into()).unwrap();
    /// let (u, v, _) = cam.project([0.0, 0.0, 0.0].into());
    /// assert!((u - 319.5).abs() < 1e-9 && (v - 239.5).abs() < 1e-9);
    /// ```
    pub fn look_at(intrinsics: Intrinsics, eye: Point3<f64>, target: Point3<f64>, up: Vector3<f64>) -> Result<Self> {
        for (argument, v) in [("eye", eye.coords), ("target", target.coords), ("up", up)] {
            if !v.iter().all(|c| c.is_finite()) {
                return Err(Error::InvalidPose {
                    argument,
                    reason: format!("{argument} {:?} is not finite", v.as_slice()),
                });
            }
        }
        // Huge vectors are scaled down by their largest component first, so
        // that the norms below cannot overflow (ordinary ones are left as
        // they are: bit-identical poses).
        let unit_scale = |v: Vector3<f64>| {
            let m = v.amax();
            if m > 1e100 && m.is_finite() { v / m } else { v }
        };
        let (forward, up) = (unit_scale(target - eye), unit_scale(up));
        let z = forward
            .try_normalize(1e-12)
            .ok_or_else(|| Error::InvalidPose { argument: "target", reason: "target coincides with eye".into() })?;
        let x = z.cross(&up).try_normalize(1e-9).ok_or_else(|| Error::InvalidPose {
            argument: "up",
            reason: "up is parallel to the viewing direction".into(),
        })?;
        let y = z.cross(&x);
        // Rows of R are the camera axes expressed in the world frame.
        let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        let t = -(r * eye.coords);
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
        if !m.iter().all(|v| v.is_finite()) {
            return Err(Error::InvalidPose { argument: "eye", reason: "eye and target give a non-finite pose".into() });
        }
        Self::new(intrinsics, m)
    }

    /// The intrinsics.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.intrinsics
    }

    /// The 4×4 world→camera transform.
    pub fn world_to_camera(&self) -> &Matrix4<f64> {
        &self.world_to_camera
    }

    /// The 4×4 camera→world transform (the camera's pose in the world).
    pub fn camera_to_world(&self) -> Matrix4<f64> {
        let r = self.rotation();
        let t = self.translation();
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r.transpose());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&(-(r.transpose() * t)));
        m
    }

    /// Rotation block `R` of the world→camera transform.
    pub fn rotation(&self) -> Matrix3<f64> {
        self.world_to_camera.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// Translation `t` of the world→camera transform.
    pub fn translation(&self) -> Vector3<f64> {
        self.world_to_camera.fixed_view::<3, 1>(0, 3).into_owned()
    }

    /// The camera centre in the world frame, metres.
    pub fn center_in_world(&self) -> Point3<f64> {
        Point3::from(-(self.rotation().transpose() * self.translation()))
    }

    /// Transforms a world point into the camera frame.
    pub fn to_camera(&self, point_in_world: Point3<f64>) -> Point3<f64> {
        Point3::from(self.rotation() * point_in_world.coords + self.translation())
    }

    /// Projects a world point: `(u, v, z_c)`. `u, v` are meaningful only when
    /// `z_c > 0`.
    pub fn project(&self, point_in_world: Point3<f64>) -> (f64, f64, f64) {
        let p = self.to_camera(point_in_world);
        let k = &self.intrinsics;
        (k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy, p.z)
    }

    /// Back-projection: the world point `(u, v)` shows at z-depth `z`,
    ///
    /// ```text
    /// X_w = T_cw · ( z (u − cx) / fx,  z (v − cy) / fy,  z,  1 ),
    /// ```
    ///
    /// with `T_cw` the camera→world transform, computed once here so the
    /// returned function serves a whole depth image.
    ///
    /// ```
    /// use d3fields_core::{Camera, Intrinsics};
    /// let k = Intrinsics::new(500.0, 480.0, 320.0, 240.0, 640, 480)?;
    /// let cam = Camera::look_at(k, [0.6, -0.4, 0.5].into(), [0.0, 0.0, 0.0].into(), [0.0, 0.0, 1.0].into())?;
    /// let p = nalgebra::Point3::new(0.05, -0.02, 0.03);
    /// let (u, v, z) = cam.project(p);
    /// assert!((cam.pixel_to_world()(u, v, z) - p).norm() < 1e-12);
    /// # Ok::<(), d3fields_core::Error>(())
    /// ```
    pub fn pixel_to_world(&self) -> impl Fn(f64, f64, f64) -> Point3<f64> + use<> {
        let k = self.intrinsics;
        let camera_to_world = self.camera_to_world();
        move |u, v, z| {
            let p = camera_to_world * Vector4::new((u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z, 1.0);
            Point3::new(p.x, p.y, p.z)
        }
    }

    /// Where the ray through pixel `(u, v)` meets the plane `z = z_m` (world
    /// frame), if it does in front of the camera.
    ///
    /// ```
    /// use d3fields_core::{Camera, Intrinsics};
    /// // 1 m above the origin, looking down.
    /// let m = nalgebra::Matrix4::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    /// let cam = Camera::new(Intrinsics::new(100.0, 100.0, 50.0, 50.0, 100, 100)?, m)?;
    /// let p = cam.pixel_on_plane_z(60.0, 50.0, 0.0).unwrap();
    /// assert!((p.x - 0.1).abs() < 1e-12 && p.y.abs() < 1e-12 && p.z == 0.0);
    /// assert!(cam.pixel_on_plane_z(60.0, 50.0, 2.0).is_none()); // behind the camera
    /// # Ok::<(), d3fields_core::Error>(())
    /// ```
    pub fn pixel_on_plane_z(&self, u: f64, v: f64, z_m: f64) -> Option<Point3<f64>> {
        let k = &self.intrinsics;
        let dir_cam = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
        let cam_to_world = self.camera_to_world();
        let dir = cam_to_world.fixed_view::<3, 3>(0, 0) * dir_cam;
        let origin = Vector3::new(cam_to_world[(0, 3)], cam_to_world[(1, 3)], cam_to_world[(2, 3)]);
        if dir.z.abs() < 1e-12 {
            return None;
        }
        let s = (z_m - origin.z) / dir.z;
        (s > 0.0).then(|| Point3::new(origin.x + s * dir.x, origin.y + s * dir.y, z_m))
    }

    /// The direction (unit, world frame) of the ray through pixel `(u, v)`,
    /// and the factor `s` such that a point at z-depth `z` along it lies at
    /// distance `z · s` from the camera centre.
    pub fn pixel_ray_in_world(&self, u: f64, v: f64) -> (Vector3<f64>, f64) {
        let k = &self.intrinsics;
        let d_cam = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
        let s = d_cam.norm();
        (self.rotation().transpose() * (d_cam / s), s)
    }
}

/// Checks that a 4×4 matrix is a finite rigid transform with an orthonormal,
/// right-handed rotation block (within 1e-4) and last row `[0, 0, 0, 1]`.
pub fn validate_rigid(m: &Matrix4<f64>, argument: &'static str) -> Result<()> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(Error::InvalidPose { argument, reason: "non-finite entries".into() });
    }
    let last = m.fixed_view::<1, 4>(3, 0);
    if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-9 {
        return Err(Error::InvalidPose { argument, reason: format!("last row must be [0, 0, 0, 1], got {last}") });
    }
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    if err > 1e-4 {
        return Err(Error::InvalidPose {
            argument,
            reason: format!("rotation block is not orthonormal (max |RᵀR − I| = {err:.2e})"),
        });
    }
    if r.determinant() < 0.0 {
        return Err(Error::InvalidPose { argument, reason: "rotation block is a reflection (det < 0)".into() });
    }
    Ok(())
}

/// A rigid transform from a rotation and a translation (convenience for tests
/// and scene construction).
pub fn rigid_from_parts(rotation: &Rotation3<f64>, translation: &Vector3<f64>) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(rotation.matrix());
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(translation);
    m
}
