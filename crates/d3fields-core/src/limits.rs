//! The documented caps on sizes that come from input.
//!
//! Every size a caller or a file controls (descriptor channels, instance
//! channels, image sizes, output arrays) is checked against one of these
//! before anything is allocated. Over a cap the call returns
//! [`Error::TooLarge`] naming the argument and the size it would need
//! (Python raises `MemoryError`), instead of the process aborting on a failed
//! allocation or the machine swapping.
//!
//! The caps sit far above what real rigs use (DINOv2 ViT-g has 1536
//! channels, a 4K camera 8.3 M pixels) and far below what would take a
//! 24 GiB machine down.

use crate::error::{Error, Result};

/// The most descriptor channels a map, view or synthetic scene may have.
pub const MAX_CHANNELS: usize = 4096;

/// The most instance channels a view may have (labels `0..MAX_INSTANCES`).
pub const MAX_INSTANCES: usize = 4096;

/// The most pixels a camera image (or a descriptor grid) may have:
/// 2²⁶ = 8192 × 8192.
pub const MAX_IMAGE_PIXELS: usize = 1 << 26;

/// `Err` with a reader's message if a `w × h` image has more than
/// [`MAX_IMAGE_PIXELS`] (what the MCAP and ROS 2 readers check a message's
/// header against before allocating).
///
/// ```
/// use d3fields_core::limits::check_image_pixels;
/// assert!(check_image_pixels(8192, 8192).is_ok());
/// assert!(check_image_pixels(1 << 20, 1 << 20).unwrap_err().contains("MAX_IMAGE_PIXELS"));
/// ```
pub fn check_image_pixels(w: usize, h: usize) -> std::result::Result<(), String> {
    if w.saturating_mul(h) > MAX_IMAGE_PIXELS {
        return Err(format!("image {w}×{h} has more pixels than MAX_IMAGE_PIXELS = 8192 × 8192"));
    }
    Ok(())
}

/// The largest single array a call allocates for its output or workspace,
/// in bytes (2³² = 4 GiB). Larger requests are to be split by the caller
/// (query points in chunks, fewer samples).
pub const MAX_BUFFER_BYTES: usize = 1 << 32;

/// `Ok` unless `value > limit`; the error names `argument`, the value and
/// the cap (`cap_name`, e.g. `"MAX_CHANNELS"`).
///
/// ```
/// use d3fields_core::limits::{MAX_CHANNELS, check_count};
/// assert!(check_count("channels", 384, MAX_CHANNELS, "MAX_CHANNELS").is_ok());
/// assert!(check_count("channels", 1_000_000, MAX_CHANNELS, "MAX_CHANNELS").is_err());
/// ```
pub fn check_count(argument: &'static str, value: usize, limit: usize, cap_name: &str) -> Result<()> {
    if value > limit {
        return Err(Error::TooLarge {
            argument,
            reason: format!("{value} is more than the limit {limit} ({cap_name})"),
        });
    }
    Ok(())
}

/// The element count `dims[0] × dims[1] × …` of a buffer of `elem_bytes`-byte
/// elements, or [`Error::TooLarge`] if it overflows or needs more than
/// [`MAX_BUFFER_BYTES`]. `what` says what the buffer is (e.g. `"the masks
/// output"`), the error names `argument` and the bytes it would need.
///
/// ```
/// use d3fields_core::limits::buffer_len;
/// assert_eq!(buffer_len("points", "the features output", &[1000, 384], 4).unwrap(), 384_000);
/// assert!(buffer_len("points", "the features output", &[1 << 30, 384], 4).is_err());
/// ```
pub fn buffer_len(argument: &'static str, what: &str, dims: &[usize], elem_bytes: usize) -> Result<usize> {
    let elements = dims.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d));
    let bytes = elements.and_then(|e| e.checked_mul(elem_bytes));
    match (elements, bytes) {
        (Some(e), Some(b)) if b <= MAX_BUFFER_BYTES => Ok(e),
        _ => {
            let needed: u128 = dims.iter().map(|&d| d as u128).product::<u128>() * elem_bytes as u128;
            let shape: Vec<String> = dims.iter().map(usize::to_string).collect();
            Err(Error::TooLarge {
                argument,
                reason: format!(
                    "{what} would need {} × {elem_bytes} bytes = {:.3} GB, more than the limit of {:.3} GB \
                     (MAX_BUFFER_BYTES)",
                    shape.join(" × "),
                    needed as f64 / 1e9,
                    MAX_BUFFER_BYTES as f64 / 1e9
                ),
            })
        }
    }
}

/// A vector of `len` copies of `value`, or [`Error::TooLarge`] naming
/// `argument` if the allocator refuses (memory exhausted) instead of the
/// process aborting. Call [`buffer_len`] first for the documented cap.
pub fn try_filled<T: Clone>(argument: &'static str, len: usize, value: T) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| Error::TooLarge {
        argument,
        reason: format!("could not allocate {len} elements of {} bytes: out of memory", std::mem::size_of::<T>()),
    })?;
    v.resize(len, value);
    Ok(v)
}
