//! The machine's roofline, measured in the run that uses it: the host's speed
//! drifts (2× from minute to minute on a shared VM), so a stage's time is
//! compared with the peak measured beside it, never with an earlier run's.
//!
//! * FMA throughput: every rayon thread runs independent accumulator chains
//!   `a ← a·m + c` in registers (16 zmm chains with AVX-512, 12 ymm with
//!   AVX2, 16 scalar `a·m + c` otherwise), no memory traffic; one chain step
//!   is 2 FLOPs per lane. The level is the benches' cap (`simd_cap.rs`).
//! * Bandwidth: the STREAM triad `a = b + s·c` over three f32 arrays of
//!   [`STREAM_BYTES`] in all (far beyond the last-level cache), split over
//!   rayon's threads; counted as STREAM does, 12 bytes per element (the
//!   write-allocate read of `a` is not counted).
//!
//! A stage's bound is `max(FLOPs / peak FLOP/s, bytes / bandwidth)`, and its
//! fraction of the bound is `bound / time` (1 = at the roofline).

// Each bench uses a part of this module.
#![allow(dead_code)]

use std::time::Instant;

use d3fields_core::SimdLevel;
use rayon::prelude::*;

/// Bytes of the triad's three arrays together (384 MiB).
pub const STREAM_BYTES: usize = 384 << 20;

/// Chain steps per thread of one FMA measurement (about 40 ms at AVX-512 on
/// a 3 GHz core with two FMA pipes).
pub const FMA_ITERS: usize = 1 << 24;

/// Elements per parallel task of the triad (256 KiB per array).
const TRIAD_CHUNK: usize = 1 << 16;

/// FLOPs of one [`fma_run`] at `level` with `iters` steps on `threads` threads.
pub fn fma_flops(level: SimdLevel, iters: usize, threads: usize) -> f64 {
    let (chains, lanes) = match level {
        SimdLevel::Avx512 => (16, 16),
        SimdLevel::Avx2 => (12, 8),
        SimdLevel::Scalar => (16, 1),
    };
    2.0 * (chains * lanes) as f64 * iters as f64 * threads as f64
}

/// One FMA measurement: every rayon thread runs `iters` steps of its chains
/// at `level`; returns the sum of the chains (to keep the work observable).
pub fn fma_run(level: SimdLevel, iters: usize) -> f32 {
    let threads = rayon::current_num_threads();
    (0..threads).into_par_iter().map(|t| fma_thread(level, iters, t as f32)).sum()
}

/// [`fma_run`] timed: FLOP/s of all threads.
pub fn fma_peak(level: SimdLevel, iters: usize) -> f64 {
    let start = Instant::now();
    std::hint::black_box(fma_run(level, std::hint::black_box(iters)));
    let s = start.elapsed().as_secs_f64();
    fma_flops(level, iters, rayon::current_num_threads()) / s
}

fn fma_thread(level: SimdLevel, iters: usize, seed: f32) -> f32 {
    match level {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the level was detected on this CPU (`SimdLevel::at_most`).
        SimdLevel::Avx512 => unsafe { fma_avx512(iters, seed) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        SimdLevel::Avx2 => unsafe { fma_avx2(iters, seed) },
        _ => fma_scalar(iters, seed),
    }
}

/// The multiplier and addend of a chain step: `a → c / (1 − m)`, no overflow, no subnormals.
const M: f32 = 0.999_999;
const C: f32 = 1e-6;

fn fma_scalar(iters: usize, seed: f32) -> f32 {
    let mut acc: [f32; 16] = std::array::from_fn(|i| seed + i as f32);
    let (m, c) = (std::hint::black_box(M), std::hint::black_box(C));
    for _ in 0..iters {
        for a in acc.iter_mut() {
            *a = *a * m + c;
        }
    }
    acc.iter().sum()
}

/// # Safety
/// AVX2 and FMA must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fma_avx2(iters: usize, seed: f32) -> f32 {
    use std::arch::x86_64::*;
    let m = _mm256_set1_ps(std::hint::black_box(M));
    let c = _mm256_set1_ps(std::hint::black_box(C));
    let mut acc: [__m256; 12] = std::array::from_fn(|i| _mm256_set1_ps(seed + i as f32));
    for _ in 0..iters {
        for a in acc.iter_mut() {
            *a = _mm256_fmadd_ps(*a, m, c);
        }
    }
    let mut sum = [0.0f32; 8];
    let total = acc.iter().fold(_mm256_setzero_ps(), |s, &a| _mm256_add_ps(s, a));
    // SAFETY: 8 f32 of room.
    unsafe { _mm256_storeu_ps(sum.as_mut_ptr(), total) };
    sum.iter().sum()
}

/// # Safety
/// AVX-512F must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn fma_avx512(iters: usize, seed: f32) -> f32 {
    use std::arch::x86_64::*;
    let m = _mm512_set1_ps(std::hint::black_box(M));
    let c = _mm512_set1_ps(std::hint::black_box(C));
    let mut acc: [__m512; 16] = std::array::from_fn(|i| _mm512_set1_ps(seed + i as f32));
    for _ in 0..iters {
        for a in acc.iter_mut() {
            *a = _mm512_fmadd_ps(*a, m, c);
        }
    }
    _mm512_reduce_add_ps(acc.iter().fold(_mm512_setzero_ps(), |s, &a| _mm512_add_ps(s, a)))
}

/// The triad's arrays, first touched by the threads that stream them.
pub struct Stream {
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
}

impl Stream {
    /// Three arrays of `total_bytes / 12` f32 each, written once.
    pub fn new(total_bytes: usize) -> Self {
        let n = total_bytes / 12;
        let mut s = Self { a: vec![0.0; n], b: vec![0.0; n], c: vec![0.0; n] };
        s.b.par_chunks_mut(TRIAD_CHUNK).for_each(|x| x.fill(1.0));
        s.c.par_chunks_mut(TRIAD_CHUNK).for_each(|x| x.fill(2.0));
        s.triad(0.5);
        s
    }

    /// Bytes one triad counts: 12 per element.
    pub fn triad_bytes(&self) -> f64 {
        12.0 * self.a.len() as f64
    }

    /// `a = b + s·c`, on rayon's threads.
    pub fn triad(&mut self, s: f32) {
        self.a
            .par_chunks_mut(TRIAD_CHUNK)
            .zip(self.b.par_chunks(TRIAD_CHUNK))
            .zip(self.c.par_chunks(TRIAD_CHUNK))
            .for_each(|((a, b), c)| {
                for ((a, &b), &c) in a.iter_mut().zip(b).zip(c) {
                    *a = b + s * c;
                }
            });
        std::hint::black_box(&self.a);
    }

    /// One triad timed: bytes/s.
    pub fn bandwidth(&mut self) -> f64 {
        let start = Instant::now();
        self.triad(std::hint::black_box(0.5));
        self.triad_bytes() / start.elapsed().as_secs_f64()
    }
}

/// The peaks measured at one moment.
#[derive(Debug, Clone, Copy)]
pub struct Roofline {
    /// FMA throughput of all threads, FLOP/s.
    pub flops_per_s: f64,
    /// Triad bandwidth of all threads, bytes/s.
    pub bytes_per_s: f64,
}

impl Roofline {
    /// The best of `tries` FMA runs and of `tries` triads, now.
    pub fn measure(level: SimdLevel, stream: &mut Stream, tries: usize) -> Self {
        let mut r = Self { flops_per_s: 0.0, bytes_per_s: 0.0 };
        for _ in 0..tries.max(1) {
            r.flops_per_s = r.flops_per_s.max(fma_peak(level, FMA_ITERS));
            r.bytes_per_s = r.bytes_per_s.max(stream.bandwidth());
        }
        r
    }

    /// The roofline bound of `work`, seconds.
    pub fn bound_s(&self, work: Work) -> f64 {
        (work.flops / self.flops_per_s).max(work.bytes / self.bytes_per_s)
    }
}

/// A stage's work: floating-point operations and the bytes it must move.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Work {
    /// FLOPs (an FMA is 2).
    pub flops: f64,
    /// Bytes read plus bytes written.
    pub bytes: f64,
}

impl std::ops::Add for Work {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self { flops: self.flops + o.flops, bytes: self.bytes + o.bytes }
    }
}

/// The median of `xs` (0 for none).
pub fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}
