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
    let io = |e: std::io::Error| Error::InvalidValue {
        location: String::new(),
        argument: "out",
        reason: format!("write failed: {e}"),
    };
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

/// Optional per-vertex attributes of [`write_mesh`].
#[derive(Debug, Clone, Copy, Default)]
pub struct MeshAttributes<'a> {
    /// Unit normals (`nx ny nz` float), one per vertex.
    pub normals: Option<&'a [[f32; 3]]>,
    /// 8-bit RGB (`red green blue` uchar), one per vertex.
    pub colors: Option<&'a [[u8; 3]]>,
}

/// Writes a triangle mesh as a binary little-endian PLY: vertices
/// (`x y z` float, then the attributes given), faces (`vertex_indices` as a
/// `uchar`-counted list of `int`).
///
/// ```
/// use d3fields_core::ply::{write_mesh, MeshAttributes};
/// let mut buf = Vec::new();
/// let colors = [[255u8, 0, 0]; 3];
/// write_mesh(&mut buf, &[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], &[[0, 1, 2]],
///     MeshAttributes { colors: Some(&colors), ..Default::default() }).unwrap();
/// assert!(String::from_utf8_lossy(&buf).contains("element face 1"));
/// ```
pub fn write_mesh(
    mut out: impl Write,
    positions_in_world: &[[f32; 3]],
    triangles: &[[u32; 3]],
    attributes: MeshAttributes<'_>,
) -> Result<()> {
    let n = positions_in_world.len();
    for (argument, len) in
        [("normals", attributes.normals.map(<[_]>::len)), ("colors", attributes.colors.map(<[_]>::len))]
    {
        if let Some(len) = len.filter(|&l| l != n) {
            return Err(Error::Shape {
                location: String::new(),
                argument,
                expected: format!("[{n}, 3]"),
                actual: format!("[{len}, 3]"),
            });
        }
    }
    if let Some(k) = triangles.iter().position(|t| t.iter().any(|&i| i as usize >= n || i > i32::MAX as u32)) {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "triangles",
            reason: format!("triangle {k} = {:?} indexes past {n} vertices", triangles[k]),
        });
    }
    let io = |e: std::io::Error| Error::io("ply output", e);
    let mut header = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
    );
    if attributes.normals.is_some() {
        header.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if attributes.colors.is_some() {
        header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    header.push_str(&format!("element face {}\nproperty list uchar int vertex_indices\nend_header\n", triangles.len()));
    out.write_all(header.as_bytes()).map_err(io)?;
    let mut buf = Vec::with_capacity(n * 27 + triangles.len() * 13);
    for k in 0..n {
        for v in positions_in_world[k] {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        if let Some(nrm) = attributes.normals {
            for v in nrm[k] {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        if let Some(c) = attributes.colors {
            buf.extend_from_slice(&c[k]);
        }
    }
    for t in triangles {
        buf.push(3);
        for &i in t {
            buf.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    out.write_all(&buf).map_err(io)
}

/// [`write_mesh`] to a file.
pub fn save_mesh(
    path: impl AsRef<std::path::Path>,
    positions_in_world: &[[f32; 3]],
    triangles: &[[u32; 3]],
    attributes: MeshAttributes<'_>,
) -> Result<()> {
    let path = path.as_ref();
    let file = std::fs::File::create(path).map_err(|e| Error::io(path.display(), e))?;
    let mut w = std::io::BufWriter::new(file);
    write_mesh(&mut w, positions_in_world, triangles, attributes)?;
    w.flush().map_err(|e| Error::io(path.display(), e))
}

/// [`write_point_cloud`] to a file.
pub fn save_point_cloud(
    path: impl AsRef<std::path::Path>,
    points_in_world: &[[f32; 3]],
    colors: &[[u8; 3]],
) -> Result<()> {
    let path = path.as_ref();
    let file = std::fs::File::create(path).map_err(|e| Error::io(path.display(), e))?;
    let mut w = std::io::BufWriter::new(file);
    write_point_cloud(&mut w, points_in_world, colors)?;
    w.flush().map_err(|e| Error::io(path.display(), e))
}
