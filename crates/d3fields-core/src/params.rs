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
}

impl Default for FieldParams {
    fn default() -> Self {
        Self { mu: 0.02, delta: 1e-6, depth_interp: DepthInterp::Nearest }
    }
}
