//! **Synthetic** descriptors standing in for DINOv2 until a real model is
//! supplied from Python.
//!
//! The descriptor of a surface point is a fixed function of the category
//! and the point's canonical normalised object coordinates
//! `u = p_object ⊘ half_extents ∈ [−1, 1]³` (see [`crate::objects`]):
//!
//! ```text
//! f(cat, u) = [ α · code(cat) ;  β · sin(2π bₖ·u + φₖ), β · cos(2π bₖ·u + φₖ)  (k = 1..K) ]
//! ```
//!
//! `code(cat)` is a unit vector of `C_cat = max(1, C/4)` channels (the
//! codes of different categories are orthogonal when `C_cat ≥ 7`), and `bₖ`,
//! `φₖ` are random Fourier frequencies and phases; all of them are drawn once
//! from a fixed seed ([`DescriptorParams::codebook_seed`]), not from the
//! scene seed, so that every scene, instance and camera agrees. `α = 1` and
//! `β = 1/√K` give both halves unit norm. Two instances of one category have
//! the same descriptor at the same canonical point whatever their size, pose
//! or colour; different categories differ through `code`. The table and the
//! robot have categories of their own. These are *not* DINOv2 features: they
//! are exactly part-consistent, which real features are only approximately.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Result, SimError};

/// Number of category codes: the five object categories, the table, the robot.
pub const NUM_DESCRIPTOR_CATEGORIES: usize = 7;
/// Descriptor category code of the table.
pub const TABLE_DESCRIPTOR_CATEGORY: usize = 5;
/// Descriptor category code of the robot.
pub const ROBOT_DESCRIPTOR_CATEGORY: usize = 6;

/// Settings of the synthetic descriptor.
#[derive(Debug, Clone, PartialEq)]
pub struct DescriptorParams {
    /// Channels C (≥ 2).
    pub channels: usize,
    /// Standard deviation of the Fourier frequencies `bₖ`, cycles per unit of
    /// `u` (small = smooth over the object).
    pub frequency_scale: f64,
    /// Seed of the code book (frequencies, phases, category codes).
    pub codebook_seed: u64,
}

impl Default for DescriptorParams {
    fn default() -> Self {
        Self { channels: 64, frequency_scale: 0.35, codebook_seed: 0xD3F1E1D5 }
    }
}

/// The fixed code book of [`DescriptorParams`].
#[derive(Debug, Clone, PartialEq)]
pub struct DescriptorCodebook {
    channels: usize,
    category_channels: usize,
    codes: Vec<Vec<f32>>,
    frequencies: Vec<Vector3<f32>>,
    phases: Vec<f32>,
    fourier_gain: f32,
}

impl DescriptorCodebook {
    /// Draws the code book. Errors if `channels < 2` or the frequency scale
    /// is not positive and finite.
    ///
    /// ```
    /// use sim_rapier::{DescriptorCodebook, DescriptorParams};
    /// let book = DescriptorCodebook::new(&DescriptorParams::default()).unwrap();
    /// let mut f = vec![0.0; book.channels()];
    /// book.describe(0, [0.1, 0.2, 0.3].into(), &mut f);
    /// assert!(f.iter().all(|v| v.is_finite()));
    /// ```
    pub fn new(params: &DescriptorParams) -> Result<Self> {
        if params.channels < 2 {
            return Err(SimError::InvalidArgument {
                argument: "DescriptorParams::channels",
                reason: "need at least 2".into(),
            });
        }
        d3fields_core::limits::check_count(
            "channels",
            params.channels,
            d3fields_core::limits::MAX_CHANNELS,
            "MAX_CHANNELS",
        )?;
        if !(params.frequency_scale.is_finite() && params.frequency_scale > 0.0) {
            return Err(SimError::InvalidArgument {
                argument: "DescriptorParams::frequency_scale",
                reason: "must be positive and finite".into(),
            });
        }
        let channels = params.channels;
        let category_channels = (channels / 4).max(1);
        let fourier_channels = channels - category_channels;
        let num_frequencies = fourier_channels.div_ceil(2);
        let mut rng = ChaCha8Rng::seed_from_u64(params.codebook_seed);
        let mut gaussian = || -> f64 {
            let u1: f64 = rng.random_range(f64::EPSILON..1.0);
            let u2: f64 = rng.random_range(0.0..1.0);
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        };
        // Random unit codes, made mutually orthogonal (Gram–Schmidt) while the
        // channel count allows it.
        let mut codes_f64: Vec<Vec<f64>> = Vec::with_capacity(NUM_DESCRIPTOR_CATEGORIES);
        for _ in 0..NUM_DESCRIPTOR_CATEGORIES {
            let mut v: Vec<f64> = (0..category_channels).map(|_| gaussian()).collect();
            if codes_f64.len() < category_channels {
                for prev in &codes_f64 {
                    let dot: f64 = v.iter().zip(prev).map(|(a, b)| a * b).sum();
                    v.iter_mut().zip(prev).for_each(|(a, b)| *a -= dot * b);
                }
            }
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
            codes_f64.push(v.iter().map(|x| x / norm).collect());
        }
        let codes = codes_f64.iter().map(|v| v.iter().map(|x| *x as f32).collect()).collect();
        let frequencies = (0..num_frequencies)
            .map(|_| Vector3::new(gaussian(), gaussian(), gaussian()).map(|x| (x * params.frequency_scale) as f32))
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(params.codebook_seed ^ 0x5EED);
        let phases = (0..num_frequencies).map(|_| rng.random_range(0.0..std::f32::consts::TAU)).collect();
        let fourier_gain = 1.0 / (num_frequencies.max(1) as f32).sqrt();
        Ok(Self { channels, category_channels, codes, frequencies, phases, fourier_gain })
    }

    /// Channels C.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Writes `f(category, u)` into `out` (`out.len()` must be C; extra or
    /// missing entries are left untouched). Category codes ≥
    /// [`NUM_DESCRIPTOR_CATEGORIES`] give zeros.
    pub fn describe(&self, category: usize, u: Vector3<f32>, out: &mut [f32]) {
        out.iter_mut().for_each(|v| *v = 0.0);
        self.accumulate(category, u, 1.0, out);
    }

    /// Accumulates `weight · f(category, u)` into `acc` without allocating.
    pub fn accumulate(&self, category: usize, u: Vector3<f32>, weight: f32, acc: &mut [f32]) {
        let Some(code) = self.codes.get(category) else { return };
        let (head, tail) = acc.split_at_mut(self.category_channels.min(acc.len()));
        for (o, c) in head.iter_mut().zip(code) {
            *o += weight * *c;
        }
        let g = weight * self.fourier_gain;
        for (k, pair) in tail.chunks_mut(2).enumerate() {
            let angle = std::f32::consts::TAU * self.frequencies[k].dot(&u) + self.phases[k];
            let (s, c) = angle.sin_cos();
            pair[0] += g * s;
            if let Some(second) = pair.get_mut(1) {
                *second += g * c;
            }
        }
    }
}
