//! The error type of push-data generation and evaluation.

/// What can go wrong while generating, filtering, storing or evaluating push data.
#[derive(Debug, thiserror::Error)]
pub enum PushDataError {
    /// The data set, the network or a rollout failed.
    #[error("dynamics: {0}")]
    Mppi(#[from] d3fields_mppi::Error),
    /// The simulator failed (other than an unreachable push, which is redrawn).
    #[error("simulator: {0}")]
    Sim(#[from] sim_rapier::SimError),
    /// A parameter or input is out of range.
    #[error("invalid `{argument}`: {reason}")]
    InvalidArgument {
        /// The parameter, e.g. `push_length_m`.
        argument: &'static str,
        /// Why it was rejected.
        reason: String,
    },
    /// Writing an output file or folder failed.
    #[error("writing {path}: {source}")]
    Io {
        /// The file or folder.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// Reading an input file or folder failed.
    #[error("reading {path}: {source}")]
    Read {
        /// The file or folder.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
}

/// `Result` with [`PushDataError`].
pub type Result<T> = std::result::Result<T, PushDataError>;
