//! The error type of the simulator crate.

/// Everything that can go wrong when loading the robot, building a scene,
/// rendering or executing a push. Caller input never makes this crate panic;
/// it returns one of these instead.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The URDF text is not well-formed XML or does not follow the URDF schema
    /// (this includes unknown joint types).
    #[error("cannot parse URDF: {0}")]
    UrdfParse(String),
    /// A joint names a parent or child link that the URDF does not define, or
    /// a link the caller asked for does not exist.
    #[error("URDF link `{link}` does not exist (referenced by {referenced_by})")]
    MissingLink {
        /// The missing link's name.
        link: String,
        /// Who referenced it (a joint name or an argument).
        referenced_by: String,
    },
    /// The URDF's links do not form a tree with a single root (a link with two
    /// parents, a cycle, several roots, or no path from base to tip).
    #[error("invalid URDF kinematic tree: {0}")]
    InvalidTree(String),
    /// A joint on the base→tip chain has a type this crate does not simulate
    /// (only revolute, continuous and fixed joints are supported).
    #[error("joint `{joint}` has unsupported type {joint_type} (expected revolute, continuous or fixed)")]
    UnsupportedJoint {
        /// The joint's name.
        joint: String,
        /// Its URDF type.
        joint_type: String,
    },
    /// A numeric argument is out of range, non-finite or has the wrong length.
    #[error("invalid `{argument}`: {reason}")]
    InvalidArgument {
        /// The argument's name.
        argument: &'static str,
        /// Why it was rejected.
        reason: String,
    },
    /// Inverse kinematics found no joint configuration within tolerance.
    #[error(
        "target {target_m:?} is unreachable: best position error {error_m:.4} m, pointing error {pointing_error_rad:.4} rad"
    )]
    Unreachable {
        /// The requested tip position, metres (world frame).
        target_m: [f64; 3],
        /// The smallest position error found, metres.
        error_m: f64,
        /// The tool-axis error of that solution, radians.
        pointing_error_rad: f64,
    },
    /// An object instance id does not exist in the scene.
    #[error("`instance_id`: no object with instance id {0}")]
    UnknownInstance(u16),
    /// The physics produced a non-finite state.
    #[error("physics diverged: {0}")]
    Diverged(String),
    /// An error from the core crate (camera or view construction).
    #[error(transparent)]
    Core(#[from] d3fields_core::Error),
    /// Writing an image failed.
    #[error("image output: {0}")]
    Image(String),
}

/// `Result` with this crate's [`SimError`].
pub type Result<T> = std::result::Result<T, SimError>;
