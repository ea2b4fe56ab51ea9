//! A seeded **error model** for the synthetic descriptors, so that they are
//! only approximately right, like DINOv2 features. It is off by default
//! ([`DescriptorRealism::exact`]); every knob has its own field, and
//! [`DescriptorRealism::at_level`] sets all five together from one number.
//!
//! With `f(cat, u)` the exact descriptor of [`crate::descriptors`] at
//! canonical coordinates `u`, a surface sample of instance `i` seen by view
//! `v` (camera and frame) contributes
//!
//! ```text
//! f̃(u) = (1 − s) · f(cat, Wᵢ(u)) + s · f(cat, Wᵢ(M u)) + n · √2 · Vᵥ,ᵢ(Wᵢ(u))
//! Wᵢ(u) = u + a · wᵢ(u)
//! ```
//!
//! to its cell, which pools the samples of a window `p` cells wide
//! (`p = 1`: the cell itself), and each cell that saw a surface gets
//! `ε ~ N(0, (c · √2 / √C)² I)` added. The knobs:
//!
//! - **instance deviation `a`** ([`DescriptorRealism::instance_deviation`]):
//!   `wᵢ` is a smooth random field `R³ → R³`, seeded per instance (scene
//!   seed, instance label), of unit RMS per axis, so two instances match
//!   only up to about `a` half extents;
//! - **symmetric ambiguity `s`** ([`DescriptorRealism::symmetry_mix`],
//!   at most ½): `M` mirrors `u` across the category's symmetry plane (see
//!   [`mirror_axis`]), so left mixes with right;
//! - **view noise `n`** ([`DescriptorRealism::view_noise`]): `Vᵥ,ᵢ` is a
//!   smooth random field `R³ → R^C` of unit RMS norm, drawn anew for each
//!   camera pose, frame (the scene's step count) and instance;
//! - **patch footprint `p`** ([`DescriptorRealism::patch_footprint_cells`],
//!   ≥ 1): a token sees more than its own patch, and its window bleeds
//!   across object boundaries into the background and other objects;
//! - **channel noise `c`** ([`DescriptorRealism::channel_noise`]): i.i.d.
//!   per channel and cell.
//!
//! Amplitudes `n` and `c` are relative to the exact descriptor's norm √2
//! (unit category code plus unit Fourier half). A smooth field is
//! `g(x) = Σⱼ Aⱼ sin(2π ωⱼ·x + φⱼ)` over `J` modes with Gaussian
//! frequencies `ωⱼ` (about one cycle over the object) and Gaussian gains
//! `Aⱼ` scaled for unit RMS (`E sin² = ½`).

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Result, SimError};
use crate::objects::Category;

/// Level of the named setting `dinov2-like` (see [`DescriptorRealism::at_level`]).
pub const DINOV2_LIKE_LEVEL: f64 = 1.0;
/// Level of the named setting `harsh`.
pub const HARSH_LEVEL: f64 = 1.16;
/// The largest accepted level.
pub const MAX_REALISM_LEVEL: f64 = 4.0;
/// The names [`DescriptorRealism::named`] accepts besides a number.
pub const REALISM_LEVEL_NAMES: [&str; 3] = ["exact", "dinov2-like", "harsh"];

/// The knobs at level 1 (see [`DescriptorRealism::at_level`]).
const UNIT_LEVEL: Knobs = Knobs {
    instance_deviation: 0.08,
    symmetry_mix: 0.35,
    view_noise: 0.45,
    patch_footprint_cells: 1.5,
    channel_noise: 0.35,
};

/// Modes of the instance warp and of the view noise.
const FIELD_MODES: usize = 4;
/// Standard deviation of the fields' frequencies, cycles per unit of `u`.
const FIELD_FREQUENCY_SCALE: f64 = 0.5;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Knobs {
    instance_deviation: f64,
    symmetry_mix: f64,
    view_noise: f64,
    patch_footprint_cells: f64,
    channel_noise: f64,
}

/// How far the rendered descriptors are from the exact synthetic ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DescriptorRealism {
    /// Instance deviation `a`, in half extents (0 = instances match exactly; ≤ 1).
    pub instance_deviation: f64,
    /// Symmetric ambiguity `s` ∈ \[0, ½\]: the weight of the mirror point's descriptor.
    pub symmetry_mix: f64,
    /// View noise `n` ≥ 0 (≤ 10), relative to the descriptor's norm.
    pub view_noise: f64,
    /// Pooling window side in cells `p` ∈ \[1, 8\] (1 = the cell's own pixels).
    pub patch_footprint_cells: f64,
    /// Channel noise `c` ≥ 0 (≤ 10), relative to the descriptor's norm.
    pub channel_noise: f64,
    /// Seed of every random choice of the model (mixed with the scene
    /// seed, the instance, the camera and the frame).
    pub seed: u64,
}

impl Default for DescriptorRealism {
    fn default() -> Self {
        Self::exact()
    }
}

impl DescriptorRealism {
    /// No error: the renderer's exact synthetic descriptors.
    ///
    /// ```
    /// let exact = sim_rapier::DescriptorRealism::exact();
    /// assert!(exact.is_exact());
    /// ```
    pub fn exact() -> Self {
        Self {
            instance_deviation: 0.0,
            symmetry_mix: 0.0,
            view_noise: 0.0,
            patch_footprint_cells: 1.0,
            channel_noise: 0.0,
            seed: 0x5EA1_1535,
        }
    }

    /// All knobs together: level 0 is exact, [`DINOV2_LIKE_LEVEL`] (1) is
    /// calibrated to DINOv2-B/14's zero-shot PCK@0.1 ≈ 55 % on SPair-71k,
    /// [`HARSH_LEVEL`] to ≈ 45 % (see `examples/descriptor_pck.rs`). The
    /// knobs grow linearly with the level. Errors if the level is negative,
    /// not finite or above [`MAX_REALISM_LEVEL`].
    ///
    /// ```
    /// use sim_rapier::DescriptorRealism;
    /// let r = DescriptorRealism::at_level(1.0).unwrap();
    /// assert!(r.instance_deviation > 0.0 && r.patch_footprint_cells > 1.0);
    /// assert!(DescriptorRealism::at_level(-1.0).is_err());
    /// ```
    pub fn at_level(level: f64) -> Result<Self> {
        if !(level.is_finite() && (0.0..=MAX_REALISM_LEVEL).contains(&level)) {
            return Err(SimError::InvalidArgument {
                argument: "realism level",
                reason: format!("must be finite and in [0, {MAX_REALISM_LEVEL}], got {level}"),
            });
        }
        let k = UNIT_LEVEL;
        let realism = Self {
            instance_deviation: level * k.instance_deviation,
            symmetry_mix: 0.5 * (1.0 - (1.0 - 2.0 * k.symmetry_mix).powf(level)),
            view_noise: level * k.view_noise,
            patch_footprint_cells: 1.0 + level * (k.patch_footprint_cells - 1.0),
            channel_noise: level * k.channel_noise,
            ..Self::exact()
        };
        realism.validate()?;
        Ok(realism)
    }

    /// A named level (`exact`, `dinov2-like`, `harsh`) or a number (a level
    /// for [`Self::at_level`]). An unknown name is an error that lists the
    /// valid ones.
    ///
    /// ```
    /// use sim_rapier::DescriptorRealism;
    /// assert!(DescriptorRealism::named("exact").unwrap().is_exact());
    /// assert_eq!(DescriptorRealism::named("0.5").unwrap(), DescriptorRealism::at_level(0.5).unwrap());
    /// let err = DescriptorRealism::named("dino").unwrap_err().to_string();
    /// assert!(err.contains("dinov2-like") && err.contains("harsh"));
    /// ```
    pub fn named(name: &str) -> Result<Self> {
        match name {
            "exact" => Ok(Self::exact()),
            "dinov2-like" => Self::at_level(DINOV2_LIKE_LEVEL),
            "harsh" => Self::at_level(HARSH_LEVEL),
            other => match other.parse::<f64>() {
                // A number out of range is the `descriptors` argument's error too.
                Ok(level) => Self::at_level(level).map_err(|e| match e {
                    SimError::InvalidArgument { reason, .. } => SimError::InvalidArgument {
                        argument: "descriptors",
                        reason: format!("the realism level {reason}"),
                    },
                    other => other,
                }),
                Err(_) => Err(SimError::InvalidArgument {
                    argument: "descriptors",
                    reason: format!(
                        "unknown realism level `{other}`; valid: {}, or a number in [0, {MAX_REALISM_LEVEL}]",
                        REALISM_LEVEL_NAMES.join(", ")
                    ),
                }),
            },
        }
    }

    /// Whether every knob is off (the renderer then takes the exact path).
    pub fn is_exact(&self) -> bool {
        self.instance_deviation == 0.0
            && self.symmetry_mix == 0.0
            && self.view_noise == 0.0
            && self.patch_footprint_cells == 1.0
            && self.channel_noise == 0.0
    }

    /// Errors naming the first knob that is not finite or out of its range.
    pub fn validate(&self) -> Result<()> {
        let knobs = [
            ("DescriptorRealism::instance_deviation", self.instance_deviation, 0.0, 1.0),
            ("DescriptorRealism::symmetry_mix", self.symmetry_mix, 0.0, 0.5),
            ("DescriptorRealism::view_noise", self.view_noise, 0.0, 10.0),
            ("DescriptorRealism::patch_footprint_cells", self.patch_footprint_cells, 1.0, 8.0),
            ("DescriptorRealism::channel_noise", self.channel_noise, 0.0, 10.0),
        ];
        for (argument, value, lo, hi) in knobs {
            if !(value.is_finite() && (lo..=hi).contains(&value)) {
                return Err(SimError::InvalidArgument {
                    argument,
                    reason: format!("must be finite and in [{lo}, {hi}], got {value}"),
                });
            }
        }
        Ok(())
    }
}

/// The axis (0 = x, 1 = y) across whose plane `u_axis = 0` a category's
/// geometry is mirror-symmetric: left/right for the shoe, the mug (handle
/// at +x) and the box, x for the T-block (its bar runs along x). `None`
/// for debris pieces, the table and the robot.
pub fn mirror_axis(descriptor_category: usize) -> Option<usize> {
    match Category::ALL.get(descriptor_category)? {
        Category::Shoe | Category::Mug | Category::Box => Some(1),
        Category::TBlock => Some(0),
        Category::Debris => None,
    }
}

/// A smooth random field `R³ → R^D`: `g(x) = Σⱼ Aⱼ sin(2π ωⱼ·x + φⱼ)` with
/// unit RMS norm over random `x`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SmoothField {
    frequencies: Vec<Vector3<f32>>,
    phases: Vec<f32>,
    /// `J × D` gains, mode-major.
    gains: Vec<f32>,
    dim: usize,
}

impl SmoothField {
    /// Draws a field of `dim` outputs from `seed`; `per_output_rms` makes
    /// each output's RMS 1 (else the whole vector's norm).
    pub(crate) fn new(seed: u64, dim: usize, per_output_rms: bool) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut normal = || gaussian(&mut rng);
        let frequencies = (0..FIELD_MODES)
            .map(|_| Vector3::new(normal(), normal(), normal()).map(|x| (x * FIELD_FREQUENCY_SCALE) as f32))
            .collect();
        // E[A²]·J/2 = target variance per output.
        let per_output_var = if per_output_rms { 1.0 } else { 1.0 / dim.max(1) as f64 };
        let gain = (2.0 * per_output_var / FIELD_MODES as f64).sqrt();
        let gains = (0..FIELD_MODES * dim).map(|_| (normal() * gain) as f32).collect();
        let phases = (0..FIELD_MODES).map(|_| rng.random_range(0.0..std::f32::consts::TAU)).collect();
        Self { frequencies, phases, gains, dim }
    }

    /// Adds `scale · g(x)` to `out[..D]`.
    pub(crate) fn add_to(&self, x: &Vector3<f32>, scale: f32, out: &mut [f32]) {
        for (j, (w, phase)) in self.frequencies.iter().zip(&self.phases).enumerate() {
            let s = scale * (std::f32::consts::TAU * w.dot(x) + phase).sin();
            let gains = &self.gains[j * self.dim..(j + 1) * self.dim];
            for (o, g) in out.iter_mut().zip(gains) {
                *o += s * g;
            }
        }
    }
}

/// One seed from several words (splitmix64 finaliser of a running mix).
pub(crate) fn mix_seed(words: &[u64]) -> u64 {
    let mut h = 0x243F_6A88_85A3_08D3u64;
    for &w in words {
        h = (h ^ w).wrapping_add(0x9E37_79B9_7F4A_7C15);
        h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        h ^= h >> 31;
    }
    h
}

/// A standard normal draw (Box–Muller).
pub(crate) fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
