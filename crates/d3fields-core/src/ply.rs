//! Binary little-endian PLY output of coloured point clouds and meshes.
//!
//! The body is fixed-size rows (vertices, then faces), encoded in parallel in
//! batches of 65 536 rows and written with one `write_all` per batch: no
//! per-value formatting and no copy of the whole file in memory (an 8.4 M
//! vertex room mesh with normals and colours is 440 MB of PLY).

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
    write_rows(&mut out, &mut Vec::new(), points_in_world.len(), 15, |k, row| {
        put3(&mut row[..12], points_in_world[k].map(f32::to_bits));
        row[12..].copy_from_slice(&colors[k]);
    })
    .map_err(io)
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
    let (normals, colors) = (attributes.normals, attributes.colors);
    let stride = 12 + if normals.is_some() { 12 } else { 0 } + if colors.is_some() { 3 } else { 0 };
    let mut buf = Vec::new();
    write_rows(&mut out, &mut buf, n, stride, |k, row| {
        put3(&mut row[..12], positions_in_world[k].map(f32::to_bits));
        let mut at = 12;
        if let Some(nrm) = normals {
            put3(&mut row[at..at + 12], nrm[k].map(f32::to_bits));
            at += 12;
        }
        if let Some(c) = colors {
            row[at..at + 3].copy_from_slice(&c[k]);
        }
    })
    .map_err(io)?;
    write_rows(&mut out, &mut buf, triangles.len(), 13, |k, row| {
        row[0] = 3;
        put3(&mut row[1..], triangles[k]);
    })
    .map_err(io)
}

/// Rows encoded per [`write_rows`] batch: a few MB of buffer however large
/// the mesh (the whole file is never held in memory).
const ROWS_PER_BATCH: usize = 1 << 16;

/// Rows per parallel task inside a batch.
const ROWS_PER_TASK: usize = 4096;

/// Writes `rows` fixed-size binary rows of `stride` bytes, `encode(k, row)`
/// filling row `k`, in batches of [`ROWS_PER_BATCH`] encoded in parallel into
/// `buf` and written with one `write_all` each.
fn write_rows(
    out: &mut impl Write,
    buf: &mut Vec<u8>,
    rows: usize,
    stride: usize,
    encode: impl Fn(usize, &mut [u8]) + Sync,
) -> std::io::Result<()> {
    use rayon::prelude::*;
    for start in (0..rows).step_by(ROWS_PER_BATCH) {
        let len = ROWS_PER_BATCH.min(rows - start);
        buf.resize(len * stride, 0);
        buf.par_chunks_mut(ROWS_PER_TASK * stride).enumerate().for_each(|(task, bytes)| {
            let first = start + task * ROWS_PER_TASK;
            for (j, row) in bytes.chunks_exact_mut(stride).enumerate() {
                encode(first + j, row);
            }
        });
        out.write_all(buf)?;
    }
    Ok(())
}

/// `row[..12]` = the little-endian bytes of three 4-byte words (`f32` bits,
/// or the `u32` indices that [`write_mesh`] checked fit an `i32`).
fn put3(row: &mut [u8], words: [u32; 3]) {
    for (dst, w) in row.chunks_exact_mut(4).zip(words) {
        dst.copy_from_slice(&w.to_le_bytes());
    }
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
