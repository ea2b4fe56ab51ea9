//! The error type of the root crate: the rearrangement loop
//! ([`crate::rearrange`]) and push-data generation ([`crate::push_data`])
//! fail in the same ways, so they share one type.

/// What can go wrong while setting up or running a rearrangement, or while
/// generating, filtering, storing or evaluating push data.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The field, keypoints, tracking, correspondence or goal cost failed.
    #[error("field: {0}")]
    Core(#[from] d3fields_core::Error),
    /// The planner, the data set, the dynamics network or a rollout failed.
    #[error("planner or dynamics: {0}")]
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

/// `Result` with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_error_names_its_source_or_argument() {
        let cases: [(Error, &str); 5] = [
            (sim_rapier::SimError::UnknownInstance(7).into(), "simulator: "),
            (
                d3fields_mppi::Error::InvalidParameter { name: "samples", reason: "is 0".into() }.into(),
                "planner or dynamics: ",
            ),
            (
                Error::InvalidArgument { argument: "push_budget", reason: "must be at least 1".into() },
                "invalid `push_budget`: must be at least 1",
            ),
            (Error::Io { path: "out/a.png".into(), source: std::io::Error::other("full") }, "writing out/a.png: full"),
            (Error::Read { path: "data".into(), source: std::io::Error::other("gone") }, "reading data: gone"),
        ];
        for (e, start) in cases {
            assert!(e.to_string().starts_with(start), "{e} does not start with {start}");
        }
    }
}
