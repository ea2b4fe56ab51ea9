//! Linear projections of descriptors: `C` channels in, `k` out.
//!
//! # Why a projection may be applied before fusing
//! The fused descriptor (paper Eq. 5, [`crate::field::reference`]) is a
//! weighted sum of descriptor-map rows: with the per-view weights `ω_i` and
//! the bilinear corner weights `b_ij`,
//!
//! ```text
//! f(x) = Σ_i Σ_j ω_i b_ij f_i[c_ij]
//! ```
//!
//! where the weights depend on `x`, the depths and the cameras but not on the
//! descriptors. So for any `k × C` matrix `P`,
//!
//! ```text
//! P f(x) = Σ_i Σ_j ω_i b_ij (P f_i)[c_ij]
//! ```
//!
//! the field fused from the projected maps `P f_i` equals the projection of
//! the fused field exactly (up to f32 rounding). Projecting 4 maps of
//! 48 × 64 cells costs `4 · 3072 · C · k` multiply-adds, after which every
//! query is `k` channels wide ([`crate::Field::project`]).
//!
//! Only the linear part passes through: the weights need not sum to one
//! (`Σ ω_i = Σ v_i w_i / (δ + Σ v_i) < 1`), so an offset such as PCA's mean
//! subtraction `U (f − m)` is applied *after* fusing, as `U f(x) − U m`
//! ([`crate::pca::Pca::color_of_projected`]). Norms are not linear either:
//! [`Projection::similarity`] gives dot products `⟨r, f(x)⟩`, not cosines.

use half::f16;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::pca::Pca;
use crate::view::{DescriptorMap, DescriptorStorage};

/// Cells projected per parallel task.
const CELLS_PER_TASK: usize = 256;

/// A `k × C` matrix applied to descriptors, `y = P f` (row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct Projection {
    channels_in: usize,
    channels_out: usize,
    /// Row-major `k × C`.
    matrix: Vec<f32>,
}

impl Projection {
    /// The projection by a row-major `channels_out × channels_in` matrix
    /// (finite values, both sizes ≥ 1).
    ///
    /// ```
    /// use d3fields_core::projection::Projection;
    /// // Sum of the first two channels, and the third.
    /// let p = Projection::from_matrix(3, 2, vec![1.0, 1.0, 0.0, 0.0, 0.0, 1.0]).unwrap();
    /// assert_eq!(p.apply(&[1.0, 2.0, 3.0]), vec![3.0, 3.0]);
    /// assert!(Projection::from_matrix(3, 2, vec![1.0; 5]).is_err());
    /// ```
    pub fn from_matrix(channels_in: usize, channels_out: usize, matrix: Vec<f32>) -> Result<Self> {
        if channels_in == 0 || channels_out == 0 || channels_in.checked_mul(channels_out) != Some(matrix.len()) {
            return Err(Error::Shape {
                location: String::new(),
                argument: "matrix",
                expected: format!("[{channels_out}, {channels_in}] with both sizes ≥ 1"),
                actual: format!("{} elements", matrix.len()),
            });
        }
        if let Some(k) = matrix.iter().position(|v| !v.is_finite()) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "matrix",
                reason: format!("element {k} is not finite"),
            });
        }
        Ok(Self { channels_in, channels_out, matrix })
    }

    /// The three principal components of `pca` (`y = U f`; the mean is
    /// subtracted after fusing, see the module documentation).
    ///
    /// ```
    /// use d3fields_core::pca::Pca;
    /// use d3fields_core::projection::Projection;
    /// let eye = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    /// let pca = Pca::from_parts(vec![0.0; 3], eye, [[-1.0, 1.0]; 3]).unwrap();
    /// assert_eq!(Projection::pca(&pca).channels_out(), 3);
    /// ```
    pub fn pca(pca: &Pca) -> Self {
        Self { channels_in: pca.channels(), channels_out: 3, matrix: pca.components().to_vec() }
    }

    /// Dot products with `k` reference descriptors (`references`: row-major
    /// `k × channels`): `y_j = ⟨r_j, f⟩`. This is the dot-product form; a
    /// cosine also needs `‖f(x)‖`, which is not linear in the maps.
    ///
    /// ```
    /// use d3fields_core::projection::Projection;
    /// let p = Projection::similarity(&[1.0, 0.0, 0.0, 1.0], 2).unwrap();
    /// assert_eq!(p.apply(&[0.25, 0.5]), vec![0.25, 0.5]);
    /// ```
    pub fn similarity(references: &[f32], channels: usize) -> Result<Self> {
        if channels == 0 || !references.len().is_multiple_of(channels) {
            return Err(Error::Shape {
                location: String::new(),
                argument: "references",
                expected: format!("[k, {channels}] with k ≥ 1"),
                actual: format!("{} elements", references.len()),
            });
        }
        Self::from_matrix(channels, references.len() / channels, references.to_vec())
            .map_err(|e| rename(e, "references"))
    }

    /// Input channels C.
    pub fn channels_in(&self) -> usize {
        self.channels_in
    }
    /// Output channels k.
    pub fn channels_out(&self) -> usize {
        self.channels_out
    }
    /// The row-major `k × C` matrix.
    pub fn matrix(&self) -> &[f32] {
        &self.matrix
    }

    /// `P f` for one descriptor of C values, in f64 accumulation (the slow
    /// reference the projected maps are tested against).
    pub fn apply(&self, feature: &[f32]) -> Vec<f32> {
        self.matrix
            .chunks_exact(self.channels_in)
            .map(|row| row.iter().zip(feature).map(|(&p, &f)| p as f64 * f as f64).sum::<f64>() as f32)
            .collect()
    }

    /// The projected map `P f_i` of every cell (f32 storage, `k` channels).
    pub fn project_map(&self, map: &DescriptorMap) -> Result<DescriptorMap> {
        if map.channels() != self.channels_in {
            return Err(Error::Shape {
                location: String::new(),
                argument: "projection",
                expected: format!("a [k, {}] matrix for {}-channel descriptors", map.channels(), map.channels()),
                actual: format!("[{}, {}]", self.channels_out, self.channels_in),
            });
        }
        let (c, k) = (self.channels_in, self.channels_out);
        let cells = map.rows() * map.cols();
        let mut out = vec![0.0f32; cells * k];
        let run = |first_cell: usize, out: &mut [f32]| match map.storage() {
            DescriptorStorage::F32(data) => self.project_rows(&data[first_cell * c..], out),
            DescriptorStorage::F16(data) => {
                let n = out.len() / k;
                let wide: Vec<f32> =
                    data[first_cell * c..(first_cell + n) * c].iter().map(|v| f16::to_f32(*v)).collect();
                self.project_rows(&wide, out)
            }
        };
        out.par_chunks_mut(CELLS_PER_TASK * k).enumerate().for_each(|(t, o)| run(t * CELLS_PER_TASK, o));
        DescriptorMap::new(map.rows(), map.cols(), k, out)
    }

    /// `out (n × k) = rows (n × C) · Pᵀ` for the first `n = out.len() / k` rows.
    fn project_rows(&self, rows: &[f32], out: &mut [f32]) {
        let (c, k) = (self.channels_in, self.channels_out);
        let n = out.len() / k;
        // Column-major views of the row-major operands: `outᵀ (k × n) = P (k × C) · rowsᵀ (C × n)`.
        let dst = faer::MatMut::from_column_major_slice_mut(out, k, n);
        let p = faer::MatRef::from_row_major_slice(&self.matrix, k, c);
        let x = faer::MatRef::from_column_major_slice(&rows[..n * c], c, n);
        faer::linalg::matmul::matmul(dst, faer::Accum::Replace, p, x, 1.0f32, faer::Par::Seq);
    }
}

fn rename(e: Error, argument: &'static str) -> Error {
    match e {
        Error::InvalidValue { location, reason, .. } => Error::InvalidValue { location, argument, reason },
        Error::Shape { location, expected, actual, .. } => Error::Shape { location, argument, expected, actual },
        other => other,
    }
}
