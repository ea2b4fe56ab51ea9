//! Noise-aware smoothing of a depth image: each reading whose expected noise
//! σ(z) exceeds a target is replaced by a local plane fitted to its
//! neighbours on the same surface, over a window that grows with σ(z).
//!
//! A single frame's per-pixel noise cannot be averaged by the field (one
//! reading per ray); a truncation that grows with σ(z)
//! ([`crate::NoiseTruncation`]) keeps one sheet through the noise but that
//! sheet still follows it, ±σ(z) (about ±50 mm at 10 m for a PrimeSense-class
//! sensor). Averaging `n` independent readings of the same plane divides σ by
//! `√n`, so a reading at depth `z` is fitted over the `(2r + 1)²` window with
//!
//! ```text
//! σ(z) = sigma_0_m + sigma_per_m2 · z²
//! r(z) = min(max_radius_px, ⌈(σ(z)/target_sigma_m − 1)/2⌉)     (0 where σ(z) ≤ target)
//! ```
//!
//! The fit is of the inverse depth `q = 1/z`, which is exactly linear in the
//! pixel coordinates on a plane (`q(u, v) = a + b·Δu + c·Δv` for a pinhole
//! camera), by least squares; the smoothed depth is `1/a`. It takes two
//! passes. The first fits the neighbours whose depth is within
//! `gate_k · √2 · σ(z)` of the centre's (the difference of two readings of
//! one surface has standard deviation `√2·σ`), so readings of another surface
//! across a depth edge are left out; on a floor seen at grazing incidence
//! that keeps only the few rows nearest in depth, and a plane (unlike a mean)
//! is unbiased whichever neighbours are kept. The second refits the
//! neighbours within `gate_k · σ` of the first plane, which there are all the
//! window's rows. With fewer than six neighbours in a pass, or a degenerate
//! set (one row), or a fit beyond the first gate, the reading is kept as it
//! is. Pixels without a reading stay without one.
//!
//! This changes the data the field sees (Eq. 3–6 are then evaluated on the
//! smoothed depth); it is off unless asked for (`reconstruct --smooth-depth`).
//! Where σ(z) is below the target, as on a tabletop at 1 m, no reading
//! changes.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::view::View;

/// The largest window radius [`DepthSmoothing`] accepts, pixels.
pub const MAX_RADIUS_PX: usize = 32;

/// Parameters of [`DepthSmoothing::smooth`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthSmoothing {
    /// σ at zero depth, metres.
    pub sigma_0_m: f64,
    /// Growth of σ with the squared depth, metres per square metre.
    pub sigma_per_m2: f64,
    /// The σ a smoothed reading aims for, metres.
    pub target_sigma_m: f64,
    /// The largest window radius, pixels (at most [`MAX_RADIUS_PX`]).
    pub max_radius_px: usize,
    /// Neighbours within `gate_k · √2 · σ(z)` of the centre's depth are fitted.
    pub gate_k: f64,
}

impl Default for DepthSmoothing {
    /// The sensor model of [`crate::NoiseTruncation::default`] (0.5 mm +
    /// 0.5 mm·z²), a 4 mm target, windows up to 13 × 13, a 3σ gate.
    fn default() -> Self {
        let n = crate::NoiseTruncation::default();
        Self {
            sigma_0_m: n.sigma_0_m,
            sigma_per_m2: n.sigma_per_m2,
            target_sigma_m: 0.004,
            max_radius_px: 6,
            gate_k: 3.0,
        }
    }
}

impl DepthSmoothing {
    /// σ(z), metres.
    pub fn sigma_m(&self, z_m: f64) -> f64 {
        self.sigma_0_m + self.sigma_per_m2 * z_m * z_m
    }

    /// The window radius `r(z)` of a reading at depth `z_m`, pixels.
    ///
    /// ```
    /// use d3fields_core::depth_smoothing::DepthSmoothing;
    /// let s = DepthSmoothing::default();
    /// assert_eq!(s.radius_px(1.0), 0); // σ = 1 mm: kept
    /// assert_eq!(s.radius_px(5.0), 2); // σ = 13 mm: 5 × 5
    /// assert_eq!(s.radius_px(10.0), 6); // σ = 50.5 mm: capped at 13 × 13
    /// ```
    pub fn radius_px(&self, z_m: f64) -> usize {
        let ratio = self.sigma_m(z_m) / self.target_sigma_m;
        // NaN (a non-finite depth) also lands here.
        if ratio.partial_cmp(&1.0) != Some(std::cmp::Ordering::Greater) {
            return 0;
        }
        (((ratio - 1.0) / 2.0).ceil() as usize).min(self.max_radius_px)
    }

    fn validate(&self) -> Result<()> {
        let checks = [
            ("sigma_0_m", self.sigma_0_m.is_finite() && self.sigma_0_m >= 0.0, self.sigma_0_m),
            ("sigma_per_m2", self.sigma_per_m2.is_finite() && self.sigma_per_m2 >= 0.0, self.sigma_per_m2),
            ("target_sigma_m", self.target_sigma_m.is_finite() && self.target_sigma_m > 0.0, self.target_sigma_m),
            ("gate_k", self.gate_k.is_finite() && self.gate_k > 0.0, self.gate_k),
        ];
        for (argument, ok, v) in checks {
            if !ok {
                return Err(Error::InvalidValue {
                    location: String::new(),
                    argument,
                    reason: format!(
                        "must be finite and {}, got {v}",
                        if argument.starts_with("sigma") { "≥ 0" } else { "> 0" }
                    ),
                });
            }
        }
        if self.max_radius_px > MAX_RADIUS_PX {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "max_radius_px",
                reason: format!("at most {MAX_RADIUS_PX}, got {}", self.max_radius_px),
            });
        }
        Ok(())
    }

    /// The smoothed `height × width` depth image (row-major metres; 0 or
    /// non-finite = no reading, kept as it is). Errors if the sizes disagree
    /// or a parameter is out of range.
    ///
    /// ```
    /// use d3fields_core::depth_smoothing::DepthSmoothing;
    /// // A fronto-parallel wall at 10 m with ±5 cm alternating noise.
    /// let (w, h) = (32, 24);
    /// let depth: Vec<f32> = (0..w * h).map(|i| if (i % w + i / w) % 2 == 0 { 10.05 } else { 9.95 }).collect();
    /// let smooth = DepthSmoothing::default().smooth(&depth, w, h).unwrap();
    /// assert!((smooth[12 * w + 16] - 10.0).abs() < 0.005);
    /// ```
    pub fn smooth(&self, depth_m: &[f32], width: usize, height: usize) -> Result<Vec<f32>> {
        self.validate()?;
        if width.checked_mul(height) != Some(depth_m.len()) {
            return Err(Error::Shape {
                location: String::new(),
                argument: "depth",
                expected: format!("[{height}, {width}]"),
                actual: format!("{} elements", depth_m.len()),
            });
        }
        let reading = |z: f32| z.is_finite() && z > 0.0;
        let mut out = depth_m.to_vec();
        out.par_chunks_mut(width.max(1)).enumerate().for_each(|(row, out_row)| {
            for (col, out) in out_row.iter_mut().enumerate() {
                let z0 = depth_m[row * width + col];
                if !reading(z0) {
                    continue;
                }
                let r = self.radius_px(f64::from(z0)) as isize;
                if r == 0 {
                    continue;
                }
                let gate = self.gate_k * std::f64::consts::SQRT_2 * self.sigma_m(f64::from(z0));
                let window = Window {
                    depth_m,
                    width,
                    row,
                    col,
                    rows: (row as isize - r).max(0) as usize..=(row as isize + r).min(height as isize - 1) as usize,
                    cols: (col as isize - r).max(0) as usize..=(col as isize + r).min(width as isize - 1) as usize,
                };
                // Pass 1: the neighbours near the centre's depth. Pass 2: those
                // near the first plane, which on a steep (grazing) plane are
                // many more rows than pass 1 kept.
                let Some(first) = window.fit(|_, _, z| (z - f64::from(z0)).abs() <= gate) else { continue };
                let Some(plane) = window.fit(|du, dv, z| {
                    let z_plane = 1.0 / first.at(du, dv);
                    z_plane > 0.0 && (z - z_plane).abs() <= self.gate_k * self.sigma_m(z_plane)
                }) else {
                    continue;
                };
                let z = 1.0 / plane.at(0.0, 0.0);
                // A fit beyond the gate is not this surface's: keep the reading.
                if z.is_finite() && z > 0.0 && (z - f64::from(z0)).abs() <= gate {
                    *out = z as f32;
                }
            }
        });
        Ok(out)
    }

    /// `view` with its depth smoothed ([`DepthSmoothing::smooth`]); the
    /// camera, descriptors, masks and colour are shared.
    pub fn apply(&self, view: &View) -> Result<View> {
        let k = view.camera().intrinsics();
        view.with_depth_m(self.smooth(view.depth_m(), k.width, k.height)?)
    }
}

/// The neighbourhood of pixel `(row, col)` in a depth image.
struct Window<'a> {
    depth_m: &'a [f32],
    width: usize,
    row: usize,
    col: usize,
    rows: std::ops::RangeInclusive<usize>,
    cols: std::ops::RangeInclusive<usize>,
}

/// `q(Δu, Δv) = a + b·Δu + c·Δv`, the inverse depth of a plane.
#[derive(Clone, Copy)]
struct Plane {
    a: f64,
    b: f64,
    c: f64,
}

impl Plane {
    fn at(&self, du: f64, dv: f64) -> f64 {
        self.a + self.b * du + self.c * dv
    }
}

impl Window<'_> {
    /// The least-squares plane of the inverse depths of the readings that
    /// `keep(Δu, Δv, z)` accepts; `None` with fewer than six or a degenerate set.
    fn fit(&self, keep: impl Fn(f64, f64, f64) -> bool) -> Option<Plane> {
        // Normal equations of q = a + b·du + c·dv.
        let mut m = [[0.0f64; 3]; 3];
        let mut rhs = [0.0f64; 3];
        for rr in self.rows.clone() {
            let line = &self.depth_m[rr * self.width..(rr + 1) * self.width];
            let dv = rr as f64 - self.row as f64;
            for cc in self.cols.clone() {
                let z = line[cc];
                let du = cc as f64 - self.col as f64;
                if !(z.is_finite() && z > 0.0 && keep(du, dv, f64::from(z))) {
                    continue;
                }
                let x = [1.0, du, dv];
                let q = 1.0 / f64::from(z);
                for i in 0..3 {
                    for j in 0..3 {
                        m[i][j] += x[i] * x[j];
                    }
                    rhs[i] += x[i] * q;
                }
            }
        }
        if m[0][0] < 6.0 {
            return None;
        }
        solve3(m, rhs).map(|[a, b, c]| Plane { a, b, c })
    }
}

/// The solution of the symmetric 3 × 3 system `m x = b` (Cramer's rule),
/// or `None` if `m` is near singular (the neighbours on one line).
fn solve3(m: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det3 = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let det = det3(m);
    // Scale: n·Σdu²·Σdv² for a full window; a line of neighbours gives 0.
    let scale = m[0][0] * m[1][1] * m[2][2];
    if !(det.abs() > 1e-9 * scale && scale > 0.0) {
        return None;
    }
    Some(std::array::from_fn(|k| {
        let mut mk = m;
        for (row, &bi) in mk.iter_mut().zip(&b) {
            row[k] = bi;
        }
        det3(mk) / det
    }))
}
