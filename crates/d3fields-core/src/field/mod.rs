//! The fused field.
