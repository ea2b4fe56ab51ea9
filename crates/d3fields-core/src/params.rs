//! Parameters of the field.

use crate::error::{Error, Result};

/// How the depth image is read at a projected pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DepthInterp {
    /// The pixel whose centre is closest (round half up). The default, as in
    /// the reference implementation: bilinear depth mixes foreground and
    /// background at object edges.
    #[default]
    Nearest,
    /// Bilinear between the four neighbouring pixel centres; no reading if any
    /// of the four has none.
    Bilinear,
}

/// Parameters of the fused field (paper Eq. 3–6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldParams {
    /// Truncation distance μ, metres.
    pub mu: f64,
    /// Denominator regulariser δ.
    pub delta: f64,
    /// Depth lookup.
    pub depth_interp: DepthInterp,
    /// Readings nearer than this are "no reading", metres (default 0: none dropped).
    pub min_depth_m: f64,
    /// Readings farther than this are "no reading", metres (default +∞: none
    /// dropped; Open3D's `depth_max`). A sensor's far readings are its noisiest
    /// and, for [`crate::Bounds::from_views`], set the size of the scene.
    pub max_depth_m: f64,
}

impl Default for FieldParams {
    fn default() -> Self {
        Self { mu: 0.02, delta: 1e-6, depth_interp: DepthInterp::Nearest, min_depth_m: 0.0, max_depth_m: f64::INFINITY }
    }
}

impl FieldParams {
    /// Whether `depth_m` counts as a reading: finite, positive and within
    /// `[min_depth_m, max_depth_m]`.
    #[inline]
    pub fn is_reading(&self, depth_m: f32) -> bool {
        is_reading_in(depth_m, self.min_depth_m, self.max_depth_m)
    }
}

/// Whether `depth_m` is a reading within `[min_depth_m, max_depth_m]`.
#[inline]
pub(crate) fn is_reading_in(depth_m: f32, min_depth_m: f64, max_depth_m: f64) -> bool {
    let d = f64::from(depth_m);
    depth_m.is_finite() && depth_m > 0.0 && d >= min_depth_m && d <= max_depth_m
}

/// An error naming `max_depth_m` unless `0 ≤ min_depth_m < max_depth_m`
/// (`max_depth_m` may be +∞).
pub(crate) fn check_depth_range(min_depth_m: f64, max_depth_m: f64) -> Result<()> {
    if min_depth_m.is_finite() && min_depth_m >= 0.0 && !max_depth_m.is_nan() && max_depth_m > min_depth_m {
        return Ok(());
    }
    Err(Error::InvalidValue {
        location: String::new(),
        argument: "max_depth_m",
        reason: format!("the depth range needs 0 ≤ min_depth_m < max_depth_m, got [{min_depth_m}, {max_depth_m}]"),
    })
}
