//! The error type of the rearrangement loop.

/// What can go wrong while setting up or running a rearrangement.
#[derive(Debug, thiserror::Error)]
pub enum RearrangeError {
    /// The field, keypoints, tracking, correspondence or goal cost failed.
    #[error("field: {0}")]
    Core(#[from] d3fields_core::Error),
    /// The planner or the dynamics model failed.
    #[error("planner: {0}")]
    Mppi(#[from] d3fields_mppi::Error),
    /// The simulator failed.
    #[error("simulator: {0}")]
    Sim(#[from] sim_rapier::SimError),
    /// A parameter or input is out of range.
    #[error("invalid `{argument}`: {reason}")]
    InvalidArgument {
        /// The parameter, e.g. `push_budget`.
        argument: &'static str,
        /// Why it was rejected.
        reason: String,
    },
    /// Writing an output file failed.
    #[error("writing {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
}

/// `Result` with [`RearrangeError`].
pub type Result<T> = std::result::Result<T, RearrangeError>;
