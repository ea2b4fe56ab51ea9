//! Float arrays in NumPy's `.npy` files (feature `npy`, through `npyz`): the
//! reference layout's camera files, the room scene's surface samples and the
//! benchmarks' point files.

use std::path::Path;

use npyz::WriterBuilder;

use crate::error::{Error, Result};

/// The file's header, checked to be C order.
fn open<'a>(path: &Path, bytes: &'a [u8]) -> Result<npyz::NpyFile<&'a [u8]>> {
    let npy = npyz::NpyFile::new(bytes).map_err(|e| Error::format(path.display(), format!("not an .npy file: {e}")))?;
    if npy.order() != npyz::Order::C {
        return Err(Error::format(path.display(), "Fortran order, expected C order"));
    }
    Ok(npy)
}

fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path.display(), e))
}

/// A float64 array of exactly `shape`, as its values in C order.
pub fn read_f64(path: impl AsRef<Path>, shape: &[u64]) -> Result<Vec<f64>> {
    let path = path.as_ref();
    let bytes = read_bytes(path)?;
    let npy = open(path, &bytes)?;
    let descr = npy.dtype().descr();
    if !matches!(descr.as_str(), "'<f8'" | "'>f8'") {
        return Err(Error::format(path.display(), format!("dtype {descr}, expected float64 ('<f8')")));
    }
    if npy.shape() != shape {
        return Err(Error::format(path.display(), format!("shape {:?}, expected {shape:?}", npy.shape())));
    }
    npy.into_vec::<f64>().map_err(|e| Error::format(path.display(), e))
}

/// A float64 or float32 array of any shape: its shape and its values in C
/// order, as f64.
///
/// ```
/// use d3fields_core::npy;
/// let path = std::env::temp_dir().join("d3fields_doctest_npy.npy");
/// npy::write_f64(&path, &[2, 3], &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
/// assert_eq!(npy::read_floats(&path).unwrap(), (vec![2, 3], vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]));
/// assert!(npy::read_f64(&path, &[3, 2]).is_err());
/// ```
pub fn read_floats(path: impl AsRef<Path>) -> Result<(Vec<u64>, Vec<f64>)> {
    let path = path.as_ref();
    let bytes = read_bytes(path)?;
    let npy = open(path, &bytes)?;
    let shape = npy.shape().to_vec();
    let descr = npy.dtype().descr();
    let values = match descr.as_str() {
        "'<f8'" | "'>f8'" => npy.into_vec::<f64>(),
        "'<f4'" | "'>f4'" => npy.into_vec::<f32>().map(|v| v.into_iter().map(f64::from).collect()),
        _ => return Err(Error::format(path.display(), format!("dtype {descr}, expected float64 or float32"))),
    }
    .map_err(|e| Error::format(path.display(), e))?;
    Ok((shape, values))
}

/// Writes `data` as a float64 array of `shape` (C order).
pub fn write_f64(path: impl AsRef<Path>, shape: &[u64], data: &[f64]) -> Result<()> {
    let path = path.as_ref();
    let mut buf = Vec::new();
    let io = |e: std::io::Error| Error::io(path.display(), e);
    let mut w = npyz::WriteOptions::new().default_dtype().shape(shape).writer(&mut buf).begin_nd().map_err(io)?;
    w.extend(data.iter().copied()).map_err(io)?;
    w.finish().map_err(io)?;
    std::fs::write(path, buf).map_err(io)
}
