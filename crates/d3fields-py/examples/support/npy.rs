//! A minimal `.npy` (format 1.0) writer for the golden examples:
//! little-endian `f32`, `f64`, `u32`, `u16` and `bool` arrays. Each example
//! uses some of them.
#![allow(dead_code)]

use std::io::Write;
use std::path::Path;

fn write_npy(path: &Path, descr: &str, shape: &[usize], bytes: &[u8]) -> std::io::Result<()> {
    let dims: Vec<String> = shape.iter().map(|n| n.to_string()).collect();
    let shape = if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut f = std::fs::File::create(path)?;
    f.write_all(b"\x93NUMPY\x01\x00")?;
    f.write_all(&(header.len() as u16).to_le_bytes())?;
    f.write_all(header.as_bytes())?;
    f.write_all(bytes)
}

/// Writes `v` as a little-endian float32 array of `shape`.
pub fn f32s(path: &Path, shape: &[usize], v: &[f32]) -> std::io::Result<()> {
    write_npy(path, "<f4", shape, &v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>())
}

/// Writes `v` as a little-endian float64 array of `shape`.
pub fn f64s(path: &Path, shape: &[usize], v: &[f64]) -> std::io::Result<()> {
    write_npy(path, "<f8", shape, &v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>())
}

/// Writes `v` as a little-endian uint32 array of `shape`.
pub fn u32s(path: &Path, shape: &[usize], v: &[u32]) -> std::io::Result<()> {
    write_npy(path, "<u4", shape, &v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>())
}

/// Writes `v` as a little-endian uint16 array of `shape`.
pub fn u16s(path: &Path, shape: &[usize], v: &[u16]) -> std::io::Result<()> {
    write_npy(path, "<u2", shape, &v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>())
}

/// Writes `v` as a numpy bool array of `shape`.
pub fn bools(path: &Path, shape: &[usize], v: &[bool]) -> std::io::Result<()> {
    write_npy(path, "|b1", shape, &v.iter().map(|&b| b as u8).collect::<Vec<u8>>())
}
