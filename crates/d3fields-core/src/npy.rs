//! Float arrays in NumPy's `.npy` files (feature `npy`, through `npyz`): the
//! reference layout's camera files, the room scene's surface samples and the
//! benchmarks' point files.

use std::path::Path;

use npyz::WriterBuilder;

use crate::error::{Error, Result};

/// The most values an `.npy` file read here may hold (2^28, 2 GiB of
/// float64); a header claiming more is an error before anything is allocated.
pub const MAX_VALUES: u64 = 1 << 28;

/// The file's header, checked to be C order, and its shape checked against
/// [`MAX_VALUES`] and against the bytes the file holds after the header.
fn open<'a>(source: &dyn std::fmt::Display, bytes: &'a [u8]) -> Result<npyz::NpyFile<&'a [u8]>> {
    // npyz multiplies the shape out unchecked (an overflow panic in debug
    // builds, a wrapped count in release ones), so the header's shape is
    // checked here first.
    // npyz also allocates the header's declared length (a u32 in versions 2
    // and 3) before reading it, and parses it in time exponential in its
    // bracket nesting: both are checked here first too.
    if let Some((len, start)) = header_len(bytes) {
        if len.saturating_add(start) > bytes.len() {
            return Err(Error::format(
                source,
                format!("header claims {len} bytes, but the file has only {} bytes", bytes.len()),
            ));
        }
        if len > MAX_HEADER_BYTES {
            return Err(Error::format(
                source,
                format!("header claims {len} bytes, more than the limit of {MAX_HEADER_BYTES} (NumPy's default)"),
            ));
        }
        let depth = nesting_depth(bytes.get(start..start + len).unwrap_or_default());
        if depth > MAX_HEADER_NESTING {
            return Err(Error::format(
                source,
                format!("header nests brackets {depth} deep, more than the limit of {MAX_HEADER_NESTING}"),
            ));
        }
    }
    if let Some(shape) = header_shape(bytes) {
        let values = shape.iter().try_fold(1u64, |n, &d| n.checked_mul(d));
        if values.is_none_or(|n| n > MAX_VALUES) {
            return Err(Error::format(
                source,
                format!("header claims shape {shape:?}, more than the limit of {MAX_VALUES} values"),
            ));
        }
    }
    let npy = npyz::NpyFile::new(bytes).map_err(|e| Error::format(source, format!("not an .npy file: {e}")))?;
    if npy.order() != npyz::Order::C {
        return Err(Error::format(source, "Fortran order, expected C order"));
    }
    let values = npy.shape().iter().try_fold(1u64, |n, &d| n.checked_mul(d)).filter(|&n| n <= MAX_VALUES);
    let Some(values) = values else {
        return Err(Error::format(
            source,
            format!("header claims shape {:?}, more than the limit of {MAX_VALUES} values", npy.shape()),
        ));
    };
    let item = npy.dtype().num_bytes().unwrap_or(0) as u64;
    // The header is part of `bytes`, so this is a loose (but allocation-safe) bound.
    if values.saturating_mul(item) > bytes.len() as u64 {
        return Err(Error::format(
            source,
            format!(
                "header claims shape {:?} ({} bytes of data), but the file has only {} bytes",
                npy.shape(),
                values.saturating_mul(item),
                bytes.len()
            ),
        ));
    }
    Ok(npy)
}

/// The longest `.npy` header read here, in bytes: NumPy's own default
/// (`max_header_size`, since 1.24), which it keeps for the same reason.
pub const MAX_HEADER_BYTES: usize = 10_000;

/// The deepest nesting of `[`, `(` and `{` an `.npy` header may have. A
/// plain or structured dtype needs 2 to 5; npyz's header parser (a pest
/// grammar, `py_literal`) backtracks exponentially in the depth, about 2×
/// per level (16 deep: 0.15 s, 24 deep: 30 s, found by fuzzing).
pub const MAX_HEADER_NESTING: usize = 8;

/// The deepest bracket nesting in `header` (quotes are not special: a
/// bracket in a field name counts too).
fn nesting_depth(header: &[u8]) -> usize {
    let (mut depth, mut deepest) = (0usize, 0usize);
    for &b in header {
        match b {
            b'[' | b'(' | b'{' => {
                depth += 1;
                deepest = deepest.max(depth);
            }
            b']' | b')' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    deepest
}

/// The declared length of an `.npy` header and where it starts.
fn header_len(bytes: &[u8]) -> Option<(usize, usize)> {
    if bytes.get(..6)? != b"\x93NUMPY" {
        return None;
    }
    match bytes.get(6)? {
        1 => Some((u16::from_le_bytes([*bytes.get(8)?, *bytes.get(9)?]) as usize, 10)),
        _ => Some((u32::from_le_bytes(bytes.get(8..12)?.try_into().ok()?) as usize, 12)),
    }
}

/// The shape tuple of an `.npy` header's dictionary, when the header has
/// one that reads as integers (anything else is left to npyz to refuse).
fn header_shape(bytes: &[u8]) -> Option<Vec<u64>> {
    let (len, start) = header_len(bytes)?;
    let header = bytes.get(start..start.checked_add(len)?.min(bytes.len()))?;
    let text = std::str::from_utf8(header).ok()?;
    let after = &text[text.find("shape")? + 5..];
    let tuple = &after[after.find('(')? + 1..];
    let tuple = &tuple[..tuple.find(')')?];
    tuple.split(',').map(str::trim).filter(|d| !d.is_empty()).map(|d| d.parse().ok()).collect()
}

fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path.display(), e))
}

/// A float64 array of exactly `shape`, as its values in C order.
pub fn read_f64(path: impl AsRef<Path>, shape: &[u64]) -> Result<Vec<f64>> {
    let path = path.as_ref();
    parse_f64(&read_bytes(path)?, &path.display(), shape)
}

/// [`read_f64`] of a file's bytes; `source` names it in errors.
pub fn parse_f64(bytes: &[u8], source: &dyn std::fmt::Display, shape: &[u64]) -> Result<Vec<f64>> {
    let npy = open(source, bytes)?;
    let descr = npy.dtype().descr();
    if !matches!(descr.as_str(), "'<f8'" | "'>f8'") {
        return Err(Error::format(source, format!("dtype {descr}, expected float64 ('<f8')")));
    }
    if npy.shape() != shape {
        return Err(Error::format(source, format!("shape {:?}, expected {shape:?}", npy.shape())));
    }
    npy.into_vec::<f64>().map_err(|e| Error::format(source, e))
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
    parse_floats(&read_bytes(path)?, &path.display())
}

/// [`read_floats`] of a file's bytes; `source` names it in errors.
pub fn parse_floats(bytes: &[u8], source: &dyn std::fmt::Display) -> Result<(Vec<u64>, Vec<f64>)> {
    let npy = open(source, bytes)?;
    let shape = npy.shape().to_vec();
    let descr = npy.dtype().descr();
    let values = match descr.as_str() {
        "'<f8'" | "'>f8'" => npy.into_vec::<f64>(),
        "'<f4'" | "'>f4'" => npy.into_vec::<f32>().map(|v| v.into_iter().map(f64::from).collect()),
        _ => return Err(Error::format(source, format!("dtype {descr}, expected float64 or float32"))),
    }
    .map_err(|e| Error::format(source, e))?;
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
