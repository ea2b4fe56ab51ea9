//! Descriptor projections from Python: a `Pca` or a (k, C) float32 matrix
//! (binds [`d3fields_core::projection::Projection`]).

use d3fields_core::projection::Projection;
use pyo3::prelude::*;

use crate::convert::{self, Dim};
use crate::error::type_error;
use crate::pca::PyPca;

/// What a projection argument was given as.
pub(crate) enum ProjectionArg {
    /// A `Pca`: its three components (colours come with it).
    Pca(d3fields_core::pca::Pca),
    /// A (k, C) matrix.
    Matrix(Projection),
}

impl ProjectionArg {
    /// The linear map.
    pub(crate) fn projection(&self) -> Projection {
        match self {
            Self::Pca(p) => Projection::pca(p),
            Self::Matrix(m) => m.clone(),
        }
    }
}

/// `obj` as a projection for `channels`-wide descriptors: a `Pca`, or a
/// (k, C) float32 array (`TypeError` for anything else, `ValueError` for a
/// wrong shape or non-finite values, naming `argument`).
pub(crate) fn projection_from(obj: &Bound<'_, PyAny>, argument: &str, channels: usize) -> PyResult<ProjectionArg> {
    if let Ok(pca) = obj.cast::<PyPca>() {
        let pca = pca.get().inner.clone();
        if pca.channels() != channels {
            return Err(crate::error::value_error(
                argument,
                &format!("the Pca has {} channels, the field {channels}", pca.channels()),
            ));
        }
        return Ok(ProjectionArg::Pca(pca));
    }
    if !obj.hasattr("shape")? && !obj.is_instance_of::<pyo3::types::PyList>() {
        return Err(type_error(argument, "expected a Pca or a (k, C) float32 array"));
    }
    let m = convert::floats(obj, argument, &[Dim::Any("k"), Dim::Is(channels)])?;
    let data = m.as_slice()?.to_vec();
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(crate::error::value_error(argument, &format!("element {i} is not finite")));
    }
    let k = data.len() / channels.max(1);
    // The core calls the matrix `matrix`; the caller passed it as `argument`.
    let p = Projection::from_matrix(channels, k, data).map_err(|e| match e {
        d3fields_core::Error::Shape { expected, actual, .. } => crate::error::shape_error(argument, &expected, &actual),
        d3fields_core::Error::InvalidValue { reason, .. } => crate::error::value_error(argument, &reason),
        e => crate::error::core_error(e),
    })?;
    Ok(ProjectionArg::Matrix(p))
}
