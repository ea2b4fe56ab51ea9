//! `sensor_msgs/msg/CameraInfo` → pinhole [`Intrinsics`], and undistortion
//! of images taken through a lens with `plumb_bob` or `rational_polynomial`
//! distortion into a pinhole view with the same `K`.
//!
//! With `K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`, a pixel `(u, v)` of the
//! undistorted view has normalised coordinates `x = (u − cx)/fx`,
//! `y = (v − cy)/fy`, `r² = x² + y²`. The lens (OpenCV's model, coefficients
//! `d = (k1, k2, p1, p2, k3[, k4, k5, k6])`) moves it to
//!
//! ```text
//! radial = (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)   (k4..k6 = 0 for plumb_bob)
//! x_d = x · radial + 2 p1 x y + p2 (r² + 2 x²)
//! y_d = y · radial + p1 (r² + 2 y²) + 2 p2 x y
//! ```
//!
//! and the raw image holds it at `(fx x_d + cx, fy y_d + cy)`. Undistortion
//! evaluates that forward model once per output pixel and samples the raw
//! image there (no iteration): depth by the nearest pixel (a z-depth does not
//! change when the pixel it is seen at moves), colour bilinearly; samples
//! outside the raw image are 0 (no reading, black).

use crate::camera::Intrinsics;

use super::messages::CameraInfo;

/// A lens model with its coefficients.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Distortion {
    /// No distortion (empty model or all coefficients 0).
    None,
    /// OpenCV's radial-tangential model; `k4..k6` are 0 for `plumb_bob`.
    RadialTangential {
        /// Radial numerator `k1, k2, k3`.
        k: [f64; 3],
        /// Tangential `p1, p2`.
        p: [f64; 2],
        /// Radial denominator `k4, k5, k6`.
        k_den: [f64; 3],
    },
}

/// A camera's calibration from its `CameraInfo`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// `K` and the image size (of the raw and of the undistorted image).
    pub intrinsics: Intrinsics,
    /// The lens.
    pub distortion: Distortion,
}

impl Calibration {
    /// Reads `k`, `d`, `distortion_model`, `width` and `height`. Errors:
    /// `k[0] = 0` (an uncalibrated camera), binning or a region of interest
    /// (not supported), an unknown model with non-zero coefficients, or
    /// invalid intrinsics.
    ///
    /// ```
    /// use d3fields_core::ros2::calibration::{Calibration, Distortion};
    /// use d3fields_core::ros2::messages::{CameraInfo, Header, RegionOfInterest};
    /// let info = CameraInfo { header: Header::default(), height: 480, width: 640,
    ///     distortion_model: "plumb_bob".into(), d: vec![0.0; 5],
    ///     k: [600.0, 0.0, 319.5, 0.0, 600.0, 239.5, 0.0, 0.0, 1.0], r: [0.0; 9], p: [0.0; 12],
    ///     binning_x: 0, binning_y: 0, roi: RegionOfInterest::default() };
    /// let c = Calibration::from_camera_info(&info).unwrap();
    /// assert_eq!((c.intrinsics.fx, c.distortion), (600.0, Distortion::None));
    /// ```
    pub fn from_camera_info(info: &CameraInfo) -> Result<Self, String> {
        let k = &info.k;
        if k[0] == 0.0 {
            return Err("k[0] = 0: the camera is not calibrated".into());
        }
        if info.binning_x > 1 || info.binning_y > 1 {
            return Err(format!("binning {}×{} is not supported", info.binning_x, info.binning_y));
        }
        let roi = &info.roi;
        let full = (roi.width == 0 || roi.width == info.width) && (roi.height == 0 || roi.height == info.height);
        if roi.x_offset != 0 || roi.y_offset != 0 || !full {
            return Err("a region of interest is not supported".into());
        }
        let intrinsics = Intrinsics::new(k[0], k[4], k[2], k[5], info.width as usize, info.height as usize)
            .map_err(|e| e.to_string())?;
        let d = &info.d;
        if let Some(bad) = d.iter().find(|v| !v.is_finite()) {
            return Err(format!("distortion coefficient {bad} is not finite"));
        }
        let distortion = if d.iter().all(|&v| v == 0.0) {
            Distortion::None
        } else {
            let at = |i: usize| d.get(i).copied().unwrap_or(0.0);
            match info.distortion_model.as_str() {
                "plumb_bob" | "rational_polynomial" => {
                    if info.distortion_model == "plumb_bob" && d.len() > 5 {
                        return Err(format!("plumb_bob takes 5 coefficients, got {}", d.len()));
                    }
                    if d.len() > 8 {
                        return Err(format!("rational_polynomial takes 8 coefficients, got {}", d.len()));
                    }
                    Distortion::RadialTangential {
                        k: [at(0), at(1), at(4)],
                        p: [at(2), at(3)],
                        k_den: [at(5), at(6), at(7)],
                    }
                }
                m => return Err(format!("distortion model `{m}` with non-zero coefficients is not supported")),
            }
        };
        Ok(Self { intrinsics, distortion })
    }

    /// Whether images need undistorting.
    pub fn is_distorted(&self) -> bool {
        self.distortion != Distortion::None
    }

    /// The raw-image pixel `(u_d, v_d)` that undistorted pixel `(u, v)` is
    /// seen at (the forward model of the module docs).
    pub fn distorted_pixel(&self, u: f64, v: f64) -> (f64, f64) {
        let k = &self.intrinsics;
        let (x, y) = ((u - k.cx) / k.fx, (v - k.cy) / k.fy);
        let (xd, yd) = match self.distortion {
            Distortion::None => (x, y),
            Distortion::RadialTangential { k: [k1, k2, k3], p: [p1, p2], k_den: [k4, k5, k6] } => {
                let r2 = x * x + y * y;
                let num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
                let den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6));
                let radial = num / den;
                (
                    x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                    y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
                )
            }
        };
        (k.fx * xd + k.cx, k.fy * yd + k.cy)
    }

    /// The undistorted `H × W` depth image (nearest raw pixel; 0 outside).
    pub fn undistort_depth(&self, raw_m: &[f32]) -> Vec<f32> {
        let (w, h) = (self.intrinsics.width, self.intrinsics.height);
        let mut out = vec![0.0f32; w * h];
        for v in 0..h {
            for u in 0..w {
                let (ud, vd) = self.distorted_pixel(u as f64, v as f64);
                let (ui, vi) = (ud.round(), vd.round());
                if ui >= 0.0 && vi >= 0.0 && (ui as usize) < w && (vi as usize) < h {
                    out[v * w + u] = raw_m.get(vi as usize * w + ui as usize).copied().unwrap_or(0.0);
                }
            }
        }
        out
    }

    /// The undistorted `H × W × 3` colour image (bilinear; black outside).
    pub fn undistort_rgb(&self, raw: &[f32]) -> Vec<f32> {
        let (w, h) = (self.intrinsics.width, self.intrinsics.height);
        let mut out = vec![0.0f32; w * h * 3];
        let px = |x: usize, y: usize, c: usize| raw.get((y * w + x) * 3 + c).copied().unwrap_or(0.0);
        for v in 0..h {
            for u in 0..w {
                let (ud, vd) = self.distorted_pixel(u as f64, v as f64);
                if !(ud >= 0.0 && vd >= 0.0 && ud <= (w - 1) as f64 && vd <= (h - 1) as f64) {
                    continue;
                }
                let (x0, y0) = (ud.floor() as usize, vd.floor() as usize);
                let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
                let (fx, fy) = ((ud - x0 as f64) as f32, (vd - y0 as f64) as f32);
                for c in 0..3 {
                    let top = px(x0, y0, c) * (1.0 - fx) + px(x1, y0, c) * fx;
                    let bottom = px(x0, y1, c) * (1.0 - fx) + px(x1, y1, c) * fx;
                    out[(v * w + u) * 3 + c] = top * (1.0 - fy) + bottom * fy;
                }
            }
        }
        out
    }
}
