//! Pixels of `sensor_msgs/msg/Image` and `CompressedImage` as the crate's
//! images: depth as f32 metres (`H × W`, 0 = no reading), colour as f32 RGB
//! in \[0, 1\] (`H × W × 3`).
//!
//! Row `v` of an `Image` starts at byte `v · step` and holds `W` pixels of
//! `bpp` bytes; bytes `W · bpp .. step` of a row are padding. The message
//! must carry at least `step · H` bytes, with `step ≥ W · bpp`.
//!
//! | encoding | bytes | value |
//! |---|---|---|
//! | `16UC1` (or `mono16`) | 2 | millimetres: `d = v · 10⁻³` m, `v = 0` → no reading |
//! | `32FC1` | 4 | metres; NaN, ±∞ and 0 → no reading (stored as 0) |
//! | `rgb8`, `bgr8`, `rgba8`, `bgra8`, `mono8` | 3, 3, 4, 4, 1 | `c / 255` per channel, alpha dropped, mono repeated |
//!
//! Multi-byte values are big-endian when `is_bigendian != 0`.

use std::io::Cursor;

use super::messages::{CompressedImage, Image};

/// The most pixels an image may have: the cameras' limit,
/// [`crate::limits::MAX_IMAGE_PIXELS`] (8192 × 8192); larger sizes in a
/// message are refused before anything is allocated.
pub const MAX_PIXELS: usize = crate::limits::MAX_IMAGE_PIXELS;

/// A decoded image: `W`, `H` and its `H × W × channels` values.
#[derive(Debug, Clone, PartialEq)]
pub struct Pixels {
    /// Columns W.
    pub width: usize,
    /// Rows H.
    pub height: usize,
    /// Row-major values (depth: metres; colour: RGB in \[0, 1\]).
    pub values: Vec<f32>,
}

/// Whether `encoding` is one of the depth encodings read here.
pub fn is_depth_encoding(encoding: &str) -> bool {
    matches!(encoding, "16UC1" | "mono16" | "32FC1")
}

/// `W × H` checked against [`MAX_PIXELS`] ([`crate::limits::check_image_pixels`]).
fn checked_size(width: u32, height: u32) -> Result<(usize, usize), String> {
    let (w, h) = (width as usize, height as usize);
    if w == 0 || h == 0 {
        return Err(format!("empty image {w}×{h}"));
    }
    crate::limits::check_image_pixels(w, h)?;
    Ok((w, h))
}

/// The `H` rows of `W · bpp` bytes of `img`, after checking `step` and the
/// data length.
fn rows<'a>(img: &Image<'a>, bpp: usize) -> Result<(usize, usize, impl Iterator<Item = &'a [u8]>), String> {
    let (w, h) = checked_size(img.width, img.height)?;
    let step = img.step as usize;
    let row_bytes = w * bpp;
    if step < row_bytes {
        return Err(format!("step {step} is less than width {w} × {bpp} bytes per pixel ({})", img.encoding));
    }
    let data: &'a [u8] = img.data.0;
    let needed = step.checked_mul(h).ok_or_else(|| format!("step {step} × height {h} overflows"))?;
    if needed > data.len() {
        return Err(format!("step {step} × height {h} = {needed} bytes exceeds the {} bytes of data", data.len()));
    }
    Ok((w, h, (0..h).map(move |v| &data[v * step..v * step + row_bytes])))
}

/// Depth in metres from a `16UC1`/`mono16` (mm) or `32FC1` (m) image.
///
/// ```
/// use d3fields_core::ros2::image::depth_m;
/// use d3fields_core::ros2::messages::{Bytes, Header, Image};
/// let data = [0xe8, 0x03, 0, 0]; // 1000 mm, no reading
/// let img = Image { header: Header::default(), height: 1, width: 2, encoding: "16UC1".into(),
///                   is_bigendian: 0, step: 4, data: Bytes(&data) };
/// assert_eq!(depth_m(&img).unwrap().values, vec![1.0, 0.0]);
/// ```
pub fn depth_m(img: &Image<'_>) -> Result<Pixels, String> {
    let big = img.is_bigendian != 0;
    let mut out = Vec::new();
    let (width, height) = match img.encoding.as_str() {
        "16UC1" | "mono16" => {
            let (w, h, rows) = rows(img, 2)?;
            out.reserve_exact(w * h);
            for row in rows {
                out.extend(row.chunks_exact(2).map(|b| {
                    let mm = if big { u16::from_be_bytes([b[0], b[1]]) } else { u16::from_le_bytes([b[0], b[1]]) };
                    f32::from(mm) * 1e-3
                }));
            }
            (w, h)
        }
        "32FC1" => {
            let (w, h, rows) = rows(img, 4)?;
            out.reserve_exact(w * h);
            for row in rows {
                out.extend(row.chunks_exact(4).map(|b| {
                    let b = [b[0], b[1], b[2], b[3]];
                    let d = if big { f32::from_be_bytes(b) } else { f32::from_le_bytes(b) };
                    if d.is_finite() { d } else { 0.0 }
                }));
            }
            (w, h)
        }
        e => return Err(format!("unsupported depth encoding `{e}` (16UC1, mono16 or 32FC1)")),
    };
    Ok(Pixels { width, height, values: out })
}

/// RGB in \[0, 1\] from an `rgb8`, `bgr8`, `rgba8`, `bgra8` or `mono8` image.
///
/// ```
/// use d3fields_core::ros2::image::color_rgb;
/// use d3fields_core::ros2::messages::{Bytes, Header, Image};
/// let data = [255, 0, 51, 9]; // one bgr8 pixel and a padding byte
/// let img = Image { header: Header::default(), height: 1, width: 1, encoding: "bgr8".into(),
///                   is_bigendian: 0, step: 4, data: Bytes(&data) };
/// assert_eq!(color_rgb(&img).unwrap().values, vec![0.2, 0.0, 1.0]);
/// ```
pub fn color_rgb(img: &Image<'_>) -> Result<Pixels, String> {
    let (bpp, order) = crate::pixel_format::color_layout(&img.encoding).ok_or_else(|| {
        format!("unsupported colour encoding `{}` ({})", img.encoding, crate::pixel_format::COLOR_ENCODINGS)
    })?;
    let lut = byte_lut();
    let (w, h, rows) = rows(img, bpp)?;
    let mut out = Vec::with_capacity(w * h * 3);
    for row in rows {
        if bpp == 3 && order == [0, 1, 2] {
            out.extend(row.iter().map(|&b| lut[b as usize]));
        } else {
            for px in row.chunks_exact(bpp) {
                out.extend(order.iter().map(|&c| lut[px[c] as usize]));
            }
        }
    }
    Ok(Pixels { width: w, height: h, values: out })
}

/// `c / 255` for every byte `c` (the same f32 as the division).
fn byte_lut() -> [f32; 256] {
    std::array::from_fn(|c| c as f32 / 255.0)
}

/// RGB in \[0, 1\] from a JPEG or PNG `CompressedImage` (8-bit colour or
/// grey; the format field's `jpeg`/`png` and the data's magic bytes must
/// agree with a format the `image` crate reads). `compressedDepth` (the
/// depth plugin's PNG with a header) is refused as unsupported.
pub fn compressed_rgb(img: &CompressedImage<'_>) -> Result<Pixels, String> {
    let format = img.format.to_ascii_lowercase();
    if format.contains("compresseddepth") {
        return Err(format!("unsupported CompressedImage format `{}` (compressedDepth)", img.format));
    }
    let kind = if format.contains("jpeg") || format.contains("jpg") {
        image::ImageFormat::Jpeg
    } else if format.contains("png") {
        image::ImageFormat::Png
    } else {
        return Err(format!("unsupported CompressedImage format `{}` (jpeg or png)", img.format));
    };
    let mut reader = image::ImageReader::with_format(Cursor::new(img.data.0), kind);
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(1 << 16);
    limits.max_image_height = Some(1 << 16);
    limits.max_alloc = Some((MAX_PIXELS as u64) * 4);
    reader.limits(limits);
    let decoded = reader.decode().map_err(|e| format!("cannot decode the {kind:?} data: {e}"))?;
    let (w, h) = checked_size(decoded.width(), decoded.height())?;
    let lut = byte_lut();
    let values = decoded.into_rgb8().into_raw().iter().map(|&b| lut[b as usize]).collect();
    Ok(Pixels { width: w, height: h, values })
}
