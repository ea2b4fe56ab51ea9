//! A 3-component PCA of descriptors, mapped to RGB: the usual way to look at
//! a descriptor field.
//!
//! # Fit
//! Given descriptors `f_k ∈ R^C` (rows), the mean `m = (1/N) Σ f_k` and the
//! covariance `Σ = (1/(N−1)) Σ (f_k − m)(f_k − m)ᵀ` are formed in f64 (at most
//! [`PcaParams::max_samples`] rows, a seeded random subset beyond that), and
//! its eigenvectors of the three largest eigenvalues `u_1, u_2, u_3` are the
//! components, each with its sign fixed so that its largest-magnitude entry
//! is positive. Two [`PcaSolver`]s find them:
//!
//! * [`PcaSolver::Exact`]: `Σ` in full and faer's self-adjoint
//!   eigensolver, `O(N C²)` (2 G multiply-adds for 2 000 rows of 1 024).
//! * [`PcaSolver::Subspace`]: subspace iteration on the centred rows `X`
//!   (`N × C`) with `l = 8` columns ([`crate::subspace`]): from a seeded
//!   random `Q_0` (`C × l`), `Q_{t+1} = orth(Xᵀ X Q_t)` for `q` iterations,
//!   then the Rayleigh–Ritz step: the eigenvectors `v` of the `l × l` matrix
//!   `(X Q)ᵀ (X Q)` give the components `Q v`. It costs `O(N C l q)`; the
//!   error of `u_j` shrinks as `(λ_9 / λ_j)^q` (Halko, Martinsson and
//!   Tropp 2011, §4.5).
//!
//! # Colour
//! `y_j = u_jᵀ (f − m)`, and channel `j` of the colour is
//! `(y_j − lo_j) / (hi_j − lo_j)` clamped to \[0, 1\], with `lo_j`, `hi_j` the
//! minimum and maximum of `y_j` over all the rows the PCA was fitted on.
//! Background rows (instance 0) are grey 0.8. From a
//! [projected](crate::projection::Projection::pca) field, which gives `U f`
//! rather than `U (f − m)`, [`Pca::color_of_projected`] subtracts `U m`
//! after fusing. Mean, components and ranges are saved together
//! ([`Pca::write`], [`Pca::save`]) so that one basis colours many scenes
//! consistently.

use std::io::{Read, Write};
use std::path::Path;

use faer::{Mat, Side};
use rand::SeedableRng;
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::simd::SimdLevel;

/// The grey of background rows, per channel in \[0, 1\].
pub const BACKGROUND_GREY: f32 = 0.8;

const MAGIC: &[u8; 8] = b"D3PCA\0\0\x01";

/// How [`Pca::fit`] finds the principal directions (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PcaSolver {
    /// The full covariance and its eigendecomposition, `O(N C²)`.
    Exact,
    /// Subspace iteration on `l = 8` columns, `O(N C l q)` (the exact
    /// solver where `C ≤ 8` or `N ≤ 8`).
    Subspace {
        /// Iterations `q`.
        iterations: usize,
    },
}

impl PcaSolver {
    /// The subspace solver with the setting the representation uses: `q = 6`.
    pub const FAST: Self = Self::Subspace { iterations: 6 };
}

/// Parameters of [`Pca::fit`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PcaParams {
    /// At most this many rows enter the covariance (a seeded random subset
    /// beyond it). Default 20 000.
    pub max_samples: usize,
    /// Seed of the subset (and of the subspace solver's start).
    pub seed: u64,
    /// The solver. Default [`PcaSolver::Exact`].
    pub solver: PcaSolver,
}

impl Default for PcaParams {
    fn default() -> Self {
        Self { max_samples: 20_000, seed: 0, solver: PcaSolver::Exact }
    }
}

/// A fitted 3-component PCA with per-component colour ranges.
#[derive(Debug, Clone, PartialEq)]
pub struct Pca {
    channels: usize,
    mean: Vec<f32>,
    /// Row-major 3 × C.
    components: Vec<f32>,
    ranges: [[f32; 2]; 3],
}

impl Pca {
    /// Fits on all rows of `features` (`N × channels`, row-major, finite).
    ///
    /// ```
    /// use d3fields_core::pca::{Pca, PcaParams};
    /// // Points spread mostly along channel 1.
    /// let rows: Vec<f32> = (0..100).flat_map(|k| {
    ///     let t = k as f32 / 100.0 - 0.5;
    ///     [0.3 * (7.0 * t).sin(), 10.0 * t, 0.2 * (13.0 * t).cos(), 1.0]
    /// }).collect();
    /// let pca = Pca::fit(&rows, 4, &PcaParams::default()).unwrap();
    /// assert!(pca.components()[1] > 0.99);
    /// ```
    pub fn fit(features: &[f32], channels: usize, params: &PcaParams) -> Result<Self> {
        let rows = check_features(features, channels)?;
        let all: Vec<usize> = (0..rows).collect();
        Self::fit_rows(features, channels, &all, params)
    }

    /// Fits on the foreground rows (`instances[k] != 0`) of `features`.
    ///
    /// ```
    /// use d3fields_core::pca::{Pca, PcaParams};
    /// // Two foreground rows and a background row far away, which is ignored.
    /// let rows = [0.0, 0.0, 1.0, 1.0, 100.0, -100.0];
    /// let pca = Pca::fit_foreground(&rows, 2, &[1, 2, 0], &PcaParams::default()).unwrap();
    /// assert_eq!(pca.mean(), &[0.5, 0.5]);
    /// ```
    pub fn fit_foreground(features: &[f32], channels: usize, instances: &[u16], params: &PcaParams) -> Result<Self> {
        let rows = check_features(features, channels)?;
        check_instances(instances, rows)?;
        let fg: Vec<usize> = (0..rows).filter(|&k| instances[k] != 0).collect();
        Self::fit_rows(features, channels, &fg, params)
    }

    /// [`Pca::fit`] without the colour ranges (left empty, `[∞, −∞]`), for a
    /// caller that takes them from projected rows
    /// ([`Pca::with_ranges_of_projected`]).
    pub(crate) fn fit_basis(features: &[f32], channels: usize, params: &PcaParams) -> Result<Self> {
        let rows = check_features(features, channels)?;
        let all: Vec<usize> = (0..rows).collect();
        Self::fit_picked(features, channels, &all, params, false)
    }

    fn fit_rows(features: &[f32], channels: usize, rows: &[usize], params: &PcaParams) -> Result<Self> {
        Self::fit_picked(features, channels, rows, params, true)
    }

    fn fit_picked(
        features: &[f32],
        channels: usize,
        rows: &[usize],
        params: &PcaParams,
        with_ranges: bool,
    ) -> Result<Self> {
        if rows.len() < 2 {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "features",
                reason: format!("a PCA needs at least 2 rows, got {}", rows.len()),
            });
        }
        let c = channels;
        let row = |k: usize| &features[k * c..(k + 1) * c];
        let picked: Vec<usize> = if rows.len() > params.max_samples.max(2) {
            let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
            let mut idx: Vec<usize> =
                sample(&mut rng, rows.len(), params.max_samples.max(2)).into_iter().map(|i| rows[i]).collect();
            idx.sort_unstable();
            idx
        } else {
            rows.to_vec()
        };
        let n = picked.len();
        let mut mean = vec![0.0f64; c];
        for &k in &picked {
            for (m, &v) in mean.iter_mut().zip(row(k)) {
                *m += v as f64;
            }
        }
        mean.iter_mut().for_each(|m| *m /= n as f64);
        let components = match params.solver {
            PcaSolver::Exact => exact_components(features, c, &picked, &mean)?,
            // With at most 8 channels or rows the block spans everything: solve exactly.
            PcaSolver::Subspace { iterations } if c > crate::subspace::BLOCK && n > crate::subspace::BLOCK => {
                subspace_components(features, c, &picked, &mean, iterations, params.seed)?
            }
            PcaSolver::Subspace { .. } => exact_components(features, c, &picked, &mean)?,
        };
        let mut pca = Self {
            channels: c,
            mean: mean.iter().map(|&m| m as f32).collect(),
            components,
            ranges: [[f32::INFINITY, f32::NEG_INFINITY]; 3],
        };
        if with_ranges {
            for &k in rows {
                let y = pca.project(row(k));
                widen(&mut pca.ranges, y);
            }
        }
        Ok(pca)
    }

    /// A PCA from its parts: `mean` (C), `components` (3 × C row-major) and
    /// per-component `[min, max]` ranges, all finite.
    ///
    /// ```
    /// use d3fields_core::pca::Pca;
    /// let pca = Pca::from_parts(vec![0.0; 3], vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], [[-1.0, 1.0]; 3]).unwrap();
    /// assert_eq!(pca.color(&[1.0, -1.0, 0.0]), [1.0, 0.0, 0.5]);
    /// ```
    pub fn from_parts(mean: Vec<f32>, components: Vec<f32>, ranges: [[f32; 2]; 3]) -> Result<Self> {
        let c = mean.len();
        if c == 0 || components.len() != 3 * c {
            return Err(Error::Shape {
                location: String::new(),
                argument: "components",
                expected: format!("[3, {c}] with C ≥ 1"),
                actual: format!("{} elements", components.len()),
            });
        }
        if !mean.iter().chain(&components).chain(ranges.iter().flatten()).all(|v| v.is_finite()) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "pca",
                reason: "mean, components and ranges must be finite".into(),
            });
        }
        Ok(Self { channels: c, mean, components, ranges })
    }

    /// Descriptor channels C.
    pub fn channels(&self) -> usize {
        self.channels
    }
    /// The mean descriptor (C values).
    pub fn mean(&self) -> &[f32] {
        &self.mean
    }
    /// The components, row-major 3 × C (unit rows, by decreasing variance).
    pub fn components(&self) -> &[f32] {
        &self.components
    }
    /// Per-component `[min, max]` of the projections over the fitted rows.
    pub fn ranges(&self) -> [[f32; 2]; 3] {
        self.ranges
    }

    /// `U m`, what [`Pca::color_of_projected`] subtracts from `U f`.
    pub fn projected_mean(&self) -> [f32; 3] {
        let c = self.channels;
        std::array::from_fn(|j| self.components[j * c..(j + 1) * c].iter().zip(&self.mean).map(|(u, m)| u * m).sum())
    }

    /// This PCA with its colour ranges taken over projected rows: `uf`
    /// (`N × 3`) holds `U f` per row (from a field
    /// [projected](crate::projection::Projection::pca) by this PCA), and
    /// only the rows with `instances[k] != 0` count when `instances` is
    /// given (all rows when none of them is foreground).
    pub fn with_ranges_of_projected(mut self, uf: &[f32], instances: Option<&[u16]>) -> Result<Self> {
        let rows = check_features(uf, 3)?;
        if let Some(inst) = instances {
            check_instances(inst, rows)?;
        }
        let any_fg = instances.is_some_and(|i| i.iter().any(|&l| l != 0));
        let um = self.projected_mean();
        let mut ranges = [[f32::INFINITY, f32::NEG_INFINITY]; 3];
        for (k, y) in uf.chunks_exact(3).enumerate() {
            if any_fg && instances.is_some_and(|i| i[k] == 0) {
                continue;
            }
            widen(&mut ranges, std::array::from_fn(|j| y[j] - um[j]));
        }
        if rows > 0 {
            self.ranges = ranges;
        }
        Ok(self)
    }

    /// The colour of one projected descriptor `U f` (3 values), RGB in \[0, 1\]:
    /// [`Pca::color`] of `f` without the C-wide product.
    pub fn color_of_projected(&self, uf: &[f32]) -> [f32; 3] {
        let um = self.projected_mean();
        self.color_of_centred(std::array::from_fn(|j| uf.get(j).copied().unwrap_or(0.0) - um[j]))
    }

    /// 8-bit colours of projected rows `uf` (`N × 3` values of `U f`); rows
    /// with `instances[k] == 0` are [`BACKGROUND_GREY`] when `instances` is given.
    pub fn colors_of_projected(&self, uf: &[f32], instances: Option<&[u16]>) -> Result<Vec<[u8; 3]>> {
        let rows = check_features(uf, 3)?;
        if let Some(inst) = instances {
            check_instances(inst, rows)?;
        }
        let um = self.projected_mean();
        Ok(colors_of_rows(rows, instances, |k| self.color_of_centred(std::array::from_fn(|j| uf[3 * k + j] - um[j]))))
    }

    fn color_of_centred(&self, y: [f32; 3]) -> [f32; 3] {
        std::array::from_fn(|j| {
            let [lo, hi] = self.ranges[j];
            if hi > lo { ((y[j] - lo) / (hi - lo)).clamp(0.0, 1.0) } else { 0.5 }
        })
    }

    /// The projection `y_j = u_jᵀ (f − m)`. `feature` must have C values
    /// (extra values are ignored, missing ones count as the mean).
    pub fn project(&self, feature: &[f32]) -> [f32; 3] {
        let c = self.channels;
        std::array::from_fn(|j| {
            let u = &self.components[j * c..(j + 1) * c];
            u.iter().zip(feature.iter().zip(&self.mean)).map(|(u, (f, m))| u * (f - m)).sum()
        })
    }

    /// The colour of one descriptor, RGB in \[0, 1\].
    pub fn color(&self, feature: &[f32]) -> [f32; 3] {
        self.color_of_centred(self.project(feature))
    }

    /// 8-bit colours of `features` (`N × C`); rows with `instances[k] == 0`
    /// are [`BACKGROUND_GREY`] when `instances` is given.
    pub fn colors(&self, features: &[f32], instances: Option<&[u16]>) -> Result<Vec<[u8; 3]>> {
        let rows = check_features(features, self.channels)?;
        if let Some(inst) = instances {
            check_instances(inst, rows)?;
        }
        let c = self.channels;
        Ok(colors_of_rows(rows, instances, |k| self.color(&features[k * c..(k + 1) * c])))
    }

    /// Writes the PCA as little-endian binary: 8-byte magic `D3PCA\0\0\x01`,
    /// u64 C, then f32 mean (C), components (3 × C), ranges (3 × 2).
    pub fn write(&self, mut out: impl Write) -> Result<()> {
        let mut buf = Vec::with_capacity(16 + 4 * (4 * self.channels + 6));
        buf.extend_from_slice(MAGIC);
        buf.extend_from_slice(&(self.channels as u64).to_le_bytes());
        for v in self.mean.iter().chain(&self.components).chain(self.ranges.iter().flatten()) {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        out.write_all(&buf).map_err(|e| Error::io("pca", e))
    }

    /// Reads a PCA written by [`Pca::write`].
    pub fn read(mut input: impl Read) -> Result<Self> {
        let mut buf = Vec::new();
        input.read_to_end(&mut buf).map_err(|e| Error::io("pca", e))?;
        Self::from_bytes(&buf, "pca")
    }

    /// Saves to a file ([`Pca::write`]'s format).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let mut buf = Vec::new();
        self.write(&mut buf)?;
        std::fs::write(path, buf).map_err(|e| Error::io(path.display(), e))
    }

    /// Loads from a file written by [`Pca::save`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let buf = std::fs::read(path).map_err(|e| Error::io(path.display(), e))?;
        Self::from_bytes(&buf, &path.display().to_string())
    }

    fn from_bytes(buf: &[u8], name: &str) -> Result<Self> {
        if buf.len() < 16 || &buf[..8] != MAGIC {
            return Err(Error::format(name, "not a D3PCA file (bad magic)"));
        }
        let mut c8 = [0u8; 8];
        c8.copy_from_slice(&buf[8..16]);
        let c = u64::from_le_bytes(c8) as usize;
        let expected = c.checked_mul(16).and_then(|b| b.checked_add(16 + 24));
        if c == 0 || expected != Some(buf.len()) {
            return Err(Error::format(name, format!("{} bytes for C = {c}", buf.len())));
        }
        let vals: Vec<f32> = buf[16..].chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        let ranges =
            [[vals[4 * c], vals[4 * c + 1]], [vals[4 * c + 2], vals[4 * c + 3]], [vals[4 * c + 4], vals[4 * c + 5]]];
        Self::from_parts(vals[..c].to_vec(), vals[c..4 * c].to_vec(), ranges).map_err(|e| Error::format(name, e))
    }
}

/// Sign convention: the largest-magnitude entry of each component is positive.
fn fix_sign(v: &mut [f64]) {
    let big = v.iter().copied().fold(0.0f64, |a, b| if b.abs() > a.abs() { b } else { a });
    if big < 0.0 {
        v.iter_mut().for_each(|x| *x = -*x);
    }
}

fn eigen_error(e: impl std::fmt::Debug) -> Error {
    Error::InvalidValue {
        location: String::new(),
        argument: "features",
        reason: format!("eigendecomposition failed: {e:?}"),
    }
}

/// The components (row-major 3 × C) from the full covariance of the picked rows.
fn exact_components(features: &[f32], c: usize, picked: &[usize], mean: &[f64]) -> Result<Vec<f32>> {
    let n = picked.len();
    let x = Mat::<f64>::from_fn(n, c, |i, j| features[picked[i] * c + j] as f64 - mean[j]);
    let cov = faer::Scale(1.0 / (n as f64 - 1.0)) * (x.transpose() * &x);
    let eig = cov.self_adjoint_eigen(Side::Lower).map_err(eigen_error)?;
    let u = eig.U();
    // Eigenvalues ascend: the last columns are the principal directions.
    Ok(components_from((0..3.min(c)).map(|j| (0..c).map(|i| u[(i, c - 1 - j)]).collect()), c))
}

/// The components (row-major 3 × C) by subspace iteration on the centred
/// picked rows ([`crate::subspace`]).
fn subspace_components(
    features: &[f32],
    c: usize,
    picked: &[usize],
    mean: &[f64],
    iterations: usize,
    seed: u64,
) -> Result<Vec<f32>> {
    // Row-major centred rows, read in order.
    let mean32: Vec<f32> = mean.iter().map(|&m| m as f32).collect();
    let mut centred = Vec::with_capacity(picked.len() * c);
    for &k in picked {
        centred.extend(features[k * c..(k + 1) * c].iter().zip(&mean32).map(|(f, m)| f - m));
    }
    let vectors = crate::subspace::top_eigenvectors(&centred, c, 3, iterations, seed, SimdLevel::detect())?;
    Ok(components_from(vectors, c))
}

/// Up to three principal directions (C values each, by decreasing variance)
/// as the row-major 3 × C components, signs fixed; missing rows stay zero.
fn components_from(directions: impl IntoIterator<Item = Vec<f64>>, c: usize) -> Vec<f32> {
    let mut components = vec![0.0f32; 3 * c];
    for (row, mut v) in components.chunks_exact_mut(c).zip(directions) {
        fix_sign(&mut v);
        for (o, x) in row.iter_mut().zip(v) {
            *o = x as f32;
        }
    }
    components
}

/// Grows per-component `[min, max]` ranges to include `y`.
fn widen(ranges: &mut [[f32; 2]; 3], y: [f32; 3]) {
    for (range, y) in ranges.iter_mut().zip(y) {
        range[0] = range[0].min(y);
        range[1] = range[1].max(y);
    }
}

/// 8-bit colours of `rows` rows, `color(k)` for row `k`, and
/// [`BACKGROUND_GREY`] for rows with `instances[k] == 0` when given.
fn colors_of_rows(rows: usize, instances: Option<&[u16]>, color: impl Fn(usize) -> [f32; 3]) -> Vec<[u8; 3]> {
    let grey = to_u8([BACKGROUND_GREY; 3]);
    (0..rows).map(|k| if instances.is_some_and(|i| i[k] == 0) { grey } else { to_u8(color(k)) }).collect()
}

/// An RGB colour in \[0, 1\] as 8 bits per channel (rounded, clamped).
pub fn to_u8(rgb: [f32; 3]) -> [u8; 3] {
    rgb.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
}

fn check_features(features: &[f32], channels: usize) -> Result<usize> {
    if channels == 0 || !features.len().is_multiple_of(channels) {
        return Err(Error::Shape {
            location: String::new(),
            argument: "features",
            expected: format!("[N, {channels}] with C ≥ 1"),
            actual: format!("{} elements", features.len()),
        });
    }
    if let Some(k) = features.iter().position(|v| !v.is_finite()) {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "features",
            reason: format!("element {k} is not finite"),
        });
    }
    Ok(features.len() / channels)
}

fn check_instances(instances: &[u16], rows: usize) -> Result<()> {
    if instances.len() != rows {
        return Err(Error::Shape {
            location: String::new(),
            argument: "instances",
            expected: format!("{rows} elements"),
            actual: format!("{} elements", instances.len()),
        });
    }
    Ok(())
}
