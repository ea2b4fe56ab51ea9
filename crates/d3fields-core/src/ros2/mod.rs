//! ROS 2 recordings in (feature `ros2`): rosbag2 MCAP files with CDR-encoded
//! `sensor_msgs` and `tf2_msgs` messages, read into views.
//!
//! | piece | module |
//! |---|---|
//! | the message types and their CDR framing | [`messages`], [`cdr`] |
//! | image encodings (`16UC1`, `32FC1`, `rgb8`, …, JPEG/PNG) | [`image`] |
//! | `CameraInfo` → intrinsics, undistortion | [`calibration`] |
//! | `/tf` + `/tf_static` → world→camera at a stamp | [`tf`] |
//! | which topics make a camera | [`topics`] |
//! | grouping images into frames by stamp | [`sync`] |
//! | finding messages in an uncompressed MCAP without copying | [`scan`] |
//! | the recording → frames of views | [`bag`] |
//! | writing such recordings | [`writer`] |
//!
//! A camera's views are in its colour image's optical frame
//! (`header.frame_id`; OpenCV: z forward, x right, y down) with 4×4
//! world→camera extrinsics, the world being [`SyncParams::world_frame`].
//! Every problem with a message is an [`crate::Error::Message`] naming the
//! file, the topic, the message's index in its topic and the reason.

pub mod bag;
pub mod calibration;
pub mod cdr;
pub mod image;
pub mod messages;
pub mod scan;
pub mod sync;
pub mod tf;
pub mod topics;
pub mod writer;

pub use bag::{Bag, CameraSummary, DecodedView, FrameCursor, Frames};
pub use calibration::{Calibration, Distortion};
pub use sync::{SyncParams, SyncedFrame};
pub use tf::TfBuffer;
pub use topics::{CameraTopics, TopicLayout};
pub use writer::BagWriter;
