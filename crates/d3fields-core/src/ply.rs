//! Binary little-endian PLY output of coloured point clouds.

use std::io::Write;

use crate::error::{Error, Result};

/// Writes `points_in_world` with per-point 8-bit RGB colours as a binary
/// little-endian PLY (`x y z` float, `red green blue` uchar).
///
/// ```
/// let mut buf = Vec::new();
/// d3fields_core::ply::write_point_cloud(&mut buf, &[[0.0, 1.0, 2.0]], &[[255, 0, 0]]).unwrap();
/// assert!(buf.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
/// ```
pub fn write_point_cloud(mut out: impl Write, points_in_world: &[[f32; 3]], colors: &[[u8; 3]]) -> Result<()> {
    if colors.len() != points_in_world.len() {
        return Err(Error::Shape {
            location: String::new(),
            argument: "colors",
            expected: format!("[{}, 3]", points_in_world.len()),
            actual: format!("[{}, 3]", colors.len()),
        });
    }
    let io = |e: std::io::Error| Error::InvalidValue { location: String::new(), argument: "out", reason: format!("write failed: {e}") };
    let header = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
        points_in_world.len()
    );
    out.write_all(header.as_bytes()).map_err(io)?;
    let mut buf = Vec::with_capacity(points_in_world.len() * 15);
    for (p, c) in points_in_world.iter().zip(colors) {
        for v in p {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        buf.extend_from_slice(c);
    }
    out.write_all(&buf).map_err(io)
}
