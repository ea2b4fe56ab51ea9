//! MCAP recordings with Foxglove schemas (feature `mcap`): a [`Recorder`]
//! writing cameras, field samples, meshes, robot state and plans, and a
//! [`Replay`] that loads RGB-D frames back into views.
//!
//! # Topics and frames
//! | topic | schema | frame id |
//! |---|---|---|
//! | `/camera_<i>/color/image` | `foxglove.RawImage` (`rgb8`) | `camera_<i>_optical` |
//! | `/camera_<i>/depth/image` | `foxglove.RawImage` (`32FC1`, metres, 0 = none) | `camera_<i>_optical` |
//! | `/camera_<i>/calibration` | `foxglove.CameraCalibration` (pinhole, no distortion) | `camera_<i>_optical` |
//! | `/tf` | `foxglove.FrameTransforms` | parent `world` → child `camera_<i>_optical`; robot links as given |
//! | `/field/points` | `foxglove.PointCloud` (x y z f32, red green blue alpha u8) | `world` |
//! | `/field/mesh` | `foxglove.SceneUpdate` (one triangle-list entity per mesh id) | `world` |
//! | `/robot/joint_states` | `foxglove.JointStates` | — |
//! | `/keypoints` | `foxglove.SceneUpdate` (spheres) | `world` |
//! | `/plan/pushes` | `foxglove.SceneUpdate` (arrows) | `world` |
//!
//! Optical frames follow OpenCV (x right, y down, z forward). A transform
//! message carries the pose of the child in the parent (`parent_T_child`);
//! for a camera that is the inverse of its world→camera extrinsics. Log times
//! and the messages' own `timestamp` fields are the same nanoseconds.

pub mod recorder;
pub mod replay;

pub use recorder::{LinkFrame, PushMark, Recorder};
pub use replay::Replay;

/// The world frame id.
pub const WORLD_FRAME: &str = "world";

/// The optical frame id of camera `i`.
pub fn camera_frame(i: usize) -> String {
    format!("camera_{i}_optical")
}
