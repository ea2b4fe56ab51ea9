//! The top eigenvectors of `XᵀX` by subspace iteration, for
//! [`crate::pca::PcaSolver::Subspace`].
//!
//! For rows `X` (`N × C`, centred) and a block of [`BLOCK`] = 8 orthonormal
//! columns `Q` (`C × 8`), one iteration is
//!
//! ```text
//! Z = Xᵀ (X Q) = Σ_k x_k (x_kᵀ Q),      Q ← orth(Z)
//! ```
//!
//! computed row by row in a single pass over `X`: `y_k = x_kᵀ Q` (8 values),
//! then `Z += x_k y_kᵀ`; `Z` (C × 8) stays in the L1/L2 cache and each row is
//! read once. After `q` iterations the Rayleigh–Ritz step takes the
//! eigenvectors `v` of `G = Qᵀ Z = (XQ)ᵀ(XQ)` (8 × 8, f64), and `Q v` are the
//! approximate eigenvectors of `XᵀX` by decreasing eigenvalue. The error of
//! the `j`-th shrinks as `(λ_9 / λ_j)^q` (Halko, Martinsson and Tropp 2011,
//! §4.5).
//!
//! The row kernel runs with AVX2 (8 lanes: one register per row of `Q` and
//! of `Z`) or as the portable fallback beside it, chosen by one
//! [`SimdLevel`] branch; both do the same fused multiply-adds in the same
//! order, so they agree bit for bit (the fallback's `mul_add` is a single
//! instruction where the CPU has one, a correctly rounded library call
//! elsewhere).

use faer::{Mat, Side};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::simd::SimdLevel;

/// Columns of the iterated block.
pub const BLOCK: usize = 8;

/// Rows per parallel task.
const ROWS_PER_TASK: usize = 256;

/// The `k ≤ 8` leading eigenvectors of `XᵀX` (as rows, unit length, by
/// decreasing eigenvalue) for row-major `x` (`n × c`), after `iterations`
/// subspace iterations from a start seeded by `seed`.
pub fn top_eigenvectors(
    x: &[f32],
    c: usize,
    k: usize,
    iterations: usize,
    seed: u64,
    simd: SimdLevel,
) -> Result<Vec<Vec<f64>>> {
    if c == 0 || !x.len().is_multiple_of(c) || k > BLOCK {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "features",
            reason: format!("{} values do not form rows of {c}, or k = {k} > {BLOCK}", x.len()),
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut q: Vec<[f32; BLOCK]> = (0..c).map(|_| std::array::from_fn(|_| rng.random_range(-1.0f32..1.0))).collect();
    orthonormalise(&mut q)?;
    let mut z = gram_times(x, &q, simd);
    for _ in 0..iterations {
        q.copy_from_slice(&z);
        orthonormalise(&mut q)?;
        z = gram_times(x, &q, simd);
    }
    // Rayleigh–Ritz on span(Q): G = Qᵀ Z.
    let g =
        Mat::<f64>::from_fn(BLOCK, BLOCK, |a, b| q.iter().zip(&z).map(|(qi, zi)| qi[a] as f64 * zi[b] as f64).sum());
    let eig = g.self_adjoint_eigen(Side::Lower).map_err(|e| Error::InvalidValue {
        location: String::new(),
        argument: "features",
        reason: format!("eigendecomposition failed: {e:?}"),
    })?;
    let v = eig.U();
    Ok((0..k.min(c))
        .map(|j| {
            let col = BLOCK - 1 - j;
            let mut u: Vec<f64> = q.iter().map(|qi| (0..BLOCK).map(|a| qi[a] as f64 * v[(a, col)]).sum()).collect();
            let norm = u.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm > 0.0 {
                u.iter_mut().for_each(|x| *x /= norm);
            }
            u
        })
        .collect())
}

/// `Z = Xᵀ X Q`, summed over row blocks on rayon's pool.
fn gram_times(x: &[f32], q: &[[f32; BLOCK]], simd: SimdLevel) -> Vec<[f32; BLOCK]> {
    let c = q.len();
    x.par_chunks(ROWS_PER_TASK * c)
        .map(|rows| {
            let mut z = vec![[0.0f32; BLOCK]; c];
            gram_times_rows(simd, rows, q, &mut z);
            z
        })
        .reduce_with(|mut a, b| {
            for (ai, bi) in a.iter_mut().zip(&b) {
                for (x, y) in ai.iter_mut().zip(bi) {
                    *x += y;
                }
            }
            a
        })
        .unwrap_or_else(|| vec![[0.0; BLOCK]; c])
}

/// `z += Σ_rows x (xᵀ q)` at the given level.
fn gram_times_rows(simd: SimdLevel, rows: &[f32], q: &[[f32; BLOCK]], z: &mut [[f32; BLOCK]]) {
    match simd {
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Avx2 | SimdLevel::Avx512 => {
            // SAFETY: the level is only ever a detected (or lower) one, so AVX2 is present.
            unsafe { gram_times_rows_avx2(rows, q, z) }
        }
        _ => gram_times_rows_scalar(rows, q, z),
    }
}

/// Rows handled together: each row of `Q` and of `Z` is loaded once for
/// four data rows (the kernel is bound by those loads, not by arithmetic).
const ROW_BLOCK: usize = 4;

/// The portable row kernel: per block of up to four rows `r`,
/// `y_r = Σ_j x_rj Q_j` (one fused multiply-add chain per row, in channel
/// order), then `Z_j ← Z_j + x_rj y_r` for the rows in order.
fn gram_times_rows_scalar(rows: &[f32], q: &[[f32; BLOCK]], z: &mut [[f32; BLOCK]]) {
    let c = q.len();
    for block in rows.chunks(ROW_BLOCK * c) {
        let xs: Vec<&[f32]> = block.chunks_exact(c).collect();
        let mut y = [[0.0f32; BLOCK]; ROW_BLOCK];
        for (j, qj) in q.iter().enumerate() {
            for (yr, xr) in y.iter_mut().zip(&xs) {
                for a in 0..BLOCK {
                    yr[a] = xr[j].mul_add(qj[a], yr[a]);
                }
            }
        }
        for (j, zj) in z.iter_mut().enumerate() {
            for (yr, xr) in y.iter().zip(&xs) {
                for a in 0..BLOCK {
                    zj[a] = xr[j].mul_add(yr[a], zj[a]);
                }
            }
        }
    }
}

/// The row kernel with AVX2 + FMA: one 8-lane register per row of `Q`, `Z`
/// and `y`; the same fused multiply-adds in the same order as the fallback
/// (each exactly rounded, so the two agree bit for bit).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn gram_times_rows_avx2(rows: &[f32], q: &[[f32; BLOCK]], z: &mut [[f32; BLOCK]]) {
    use std::arch::x86_64::*;
    let c = q.len();
    for block in rows.chunks(ROW_BLOCK * c) {
        let n = block.len() / c;
        if n == ROW_BLOCK {
            let (x0, x1, x2, x3) = (&block[..c], &block[c..2 * c], &block[2 * c..3 * c], &block[3 * c..]);
            let mut y = [_mm256_setzero_ps(); ROW_BLOCK];
            for (j, qj) in q.iter().enumerate() {
                // SAFETY: qj is 8 contiguous f32, read unaligned.
                let qv = unsafe { _mm256_loadu_ps(qj.as_ptr()) };
                y[0] = _mm256_fmadd_ps(_mm256_set1_ps(x0[j]), qv, y[0]);
                y[1] = _mm256_fmadd_ps(_mm256_set1_ps(x1[j]), qv, y[1]);
                y[2] = _mm256_fmadd_ps(_mm256_set1_ps(x2[j]), qv, y[2]);
                y[3] = _mm256_fmadd_ps(_mm256_set1_ps(x3[j]), qv, y[3]);
            }
            for (j, zj) in z.iter_mut().enumerate() {
                // SAFETY: zj is 8 contiguous f32, read and written unaligned.
                unsafe {
                    let mut zv = _mm256_loadu_ps(zj.as_ptr());
                    zv = _mm256_fmadd_ps(_mm256_set1_ps(x0[j]), y[0], zv);
                    zv = _mm256_fmadd_ps(_mm256_set1_ps(x1[j]), y[1], zv);
                    zv = _mm256_fmadd_ps(_mm256_set1_ps(x2[j]), y[2], zv);
                    zv = _mm256_fmadd_ps(_mm256_set1_ps(x3[j]), y[3], zv);
                    _mm256_storeu_ps(zj.as_mut_ptr(), zv);
                }
            }
        } else {
            // The last, partial block: the same operations, row by row.
            for xr in block.chunks_exact(c) {
                let mut y = _mm256_setzero_ps();
                for (j, qj) in q.iter().enumerate() {
                    // SAFETY: as above.
                    let qv = unsafe { _mm256_loadu_ps(qj.as_ptr()) };
                    y = _mm256_fmadd_ps(_mm256_set1_ps(xr[j]), qv, y);
                }
                for (j, zj) in z.iter_mut().enumerate() {
                    // SAFETY: as above.
                    unsafe {
                        let zv = _mm256_loadu_ps(zj.as_ptr());
                        _mm256_storeu_ps(zj.as_mut_ptr(), _mm256_fmadd_ps(_mm256_set1_ps(xr[j]), y, zv));
                    }
                }
            }
        }
    }
}

/// Modified Gram–Schmidt on the columns of `q` (C × 8), in f64; a column
/// that (nearly) vanishes against the others (rank below 8) is replaced by zero.
fn orthonormalise(q: &mut [[f32; BLOCK]]) -> Result<()> {
    let c = q.len();
    let mut cols: Vec<Vec<f64>> = (0..BLOCK).map(|a| q.iter().map(|r| r[a] as f64).collect()).collect();
    for a in 0..BLOCK {
        let before = cols[a].iter().map(|x| x * x).sum::<f64>().sqrt();
        for b in 0..a {
            let d: f64 = cols[a].iter().zip(&cols[b]).map(|(x, y)| x * y).sum();
            let (head, tail) = cols.split_at_mut(a);
            tail[0].iter_mut().zip(&head[b]).for_each(|(x, y)| *x -= d * y);
        }
        let norm = cols[a].iter().map(|x| x * x).sum::<f64>().sqrt();
        if !norm.is_finite() {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "features",
                reason: "the subspace iteration overflowed".into(),
            });
        }
        // What is left of a column in the span of the others is rounding: drop it.
        let inv = if norm > 1e-6 * before { 1.0 / norm } else { 0.0 };
        cols[a].iter_mut().for_each(|x| *x *= inv);
    }
    for (i, r) in q.iter_mut().enumerate().take(c) {
        for a in 0..BLOCK {
            r[a] = cols[a][i] as f32;
        }
    }
    Ok(())
}
