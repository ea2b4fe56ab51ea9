//! Parameters of the field.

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
        let d = depth_m as f64;
        depth_m.is_finite() && depth_m > 0.0 && d >= self.min_depth_m && d <= self.max_depth_m
    }
}
