//! Channel kernels: weighted sums of descriptor rows and their dot products
//! with a gradient, over f32 or f16 storage.
//!
//! `weighted_sum`: `out[c] = Σ_k w_k · row_k[c]` for rows of length C.
//! `dot4`: `s_k = Σ_c g[c] · row_k[c]` for four rows at once (the bilinear
//! corners of one view), sharing the loads of `g`.
//!
//! Each has an AVX-512, an AVX2+FMA and a scalar variant, chosen by one
//! explicit `match` on [`SimdLevel`].

use half::f16;

use crate::simd::SimdLevel;

/// A storage element of a descriptor row.
pub(crate) trait Element: Copy + Send + Sync + 'static {
    fn to_f32(self) -> f32;
    #[cfg(target_arch = "x86_64")]
    /// Loads 8 values as f32. Safety: `p..p+8` readable; AVX2+F16C available.
    unsafe fn load8(p: *const Self) -> std::arch::x86_64::__m256;
    #[cfg(target_arch = "x86_64")]
    /// Loads 16 values as f32. Safety: `p..p+16` readable; AVX-512F available.
    unsafe fn load16(p: *const Self) -> std::arch::x86_64::__m512;
}

impl Element for f32 {
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn load8(p: *const Self) -> std::arch::x86_64::__m256 {
        // SAFETY: the caller guarantees 8 readable values and AVX.
        unsafe { std::arch::x86_64::_mm256_loadu_ps(p) }
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn load16(p: *const Self) -> std::arch::x86_64::__m512 {
        // SAFETY: the caller guarantees 16 readable values and AVX-512F.
        unsafe { std::arch::x86_64::_mm512_loadu_ps(p) }
    }
}

impl Element for f16 {
    #[inline(always)]
    fn to_f32(self) -> f32 {
        f16::to_f32(self)
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn load8(p: *const Self) -> std::arch::x86_64::__m256 {
        use std::arch::x86_64::*;
        // SAFETY: the caller guarantees 8 readable halves (16 bytes) and F16C.
        unsafe { _mm256_cvtph_ps(_mm_loadu_si128(p as *const __m128i)) }
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn load16(p: *const Self) -> std::arch::x86_64::__m512 {
        use std::arch::x86_64::*;
        // SAFETY: the caller guarantees 16 readable halves (32 bytes) and AVX-512F.
        unsafe { _mm512_cvtph_ps(_mm256_loadu_si256(p as *const __m256i)) }
    }
}

/// How a kernel writes its output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Store {
    /// Ordinary stores: the output stays in cache for whoever reads it next.
    Cached,
    /// Non-temporal stores (AVX-512 only) for outputs far larger than the
    /// caches, which are written once and read much later: they skip the
    /// read-for-ownership and do not evict the descriptor maps.
    Streaming,
}

/// `out[c] = Σ_k weights[k] · rows[k][c]`; every row has `out.len()` values.
pub(crate) fn weighted_sum<T: Element>(simd: SimdLevel, out: &mut [f32], rows: &[&[T]], weights: &[f32], store: Store) {
    debug_assert_eq!(rows.len(), weights.len());
    debug_assert!(rows.iter().all(|r| r.len() == out.len()));
    match simd {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the level was detected on this CPU (see SimdLevel::at_most).
        SimdLevel::Avx512 => unsafe { weighted_sum_avx512(out, rows, weights, store) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        SimdLevel::Avx2 => unsafe { weighted_sum_avx2(out, rows, weights) },
        _ => weighted_sum_scalar(out, rows, weights),
    }
}

/// `[Σ_c g[c]·rows[k][c]]_k` for four rows of `g.len()` values.
pub(crate) fn dot4<T: Element>(simd: SimdLevel, g: &[f32], rows: [&[T]; 4]) -> [f32; 4] {
    debug_assert!(rows.iter().all(|r| r.len() == g.len()));
    match simd {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the level was detected on this CPU.
        SimdLevel::Avx512 | SimdLevel::Avx2 => unsafe { dot4_avx2(g, rows) },
        _ => dot4_scalar(g, rows),
    }
}

fn weighted_sum_scalar<T: Element>(out: &mut [f32], rows: &[&[T]], weights: &[f32]) {
    out.fill(0.0);
    for (row, &w) in rows.iter().zip(weights) {
        for (o, &x) in out.iter_mut().zip(row.iter()) {
            *o += w * x.to_f32();
        }
    }
}

fn dot4_scalar<T: Element>(g: &[f32], rows: [&[T]; 4]) -> [f32; 4] {
    rows.map(|row| g.iter().zip(row.iter()).map(|(&a, &b)| a * b.to_f32()).sum())
}

/// Register-blocked: 4 accumulators of 8 lanes (32 channels) stay in registers
/// while every row is streamed once, so `out` is written once.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,f16c")]
unsafe fn weighted_sum_avx2<T: Element>(out: &mut [f32], rows: &[&[T]], weights: &[f32]) {
    use std::arch::x86_64::*;
    let n = out.len();
    let mut c = 0;
    while c + 32 <= n {
        let (mut a0, mut a1, mut a2, mut a3) =
            (_mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps());
        for (row, &w) in rows.iter().zip(weights) {
            let wv = _mm256_set1_ps(w);
            let p = row.as_ptr();
            // SAFETY: c + 32 <= n = row.len().
            unsafe {
                a0 = _mm256_fmadd_ps(wv, T::load8(p.add(c)), a0);
                a1 = _mm256_fmadd_ps(wv, T::load8(p.add(c + 8)), a1);
                a2 = _mm256_fmadd_ps(wv, T::load8(p.add(c + 16)), a2);
                a3 = _mm256_fmadd_ps(wv, T::load8(p.add(c + 24)), a3);
            }
        }
        let o = out.as_mut_ptr();
        // SAFETY: c + 32 <= n = out.len().
        unsafe {
            _mm256_storeu_ps(o.add(c), a0);
            _mm256_storeu_ps(o.add(c + 8), a1);
            _mm256_storeu_ps(o.add(c + 16), a2);
            _mm256_storeu_ps(o.add(c + 24), a3);
        }
        c += 32;
    }
    while c + 8 <= n {
        let mut a0 = _mm256_setzero_ps();
        for (row, &w) in rows.iter().zip(weights) {
            // SAFETY: c + 8 <= row.len().
            a0 = _mm256_fmadd_ps(_mm256_set1_ps(w), unsafe { T::load8(row.as_ptr().add(c)) }, a0);
        }
        // SAFETY: c + 8 <= out.len().
        unsafe { _mm256_storeu_ps(out.as_mut_ptr().add(c), a0) };
        c += 8;
    }
    for cc in c..n {
        out[cc] = rows.iter().zip(weights).map(|(row, &w)| w * row[cc].to_f32()).sum();
    }
}

/// As the AVX2 variant with 4 accumulators of 16 lanes (64 channels). With
/// [`Store::Streaming`], the first channels up to a 64-byte boundary are
/// written normally and the 64-channel blocks with non-temporal stores,
/// fenced before returning.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma,f16c")]
unsafe fn weighted_sum_avx512<T: Element>(out: &mut [f32], rows: &[&[T]], weights: &[f32], store: Store) {
    use std::arch::x86_64::*;
    let n = out.len();
    let addr = out.as_ptr() as usize;
    let stream = store == Store::Streaming && addr.is_multiple_of(4) && n >= 128;
    let mut c = 0;
    if stream {
        c = ((16 - (addr / 4) % 16) % 16).min(n);
        for cc in 0..c {
            out[cc] = rows.iter().zip(weights).map(|(row, &w)| w * row[cc].to_f32()).sum();
        }
    }
    while c + 64 <= n {
        let (mut a0, mut a1, mut a2, mut a3) =
            (_mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps());
        for (row, &w) in rows.iter().zip(weights) {
            let wv = _mm512_set1_ps(w);
            let p = row.as_ptr();
            // SAFETY: c + 64 <= n = row.len().
            unsafe {
                a0 = _mm512_fmadd_ps(wv, T::load16(p.add(c)), a0);
                a1 = _mm512_fmadd_ps(wv, T::load16(p.add(c + 16)), a1);
                a2 = _mm512_fmadd_ps(wv, T::load16(p.add(c + 32)), a2);
                a3 = _mm512_fmadd_ps(wv, T::load16(p.add(c + 48)), a3);
            }
        }
        let o = out.as_mut_ptr();
        // SAFETY: c + 64 <= n = out.len(); when streaming, o + c is 64-byte aligned.
        unsafe {
            if stream {
                _mm512_stream_ps(o.add(c), a0);
                _mm512_stream_ps(o.add(c + 16), a1);
                _mm512_stream_ps(o.add(c + 32), a2);
                _mm512_stream_ps(o.add(c + 48), a3);
            } else {
                _mm512_storeu_ps(o.add(c), a0);
                _mm512_storeu_ps(o.add(c + 16), a1);
                _mm512_storeu_ps(o.add(c + 32), a2);
                _mm512_storeu_ps(o.add(c + 48), a3);
            }
        }
        c += 64;
    }
    if stream {
        // Non-temporal stores are weakly ordered: make them visible before returning.
        _mm_sfence();
    }
    if c < n {
        // The remaining < 64 channels take the AVX2 path.
        let tail_rows: smallvec_rows::Rows<'_, T> = smallvec_rows::Rows::new(rows, c);
        // SAFETY: AVX2/FMA/F16C are enabled on this function.
        unsafe { weighted_sum_avx2(&mut out[c..], tail_rows.as_slice(), weights) };
    }
}

/// A stack buffer of row suffixes (the AVX-512 kernel hands its tail to the
/// AVX2 kernel without allocating).
mod smallvec_rows {
    pub(super) struct Rows<'a, T> {
        buf: [&'a [T]; super::MAX_ROWS],
        len: usize,
    }
    impl<'a, T> Rows<'a, T> {
        pub(super) fn new(rows: &[&'a [T]], from: usize) -> Self {
            let mut buf: [&'a [T]; super::MAX_ROWS] = [&[]; super::MAX_ROWS];
            let len = rows.len().min(super::MAX_ROWS);
            for (b, r) in buf.iter_mut().zip(rows) {
                *b = &r[from..];
            }
            Self { buf, len }
        }
        pub(super) fn as_slice(&self) -> &[&'a [T]] {
            &self.buf[..self.len]
        }
    }
}

/// The most rows one weighted sum takes: 4 bilinear corners of up to 64 views.
pub(crate) const MAX_ROWS: usize = 256;

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,f16c")]
unsafe fn dot4_avx2<T: Element>(g: &[f32], rows: [&[T]; 4]) -> [f32; 4] {
    use std::arch::x86_64::*;
    let n = g.len();
    let mut acc = [_mm256_setzero_ps(); 4];
    let mut c = 0;
    while c + 8 <= n {
        // SAFETY: c + 8 <= n = g.len() = rows[k].len().
        unsafe {
            let gv = _mm256_loadu_ps(g.as_ptr().add(c));
            for k in 0..4 {
                acc[k] = _mm256_fmadd_ps(gv, T::load8(rows[k].as_ptr().add(c)), acc[k]);
            }
        }
        c += 8;
    }
    let mut out = [0.0f32; 4];
    for k in 0..4 {
        let mut lanes = [0.0f32; 8];
        // SAFETY: lanes holds 8 f32.
        unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), acc[k]) };
        out[k] = lanes.iter().sum::<f32>() + (c..n).map(|cc| g[cc] * rows[k][cc].to_f32()).sum::<f32>();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows_f32(n_rows: usize, c: usize) -> Vec<Vec<f32>> {
        (0..n_rows).map(|k| (0..c).map(|i| ((k * 31 + i * 7) % 13) as f32 * 0.25 - 1.5).collect()).collect()
    }

    #[test]
    fn kernels_agree_with_scalar_for_every_level_and_length() {
        for &c in &[1usize, 7, 8, 9, 31, 32, 33, 64, 65, 100, 1024] {
            let rows = rows_f32(6, c);
            let refs: Vec<&[f32]> = rows.iter().map(|r| r.as_slice()).collect();
            let weights = [0.5, -1.0, 0.25, 2.0, 0.125, 1.0];
            let mut expect = vec![0.0; c];
            weighted_sum_scalar(&mut expect, &refs, &weights);
            let g: Vec<f32> = (0..c).map(|i| (i % 5) as f32 - 2.0).collect();
            let dexpect = dot4_scalar(&g, [refs[0], refs[1], refs[2], refs[3]]);
            let halves: Vec<Vec<f16>> = rows.iter().map(|r| r.iter().map(|&x| f16::from_f32(x)).collect()).collect();
            let hrefs: Vec<&[f16]> = halves.iter().map(|r| r.as_slice()).collect();
            for level in [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512] {
                let level = SimdLevel::at_most(level);
                let mut out = vec![f32::NAN; c];
                weighted_sum(level, &mut out, &refs, &weights, Store::Cached);
                let mut streamed = vec![f32::NAN; c + 5];
                weighted_sum(level, &mut streamed[5..], &refs, &weights, Store::Streaming);
                assert_eq!(&streamed[5..], &out[..], "{level:?} streaming c={c}");
                for (a, b) in out.iter().zip(&expect) {
                    assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "{level:?} c={c}: {a} vs {b}");
                }
                // Values are multiples of 1/4 and exact in f16.
                let mut out16 = vec![f32::NAN; c];
                weighted_sum(level, &mut out16, &hrefs, &weights, Store::Cached);
                assert_eq!(out16, out, "{level:?} f16 c={c}");
                let d = dot4(level, &g, [refs[0], refs[1], refs[2], refs[3]]);
                for (a, b) in d.iter().zip(&dexpect) {
                    assert!((a - b).abs() <= 1e-4 * (1.0 + b.abs()), "{level:?} dot c={c}: {a} vs {b}");
                }
            }
        }
    }
}
