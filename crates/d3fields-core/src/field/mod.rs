//! The fused field `F(x) → (d, f, p)` (paper Eq. 3–6).
//!
//! [`reference`] holds the equations as plain f64 code; [`Field`] evaluates
//! them fast. The fast path is split by pass: [`geometry`] (d, valid),
//! `describe` (f, p, colour), [`backward`] (the vector–Jacobian product).

pub(crate) mod accumulate;
pub mod backward;
mod describe;
mod fused_field;
pub mod geometry;
mod projection;
pub mod reference;

pub use fused_field::{Cotangents, Field, Geometry, QueryOutputs, Samples, MAX_VIEWS};
pub use reference::ReferenceSample;
