//! A goal given as a region of a reference camera's image: "gather the
//! keypoints here" (the paper's debris-collection task).
//!
//! The region `R` is a set of pixels. `D(q)` is the Euclidean distance, in
//! pixels, from pixel `q` to the nearest pixel of `R` (zero inside), computed
//! exactly for every pixel with the separable squared distance transform of
//! Felzenszwalb and Huttenlocher (2012),
//!
//! ```text
//! D²(u, v) = min_{u'} ( (u − u')² + min_{v'} ( (v − v')² + f(u', v') ) ),   f = 0 on R, ∞ elsewhere,
//! ```
//!
//! and read between pixel centres bilinearly. With `D̄` the same distance
//! from the pixels of `R` to the nearest pixel outside it, the signed
//! distance is `sd = D − D̄` (positive outside, negative inside). The cost of
//! keypoints `s_j` (world frame) seen by the reference camera `π` is
//!
//! ```text
//! c = (1/N) Σ_j max(0, sd(π(s_j)) + m)²    (pixels²)
//! ```
//!
//! With the margin `m = 0` (the default) it is the mean squared distance of
//! the projections to the region, 0 when every keypoint projects into `R`;
//! with `m > 0` ([`GoalRegion::with_margin_px`]) keypoints must lie `m`
//! pixels inside the border to cost nothing — the region eroded by `m` —
//! so points just outside count at least `m²`, not almost nothing.
//!
//! A projection outside the image adds its distance to the image's border to
//! `D` at the nearest border pixel; a point at or behind the camera is
//! projected as if at `z = 1e-4` m (as in [`crate::goal_cost`]), which keeps
//! the cost finite and large.

use nalgebra::Point3;

use crate::camera::Camera;
use crate::error::{Error, Result};

/// A goal region in a reference camera's image.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalRegion {
    camera: Camera,
    inside: Vec<bool>,
    signed_px: Vec<f32>,
    area_px: usize,
    margin_px: f32,
}

/// The squared Euclidean distance (pixels²) from every pixel of a
/// `height × width` row-major image to the nearest `true` pixel of `inside`
/// (`f32::INFINITY` everywhere when no pixel is `true`).
///
/// ```
/// let mut inside = vec![false; 5 * 4];
/// inside[2 * 5 + 1] = true; // row 2, column 1
/// let d2 = d3fields_core::goal_region::squared_distance_transform(&inside, 5, 4);
/// assert_eq!(d2[0], 1.0 + 4.0); // (0, 0): one column, two rows away
/// assert_eq!(d2[2 * 5 + 1], 0.0);
/// ```
pub fn squared_distance_transform(inside: &[bool], width: usize, height: usize) -> Vec<f32> {
    const FAR: f64 = 1e30;
    let mut grid: Vec<f64> = inside.iter().map(|&b| if b { 0.0 } else { FAR }).collect();
    let mut line = vec![0.0; width.max(height)];
    let mut out = vec![0.0; width.max(height)];
    let mut hull_at = vec![0usize; width.max(height)];
    let mut bounds = vec![0.0; width.max(height) + 1];
    // Columns, then rows.
    for u in 0..width {
        for v in 0..height {
            line[v] = grid[v * width + u];
        }
        lower_envelope(&line[..height], &mut out[..height], &mut hull_at, &mut bounds);
        for v in 0..height {
            grid[v * width + u] = out[v];
        }
    }
    for v in 0..height {
        line[..width].copy_from_slice(&grid[v * width..(v + 1) * width]);
        lower_envelope(&line[..width], &mut out[..width], &mut hull_at, &mut bounds);
        grid[v * width..(v + 1) * width].copy_from_slice(&out[..width]);
    }
    grid.into_iter().map(|d| if d >= FAR * 0.5 { f32::INFINITY } else { d as f32 }).collect()
}

/// The 1D transform `out[q] = min_p (q − p)² + f[p]` by the lower envelope
/// of the parabolas rooted at each `p` (`hull_at`, `bounds` are workspace of
/// at least `f.len()` and `f.len() + 1` entries).
fn lower_envelope(f: &[f64], out: &mut [f64], hull_at: &mut [usize], bounds: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0;
    hull_at[0] = 0;
    bounds[0] = f64::NEG_INFINITY;
    bounds[1] = f64::INFINITY;
    for q in 1..n {
        let qf = q as f64;
        loop {
            let p = hull_at[k];
            let pf = p as f64;
            // Where the parabolas rooted at q and at p intersect.
            let s = ((f[q] + qf * qf) - (f[p] + pf * pf)) / (2.0 * (qf - pf));
            if s <= bounds[k] && k > 0 {
                k -= 1;
                continue;
            }
            if s <= bounds[k] {
                // k == 0: q's parabola is below p's everywhere.
                hull_at[0] = q;
                bounds[0] = f64::NEG_INFINITY;
                bounds[1] = f64::INFINITY;
                break;
            }
            k += 1;
            hull_at[k] = q;
            bounds[k] = s;
            bounds[k + 1] = f64::INFINITY;
            break;
        }
    }
    let mut k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        let qf = q as f64;
        while bounds[k + 1] < qf {
            k += 1;
        }
        let p = hull_at[k] as f64;
        *o = (qf - p) * (qf - p) + f[hull_at[k]];
    }
}

impl GoalRegion {
    /// The region of `camera`'s image where `inside` (row-major, `height ×
    /// width` of the camera's intrinsics) is true; at least one pixel must be.
    ///
    /// ```
    /// use d3fields_core::goal_region::GoalRegion;
    /// use d3fields_core::{Camera, Intrinsics};
    /// let cam = Camera::new(Intrinsics::new(100.0, 100.0, 4.5, 3.5, 10, 8)?, nalgebra::Matrix4::identity())?;
    /// let mut inside = vec![false; 80];
    /// inside[3 * 10 + 4] = true;
    /// let region = GoalRegion::new(cam, inside)?;
    /// assert_eq!(region.distance_at([7.0, 3.0]), 3.0);
    /// # Ok::<(), d3fields_core::Error>(())
    /// ```
    pub fn new(camera: Camera, inside: Vec<bool>) -> Result<Self> {
        let (w, h) = (camera.intrinsics().width, camera.intrinsics().height);
        if inside.len() != w * h {
            return Err(Error::Shape {
                location: String::new(),
                argument: "inside",
                expected: format!("[{h}, {w}]"),
                actual: format!("[{}]", inside.len()),
            });
        }
        let area_px = inside.iter().filter(|&&b| b).count();
        if area_px == 0 {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "inside",
                reason: "the region has no pixel".into(),
            });
        }
        let outside: Vec<bool> = inside.iter().map(|b| !b).collect();
        // The whole image is the region: the depth inside is "far".
        let far = (w * w + h * h) as f32;
        let signed_px = squared_distance_transform(&inside, w, h)
            .into_iter()
            .zip(squared_distance_transform(&outside, w, h))
            .map(|(d_out, d_in)| d_out.sqrt() - d_in.min(far * far).sqrt())
            .collect();
        Ok(Self { camera, inside, signed_px, area_px, margin_px: 0.0 })
    }

    /// This region with the cost's margin `m` (pixels, finite, ≥ 0).
    ///
    /// ```
    /// use d3fields_core::goal_region::GoalRegion;
    /// use d3fields_core::{Camera, Intrinsics};
    /// let cam = Camera::new(Intrinsics::new(100.0, 100.0, 4.5, 3.5, 10, 8)?, nalgebra::Matrix4::identity())?;
    /// let region = GoalRegion::new(cam, vec![true; 80])?.with_margin_px(2.0)?;
    /// assert_eq!(region.margin_px(), 2.0);
    /// # Ok::<(), d3fields_core::Error>(())
    /// ```
    pub fn with_margin_px(self, margin_px: f32) -> Result<Self> {
        if !(margin_px >= 0.0 && margin_px.is_finite()) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "margin_px",
                reason: format!("must be finite and ≥ 0, got {margin_px}"),
            });
        }
        Ok(Self { margin_px, ..self })
    }

    /// The cost's margin `m`, pixels.
    pub fn margin_px(&self) -> f32 {
        self.margin_px
    }

    /// The pixels of `camera`'s image whose ray meets the plane `z = height_m`
    /// (world) within `radius_m` of `centre_in_world` (its `x, y`): a disc on
    /// the table as the camera sees it.
    ///
    /// ```
    /// use d3fields_core::goal_region::GoalRegion;
    /// use d3fields_core::{Camera, Intrinsics};
    /// // 1 m above the origin, looking down (camera z = world −z).
    /// let m = nalgebra::Matrix4::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    /// let cam = Camera::new(Intrinsics::new(100.0, 100.0, 49.5, 49.5, 100, 100)?, m)?;
    /// let region = GoalRegion::disc(cam, [0.0, 0.0], 0.1, 0.0)?;
    /// assert!((region.area_px() as f64 - std::f64::consts::PI * 100.0).abs() < 15.0); // radius 10 px
    /// # Ok::<(), d3fields_core::Error>(())
    /// ```
    pub fn disc(camera: Camera, centre_in_world: [f64; 2], radius_m: f64, height_m: f64) -> Result<Self> {
        if !(radius_m > 0.0 && radius_m.is_finite())
            || centre_in_world.iter().chain([&height_m]).any(|v| !v.is_finite())
        {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "radius_m",
                reason: format!("need a finite radius > 0 and a finite centre and height, got {radius_m}"),
            });
        }
        let (w, h) = (camera.intrinsics().width, camera.intrinsics().height);
        let inside = (0..w * h)
            .map(|i| {
                camera
                    .pixel_on_plane_z((i % w) as f64, (i / w) as f64, height_m)
                    .is_some_and(|p| (p.x - centre_in_world[0]).hypot(p.y - centre_in_world[1]) <= radius_m)
            })
            .collect();
        Self::new(camera, inside)
    }

    /// The reference camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The region's pixels (row-major, `height × width`).
    pub fn inside(&self) -> &[bool] {
        &self.inside
    }

    /// Its number of pixels.
    pub fn area_px(&self) -> usize {
        self.area_px
    }

    /// The centroid of its pixels, `(u, v)`.
    pub fn centroid_px(&self) -> [f64; 2] {
        let w = self.camera.intrinsics().width;
        let (mut su, mut sv) = (0.0, 0.0);
        for (i, _) in self.inside.iter().enumerate().filter(|(_, b)| **b) {
            su += (i % w) as f64;
            sv += (i / w) as f64;
        }
        [su / self.area_px as f64, sv / self.area_px as f64]
    }

    /// `D` at pixel position `px`: the distance to the region, 0 inside
    /// (see [`GoalRegion::signed_distance_at`]).
    pub fn distance_at(&self, px: [f32; 2]) -> f32 {
        self.signed_distance_at(px).max(0.0)
    }

    /// `sd = D − D̄` at pixel position `px` (bilinear between pixel centres;
    /// outside the image, `sd` at the nearest border point plus the distance
    /// to it).
    pub fn signed_distance_at(&self, px: [f32; 2]) -> f32 {
        let (w, h) = (self.camera.intrinsics().width, self.camera.intrinsics().height);
        let (u_max, v_max) = ((w - 1) as f32, (h - 1) as f32);
        let (u, v) = (px[0].clamp(0.0, u_max), px[1].clamp(0.0, v_max));
        let beyond = (px[0] - u).hypot(px[1] - v);
        let (u0, v0) = (u.floor() as usize, v.floor() as usize);
        let (u1, v1) = ((u0 + 1).min(w - 1), (v0 + 1).min(h - 1));
        let (a, b) = (u - u0 as f32, v - v0 as f32);
        let d = |uu: usize, vv: usize| self.signed_px[vv * w + uu];
        let inner = (1.0 - b) * ((1.0 - a) * d(u0, v0) + a * d(u1, v0)) + b * ((1.0 - a) * d(u0, v1) + a * d(u1, v1));
        inner + if beyond.is_finite() { beyond } else { f32::MAX.sqrt() }
    }

    /// `π(s)` for a world point, with `z` clamped to ≥ 1e-4 m.
    pub fn project(&self, point_in_world: [f32; 3]) -> [f32; 2] {
        let p = self.camera.to_camera(Point3::new(
            point_in_world[0] as f64,
            point_in_world[1] as f64,
            point_in_world[2] as f64,
        ));
        let k = self.camera.intrinsics();
        let z = p.z.max(1e-4);
        [(k.fx * p.x / z + k.cx) as f32, (k.fy * p.y / z + k.cy) as f32]
    }

    /// The cost `c = (1/N) Σ_j max(0, sd(π(s_j)) + m)²` (pixels²) of
    /// `keypoints_in_world`; every coordinate must be finite, and there must
    /// be at least one point.
    pub fn cost(&self, keypoints_in_world: &[[f32; 3]]) -> Result<f32> {
        check_points(keypoints_in_world)?;
        let sum: f64 = keypoints_in_world
            .iter()
            .map(|&s| ((self.signed_distance_at(self.project(s)) + self.margin_px).max(0.0) as f64).powi(2))
            .sum();
        Ok((sum / keypoints_in_world.len() as f64) as f32)
    }

    /// The fraction of `points_in_world` that project onto a region pixel
    /// (the nearest one to the projection); 0 for no points.
    pub fn fraction_inside(&self, points_in_world: &[[f32; 3]]) -> f32 {
        let (w, h) = (self.camera.intrinsics().width, self.camera.intrinsics().height);
        let inside = points_in_world
            .iter()
            .filter(|&&s| {
                let [u, v] = self.project(s);
                let (u, v) = (u.round(), v.round());
                (0.0..w as f32).contains(&u) && (0.0..h as f32).contains(&v) && self.inside[v as usize * w + u as usize]
            })
            .count();
        inside as f32 / points_in_world.len().max(1) as f32
    }
}

fn check_points(points: &[[f32; 3]]) -> Result<()> {
    if points.is_empty() {
        return Err(Error::Shape {
            location: String::new(),
            argument: "keypoints_in_world",
            expected: "[N ≥ 1, 3]".into(),
            actual: "[0, 3]".into(),
        });
    }
    if let Some(j) = points.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
        return Err(Error::InvalidValue {
            location: format!("point {j}: "),
            argument: "keypoints_in_world",
            reason: "not finite".into(),
        });
    }
    Ok(())
}
