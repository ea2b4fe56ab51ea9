//! The error type of the core crate.

/// Everything that can go wrong when building cameras, views and fields or
/// evaluating them. No input a caller can pass makes this crate panic; it
/// returns one of these instead.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// An intrinsic parameter is out of range (non-positive or non-finite focal
    /// length, non-finite principal point, zero image size).
    #[error("invalid intrinsics: {name} = {value} ({expected})")]
    InvalidIntrinsics {
        /// The parameter, e.g. `fx`.
        name: &'static str,
        /// Its value as given.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// A pose is not a finite rigid transform.
    #[error("invalid pose `{argument}`: {reason}")]
    InvalidPose {
        /// The argument holding the pose.
        argument: &'static str,
        /// Why it was rejected.
        reason: String,
    },
    /// An array does not have the shape its camera or the other arrays imply.
    #[error("{location}`{argument}` has shape {actual}, expected {expected}")]
    Shape {
        /// `"view 2: "` when the array belongs to a view, empty otherwise.
        location: String,
        /// The argument, e.g. `depth_m`.
        argument: &'static str,
        /// The expected shape, e.g. `[480, 640]`.
        expected: String,
        /// The shape that was passed.
        actual: String,
    },
    /// A value that must be finite (or otherwise constrained) is not.
    #[error("{location}`{argument}`: {reason}")]
    InvalidValue {
        /// `"view 2: "` when the value belongs to a view, `"point 17: "` for a query point, empty otherwise.
        location: String,
        /// The argument, e.g. `points_in_world`.
        argument: &'static str,
        /// Why it was rejected.
        reason: String,
    },
    /// A field needs at least one view.
    #[error("`views`: a field needs at least one view, got none")]
    NoViews,
    /// Views of one field disagree on something that must be shared
    /// (descriptor channel count, instance count, presence of colour).
    #[error("view {view}: {what} is {actual}, but view 0 has {expected}")]
    InconsistentViews {
        /// The offending view's index.
        view: usize,
        /// What differs, e.g. `descriptor channels`.
        what: &'static str,
        /// Value in view 0.
        expected: String,
        /// Value in this view.
        actual: String,
    },
    /// A query asked for an output the views do not carry (e.g. colour).
    #[error("the views carry no {0}")]
    Missing(&'static str),
    /// Reading or writing a file or stream failed.
    #[error("{path}: {reason}")]
    Io {
        /// The file (or stream) concerned.
        path: String,
        /// The underlying I/O error, as text.
        reason: String,
    },
    /// A file's contents are not what was expected (wrong magic, dtype,
    /// shape, schema, or a decoding error).
    #[error("{path}: {reason}")]
    Format {
        /// The file (or stream, or channel) concerned.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// One message of a recording cannot be used (a ROS 2 bag: undecodable
    /// CDR, an unknown encoding, a schema that does not fit, an image whose
    /// `step × height` exceeds its data, no tf path or a stamp outside the tf
    /// buffer, …).
    #[error("{path}: topic `{topic}`, message {index}: {reason}")]
    Message {
        /// The recording.
        path: String,
        /// The topic, e.g. `/cam_1/color/image_raw`.
        topic: String,
        /// The message's index within its topic (0 = first in the file).
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// A size that comes from input is over a documented cap of
    /// [`crate::limits`] (or the allocator refused it): nothing was allocated.
    #[error("`{argument}`: {reason}")]
    TooLarge {
        /// The argument the size comes from, e.g. `channels`.
        argument: &'static str,
        /// The size asked for, the bytes it would need and the cap.
        reason: String,
    },
    /// The caller's interrupt hook (Ctrl-C in Python) stopped the call
    /// between two steps; see [`crate::interrupt`].
    #[error("interrupted")]
    Interrupted,
}

impl Error {
    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl std::fmt::Display, err: impl std::fmt::Display) -> Self {
        Self::Io { path: path.to_string(), reason: err.to_string() }
    }

    /// An [`Error::Format`] for `path`.
    pub fn format(path: impl std::fmt::Display, reason: impl std::fmt::Display) -> Self {
        Self::Format { path: path.to_string(), reason: reason.to_string() }
    }
}

/// `Result` with this crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// An [`Error::Shape`] unless the flat slice `argument` has `expected` elements.
pub(crate) fn check_len(argument: &'static str, actual: usize, expected: usize) -> Result<()> {
    if actual != expected {
        return Err(Error::Shape {
            location: String::new(),
            argument,
            expected: format!("{expected} elements"),
            actual: format!("{actual} elements"),
        });
    }
    Ok(())
}

/// An [`Error::Shape`] unless `colors` has one RGB row per vertex
/// (`vertices` rows), named as the mesh writers and the recorder name it.
pub(crate) fn check_colors(colors: &[[u8; 3]], vertices: usize) -> Result<()> {
    if colors.len() != vertices {
        return Err(Error::Shape {
            location: String::new(),
            argument: "colors",
            expected: format!("[{vertices}, 3]"),
            actual: format!("[{}, 3]", colors.len()),
        });
    }
    Ok(())
}
