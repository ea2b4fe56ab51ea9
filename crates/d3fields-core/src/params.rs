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
    /// A truncation that grows with the sensor's depth noise (`None`, the
    /// default: μ everywhere, Eq. 3–6 as written).
    pub noise_truncation: Option<NoiseTruncation>,
}

impl Default for FieldParams {
    fn default() -> Self {
        Self {
            mu: 0.02,
            delta: 1e-6,
            depth_interp: DepthInterp::Nearest,
            min_depth_m: 0.0,
            max_depth_m: f64::INFINITY,
            noise_truncation: None,
        }
    }
}

/// A truncation distance that grows with the depth noise of the sensor:
/// view `i`'s term at a point `x` whose depth in that camera is `z` uses
///
/// ```text
/// μ_i(x) = max(μ, k·σ(z)),   σ(z) = sigma_0_m + sigma_per_m2 · z²
/// ```
///
/// in place of μ in Eq. 3–5: the visibility test `d_i > −μ_i`, the clamp of
/// `d_i` to `[−μ_i, μ_i]` and the weight `w_i = exp(min(μ_i − |d_i|, 0)/μ_i)`.
/// σ(z) is the usual structured-light / stereo model, quadratic in depth
/// (Khoshelham & Elberink 2012; [`crate::room::DepthNoise`] uses the same
/// form). Where the noise is well below μ nothing changes; where it is above,
/// a band of ±μ would cut the noisy surface into fragments (neighbouring
/// readings tens of millimetres apart, each with a band of a few), while
/// ±k·σ keeps one sheet through them. `z` is the point's own depth, so μ_i
/// is smooth in `x` and the backward pass differentiates it.
///
/// ```
/// use d3fields_core::NoiseTruncation;
/// let n = NoiseTruncation::default();
/// assert_eq!(n.mu_at(0.012, 1.0), 0.012); // 3 · 1 mm < 12 mm
/// assert!((n.mu_at(0.012, 10.0) - 3.0 * (0.0005 + 0.05)).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseTruncation {
    /// Multiple `k` of σ(z).
    pub k: f64,
    /// σ at zero depth, metres.
    pub sigma_0_m: f64,
    /// Growth of σ with the squared depth, metres per square metre.
    pub sigma_per_m2: f64,
}

impl Default for NoiseTruncation {
    /// `k = 3` with σ(z) = 0.5 mm + 0.5 mm·z² (a PrimeSense-class sensor; the
    /// room scene's own model).
    fn default() -> Self {
        Self { k: 3.0, sigma_0_m: 0.0005, sigma_per_m2: 0.0005 }
    }
}

impl NoiseTruncation {
    /// μ_i at depth `z_m` for the base truncation `mu_m`.
    pub fn mu_at(&self, mu_m: f64, z_m: f64) -> f64 {
        mu_m.max(self.k * (self.sigma_0_m + self.sigma_per_m2 * z_m * z_m))
    }

    /// An error naming the field unless `k`, `sigma_0_m` and `sigma_per_m2`
    /// are finite and ≥ 0.
    pub(crate) fn validate(&self) -> Result<()> {
        for (argument, v) in [
            ("noise_truncation.k", self.k),
            ("noise_truncation.sigma_0_m", self.sigma_0_m),
            ("noise_truncation.sigma_per_m2", self.sigma_per_m2),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::InvalidValue {
                    location: String::new(),
                    argument,
                    reason: format!("must be finite and ≥ 0, got {v}"),
                });
            }
        }
        Ok(())
    }
}

impl FieldParams {
    /// The truncation μ_i of a view's term at a point of depth `z_m` in that
    /// camera: μ, or [`NoiseTruncation::mu_at`].
    pub fn mu_at(&self, z_m: f64) -> f64 {
        match &self.noise_truncation {
            Some(n) => n.mu_at(self.mu, z_m),
            None => self.mu,
        }
    }

    /// How far behind a reading at depth `depth_m` the field still sees it:
    /// the largest `b` such that a point at depth `depth_m + b` has
    /// `d_i = −b > −μ_i`. μ for a fixed truncation; with a noise truncation
    /// the root of `z − k·σ(z) = depth_m` (`z − μ_i(z)` increases up to
    /// `z = 1/(2·k·sigma_per_m2)`), or +∞ past the depth where the band
    /// outgrows the depth itself.
    ///
    /// ```
    /// use d3fields_core::{FieldParams, NoiseTruncation};
    /// let p = FieldParams { mu: 0.012, noise_truncation: Some(NoiseTruncation::default()), ..Default::default() };
    /// let (z, b) = (10.0, p.band_behind_m(10.0));
    /// assert!((b - p.mu_at(z + b)).abs() < 1e-9);
    /// assert_eq!(FieldParams::default().band_behind_m(10.0), 0.02);
    /// ```
    pub fn band_behind_m(&self, depth_m: f64) -> f64 {
        let Some(n) = &self.noise_truncation else { return self.mu };
        let (a, c) = (n.k * n.sigma_0_m, n.k * n.sigma_per_m2);
        let disc = 1.0 - 4.0 * c * (a + depth_m);
        if disc < 0.0 {
            return f64::INFINITY;
        }
        // z = (1 − √disc)/(2c), written without the cancellation for small c.
        let z = 2.0 * (a + depth_m) / (1.0 + disc.sqrt());
        self.mu.max(z - depth_m)
    }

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
