//! The error type of the crate.

/// Everything that can go wrong in this crate. No input a caller can pass
/// makes the crate panic; it returns one of these instead.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A slice does not have the length its dimensions imply.
    #[error("`{argument}` has length {actual}, expected {expected}")]
    Shape {
        /// The argument or field holding the slice.
        argument: &'static str,
        /// Its length as given.
        actual: usize,
        /// The length implied by the other arguments.
        expected: usize,
    },
    /// A parameter is out of its valid range.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter {
        /// The parameter, e.g. `lambda`.
        name: &'static str,
        /// Why it was rejected.
        reason: String,
    },
    /// A covariance matrix is not symmetric positive definite.
    #[error("covariance `{name}` is not symmetric positive definite")]
    NotPositiveDefinite {
        /// Which covariance.
        name: &'static str,
    },
    /// Every sampled trajectory had a non-finite cost, so no weights exist.
    #[error("all {samples} sampled trajectories have a non-finite cost")]
    NonFiniteCost {
        /// The number of samples.
        samples: usize,
    },
    /// A safetensors file could not be read or written, or lacks a tensor or
    /// metadata entry, or holds one of the wrong shape or type.
    #[error("safetensors: {0}")]
    Safetensors(String),
    /// A file could not be read or written.
    #[error("i/o: {0}")]
    Io(String),
    /// A data set is empty or inconsistent.
    #[error("dataset: {0}")]
    Dataset(String),
    /// An error of the core crate's types (e.g. [`crate::Adam`]'s).
    #[error(transparent)]
    Core(#[from] d3fields_core::Error),
}

/// `Result` with this crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

impl From<safetensors::SafeTensorError> for Error {
    fn from(e: safetensors::SafeTensorError) -> Self {
        Error::Safetensors(e.to_string())
    }
}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Self {
        Error::Io(e.to_string())
    }
}

/// Checks that `slice` has length `expected`.
pub(crate) fn check_len(argument: &'static str, actual: usize, expected: usize) -> Result<()> {
    if actual == expected { Ok(()) } else { Err(Error::Shape { argument, actual, expected }) }
}
