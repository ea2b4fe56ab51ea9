//! What the installed extension is: its version (the module's `__version__`)
//! and the SIMD level the core detects on this CPU, for `d3fields --version`
//! and bug reports.

use d3fields_core::SimdLevel;
use pyo3::prelude::*;

use crate::field::simd_name;

/// simd_level() -> str
///
/// The instruction set the field kernels use on this CPU when a `Field` is
/// built without `simd`: "scalar", "avx2" (AVX2 + FMA + F16C) or "avx512".
#[pyfunction]
pub fn simd_level() -> &'static str {
    simd_name(SimdLevel::detect())
}
