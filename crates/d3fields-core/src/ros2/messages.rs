//! The ROS 2 message types a rosbag2 recording of RGB-D cameras carries, as
//! serde structs whose field order is the `.msg` definitions' (CDR has no
//! field names: order and types are the whole format).
//!
//! | type | fields |
//! |---|---|
//! | `builtin_interfaces/msg/Time` | `int32 sec`, `uint32 nanosec` |
//! | `std_msgs/msg/Header` | `Time stamp`, `string frame_id` |
//! | `sensor_msgs/msg/Image` | `Header header`, `uint32 height`, `uint32 width`, `string encoding`, `uint8 is_bigendian`, `uint32 step`, `uint8[] data` |
//! | `sensor_msgs/msg/CompressedImage` | `Header header`, `string format`, `uint8[] data` |
//! | `sensor_msgs/msg/CameraInfo` | `Header header`, `uint32 height`, `uint32 width`, `string distortion_model`, `float64[] d`, `float64[9] k`, `float64[9] r`, `float64[12] p`, `uint32 binning_x`, `uint32 binning_y`, `RegionOfInterest roi` |
//! | `sensor_msgs/msg/RegionOfInterest` | `uint32 x_offset`, `uint32 y_offset`, `uint32 height`, `uint32 width`, `bool do_rectify` |
//! | `geometry_msgs/msg/TransformStamped` | `Header header`, `string child_frame_id`, `Transform transform` |
//! | `geometry_msgs/msg/Transform` | `Vector3 translation`, `Quaternion rotation` (`float64 x, y, z[, w]`) |
//! | `tf2_msgs/msg/TFMessage` | `TransformStamped[] transforms` |
//!
//! Byte arrays borrow from the message buffer (no copy); when writing they
//! go out as one `uint32` count and the bytes.

use serde::{Deserialize, Serialize, Serializer};

/// Schema names (`schema_encoding = "ros2msg"`).
pub const IMAGE: &str = "sensor_msgs/msg/Image";
/// See [`IMAGE`].
pub const COMPRESSED_IMAGE: &str = "sensor_msgs/msg/CompressedImage";
/// See [`IMAGE`].
pub const CAMERA_INFO: &str = "sensor_msgs/msg/CameraInfo";
/// See [`IMAGE`].
pub const TF_MESSAGE: &str = "tf2_msgs/msg/TFMessage";

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds (may be negative).
    pub sec: i32,
    /// Nanoseconds, `< 10⁹` in a well-formed message.
    pub nanosec: u32,
}

impl Time {
    /// The time in nanoseconds, `sec · 10⁹ + nanosec`.
    pub fn to_ns(self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }

    /// The time `t_ns` nanoseconds after the epoch (seconds saturate at the
    /// `int32` range).
    ///
    /// ```
    /// use d3fields_core::ros2::messages::Time;
    /// let t = Time::from_ns(1_500_000_001);
    /// assert_eq!((t.sec, t.nanosec, t.to_ns()), (1, 500_000_001, 1_500_000_001));
    /// ```
    pub fn from_ns(t_ns: i64) -> Self {
        let sec = t_ns.div_euclid(1_000_000_000).clamp(i64::from(i32::MIN), i64::from(i32::MAX));
        Self { sec: sec as i32, nanosec: t_ns.rem_euclid(1_000_000_000) as u32 }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// The frame the data is in (for a camera image its optical frame).
    pub frame_id: String,
}

/// `uint8[]` borrowed from the message; written as a count and the bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(transparent)]
pub struct Bytes<'a>(#[serde(borrow)] pub &'a [u8]);

impl Serialize for Bytes<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_bytes(self.0)
    }
}

/// `sensor_msgs/msg/Image`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Image<'a> {
    /// Stamp and optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding, e.g. `rgb8`, `16UC1`.
    pub encoding: String,
    /// 1 when multi-byte pixels are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row (≥ width · bytes per pixel; the rest is padding).
    pub step: u32,
    /// `step · height` bytes.
    #[serde(borrow)]
    pub data: Bytes<'a>,
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage<'a> {
    /// Stamp and optical frame.
    pub header: Header,
    /// `jpeg`, `png`, or e.g. `rgb8; jpeg compressed bgr8`, `16UC1; compressedDepth png`.
    pub format: String,
    /// The compressed bytes.
    #[serde(borrow)]
    pub data: Bytes<'a>,
}

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Left column.
    pub x_offset: u32,
    /// Top row.
    pub y_offset: u32,
    /// Rows (0 = full image).
    pub height: u32,
    /// Columns (0 = full image).
    pub width: u32,
    /// Whether the region is to be rectified.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Stamp and optical frame.
    pub header: Header,
    /// Calibrated image rows.
    pub height: u32,
    /// Calibrated image columns.
    pub width: u32,
    /// `plumb_bob`, `rational_polynomial`, `equidistant`, or empty.
    pub distortion_model: String,
    /// Distortion coefficients `(k1, k2, p1, p2, k3[, k4, k5, k6])`.
    pub d: Vec<f64>,
    /// Row-major 3×3 intrinsics of the raw (distorted) image.
    pub k: [f64; 9],
    /// Rectification rotation (stereo; identity for a monocular camera).
    pub r: [f64; 9],
    /// Row-major 3×4 projection of the rectified image.
    pub p: [f64; 12],
    /// Horizontal binning (0 or 1 = none).
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest (all zero = full image).
    pub roi: RegionOfInterest,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion` (`w` last).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `geometry_msgs/msg/Transform`: the pose of the child frame in the parent
/// frame, `x_parent = R(rotation) · x_child + translation`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Metres.
    pub translation: Vector3,
    /// Unit quaternion.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`: `header.frame_id` is the parent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// `parent_T_child`.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// The `ros2msg` schema texts (with their dependencies, in the rosbag2
/// layout: `====` separator lines then `MSG: pkg/Type`) the bag writer
/// stores.
pub mod schema_text {
    const HEADER: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
    const TIME: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
    const SEP: &str = "================================================================================\n";

    /// `sensor_msgs/msg/Image`.
    pub fn image() -> String {
        format!(
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n{SEP}{HEADER}{SEP}{TIME}"
        )
    }

    /// `sensor_msgs/msg/CompressedImage`.
    pub fn compressed_image() -> String {
        format!("std_msgs/Header header\nstring format\nuint8[] data\n{SEP}{HEADER}{SEP}{TIME}")
    }

    /// `sensor_msgs/msg/CameraInfo`.
    pub fn camera_info() -> String {
        format!(
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n{SEP}{HEADER}{SEP}{TIME}{SEP}MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n"
        )
    }

    /// `tf2_msgs/msg/TFMessage`.
    pub fn tf_message() -> String {
        format!(
            "geometry_msgs/TransformStamped[] transforms\n{SEP}MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n{SEP}{HEADER}{SEP}{TIME}{SEP}MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n{SEP}MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n{SEP}MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
        )
    }
}
