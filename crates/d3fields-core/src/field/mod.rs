//! The fused field `F(x) → (d, f, p)` (paper Eq. 3–6).
//!
//! [`mod@reference`] holds the equations as plain f64 code; [`Field`] evaluates
//! them fast. The fast path is split by pass: [`geometry`] (d, valid),
//! `describe` (f, p, colour), [`backward`] (the vector–Jacobian product).

pub(crate) mod accumulate;
pub mod backward;
mod block_geometry;
pub(crate) mod describe;
mod fused_field;
pub mod geometry;
pub(crate) mod projection;
pub mod reference;

pub(crate) use fused_field::Storage;
pub use fused_field::{Cotangents, Field, Geometry, MAX_VIEWS, QueryOutputs, Samples};
pub use reference::ReferenceSample;
