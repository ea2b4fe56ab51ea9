//! `write_point_cloud_ply`: a coloured point cloud as a binary PLY file
//! (binds [`d3fields_core::ply::write_point_cloud`]).

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use pyo3::prelude::*;

use crate::convert::{self, Dim};
use crate::error::{ToPyResult, compute};

/// write_point_cloud_ply(path, points, colors=None) -> None
///
/// Writes `points` (N, 3) metres (converted to float32) with `colors`
/// (N, 3) RGB bytes (integers in 0..=255; default white) to `path` as a
/// binary little-endian PLY: one `vertex` element with float `x, y, z` and
/// uchar `red, green, blue`. The file is written with the GIL released.
/// Raises `ValueError` for wrong shapes or out-of-range colours, `TypeError`
/// for float colours, `OSError` if the file cannot be created.
#[pyfunction]
#[pyo3(signature = (path, points, colors = None))]
pub fn write_point_cloud_ply(
    py: Python<'_>,
    path: PathBuf,
    points: &Bound<'_, PyAny>,
    colors: Option<&Bound<'_, PyAny>>,
) -> PyResult<()> {
    let input = convert::points(points, "points")?;
    let pts = convert::rows3(input.as_slice()?);
    let colors: Vec<[u8; 3]> = match colors.filter(|c| !c.is_none()) {
        Some(c) => convert::bytes(c, "colors", &[Dim::Is(pts.len()), Dim::Is(3)])?.as_chunks::<3>().0.to_vec(),
        None => vec![[255; 3]; pts.len()],
    };
    compute(py, move || -> PyResult<()> {
        let io = |e: std::io::Error| d3fields_core::Error::io(path.display(), e);
        let mut out = BufWriter::new(std::fs::File::create(&path).map_err(io).to_py()?);
        d3fields_core::ply::write_point_cloud(&mut out, pts, &colors).to_py()?;
        out.flush().map_err(io).to_py()?;
        Ok(())
    })?
}
