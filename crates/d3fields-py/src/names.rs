//! The Python names of core enums, both ways: what an argument string means
//! and what a default or a getter reports (`Field(depth_interp=...)`,
//! `Field.mesh(normals=...)`, `Tracker(mode=...)`).

use d3fields_core::DepthInterp;
use d3fields_core::mesh::NormalMethod;
use d3fields_core::tracking::TrackingMode;
use pyo3::prelude::*;

use crate::error::value_error;

/// The depth interpolation named `name`.
pub(crate) fn parse_interp(name: &str) -> PyResult<DepthInterp> {
    match name {
        "nearest" => Ok(DepthInterp::Nearest),
        "bilinear" => Ok(DepthInterp::Bilinear),
        other => Err(value_error("depth_interp", &format!("expected \"nearest\" or \"bilinear\", got {other:?}"))),
    }
}

/// The Python name of a depth interpolation (the inverse of [`parse_interp`]).
pub(crate) fn interp_name(interp: DepthInterp) -> &'static str {
    match interp {
        DepthInterp::Nearest => "nearest",
        DepthInterp::Bilinear => "bilinear",
    }
}

/// The normal method named `name`.
pub(crate) fn parse_normals(name: &str) -> PyResult<NormalMethod> {
    match name {
        "central" => Ok(NormalMethod::default()),
        "analytic" => Ok(NormalMethod::Analytic),
        other => Err(value_error("normals", &format!("expected \"central\" or \"analytic\", got {other:?}"))),
    }
}

/// The Python name of a normal method (the inverse of [`parse_normals`]).
pub(crate) fn normals_name(method: NormalMethod) -> &'static str {
    match method {
        NormalMethod::CentralDifference { .. } => "central",
        NormalMethod::Analytic => "analytic",
    }
}

/// The Python name of a tracking mode.
pub(crate) fn mode_name(mode: TrackingMode) -> &'static str {
    match mode {
        TrackingMode::Rigid => "rigid",
        TrackingMode::NonRigid { .. } => "non_rigid",
    }
}
