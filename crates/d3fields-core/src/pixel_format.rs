//! The 8-bit colour encodings of ROS `sensor_msgs/Image` (and Foxglove's
//! `RawImage`, which uses the same names), shared by the ROS 2 reader and
//! the MCAP replay.

/// `(bytes per pixel, the byte of each of R, G, B)` of a colour encoding:
/// `rgb8`, `bgr8`, `rgba8`, `bgra8` or `mono8` (grey in all three); `None`
/// for any other.
///
/// ```
/// use d3fields_core::pixel_format::color_layout;
/// assert_eq!(color_layout("bgra8"), Some((4, [2, 1, 0])));
/// assert_eq!(color_layout("yuv422"), None);
/// ```
pub fn color_layout(encoding: &str) -> Option<(usize, [usize; 3])> {
    match encoding {
        "rgb8" => Some((3, [0, 1, 2])),
        "bgr8" => Some((3, [2, 1, 0])),
        "rgba8" => Some((4, [0, 1, 2])),
        "bgra8" => Some((4, [2, 1, 0])),
        "mono8" => Some((1, [0, 0, 0])),
        _ => None,
    }
}

/// The encodings [`color_layout`] knows, for error messages.
pub const COLOR_ENCODINGS: &str = "rgb8, bgr8, rgba8, bgra8 or mono8";
