//! The benchmarks' instruction-set cap: `D3FIELDS_SIMD=scalar|avx2` runs
//! the kernels at most at that level (to measure the AVX2 path on an
//! AVX-512 machine, or the fallback); unset, the level detected.

use d3fields_core::SimdLevel;

/// The level the benchmarks run at.
pub fn level() -> SimdLevel {
    match std::env::var("D3FIELDS_SIMD").as_deref() {
        Ok("scalar") => SimdLevel::at_most(SimdLevel::Scalar),
        Ok("avx2") => SimdLevel::at_most(SimdLevel::Avx2),
        _ => SimdLevel::detect(),
    }
}
