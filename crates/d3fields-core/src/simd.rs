//! Run-time choice of the SIMD instruction set.
//!
//! Every SIMD kernel in this crate sits beside its scalar fallback in the same
//! file, and is chosen by one explicit `match` on a [`SimdLevel`] that is
//! detected once (when a [`crate::Field`] is built) and can be overridden to
//! test or benchmark the fallback.

/// An instruction set a kernel can use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum SimdLevel {
    /// Portable scalar code (what non-x86 targets run).
    Scalar,
    /// x86-64 AVX2 + FMA + F16C, 8 f32 lanes.
    Avx2,
    /// x86-64 AVX-512F (+ AVX2/FMA/F16C), 16 f32 lanes where a kernel has an
    /// AVX-512 variant, AVX2 elsewhere.
    Avx512,
}

impl SimdLevel {
    /// The best level this CPU supports.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            let avx2 = std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
                && std::arch::is_x86_feature_detected!("f16c");
            if avx2 && std::arch::is_x86_feature_detected!("avx512f") {
                return Self::Avx512;
            }
            if avx2 {
                return Self::Avx2;
            }
        }
        Self::Scalar
    }

    /// `requested` if this CPU supports it, else the best level it does.
    pub fn at_most(requested: Self) -> Self {
        requested.min(Self::detect())
    }
}
