//! CDR framing of ROS 2 messages (`message_encoding = "cdr"`).
//!
//! A serialized message is a 4-byte encapsulation header, `00 01 00 00` for
//! little-endian plain CDR (`00 00 00 00` big-endian), then the fields in
//! definition order, each aligned to its own size (`n ∈ {1, 2, 4, 8}`)
//! counted from the byte after the header: a field at offset `o` starts at
//! `⌈o / n⌉ · n`. Strings are a `uint32` length that counts the closing NUL,
//! then the bytes; sequences a `uint32` element count, then the elements;
//! fixed arrays just the elements. The field codec is the `cdr-encoding`
//! crate (the one RustDDS uses); this module adds the header and the check
//! that a message is used up by its schema.

use serde::{Deserialize, Serialize};

/// Bytes a writer may leave after the last field (padding to 4).
const MAX_TRAILING_PADDING: usize = 3;

/// Decodes one CDR message as `T`, borrowing byte arrays from `data`.
/// The error is the reason, for the caller to put a topic and index on.
pub fn decode<'a, T: Deserialize<'a>>(data: &'a [u8]) -> std::result::Result<T, String> {
    let (header, body) = data
        .split_first_chunk::<4>()
        .ok_or_else(|| format!("{} bytes, shorter than the 4-byte CDR encapsulation header", data.len()))?;
    let (value, used) = match header[..2] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        [0x00, 0x00] => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        [a, b] => {
            return Err(format!(
                "encapsulation {a:#04x} {b:#04x} is not plain CDR (00 00 or 00 01; XCDR2 is not supported)"
            ));
        }
        _ => return Err("unreachable encapsulation header".into()),
    }
    .map_err(|e| format!("CDR decoding failed ({e}): the bytes do not match the schema"))?;
    let left = body.len().saturating_sub(used);
    if left > MAX_TRAILING_PADDING {
        return Err(format!("{left} bytes left after the message: the bytes do not match the schema"));
    }
    Ok(value)
}

/// Encodes `value` as little-endian CDR with its encapsulation header.
///
/// ```
/// use d3fields_core::ros2::cdr::{decode, encode};
/// use d3fields_core::ros2::messages::{Header, Time};
/// let h = Header { stamp: Time { sec: 3, nanosec: 7 }, frame_id: "cam".into() };
/// let bytes = encode(&h).unwrap();
/// assert_eq!(&bytes[..8], &[0, 1, 0, 0, 3, 0, 0, 0]);
/// assert_eq!(decode::<Header>(&bytes).unwrap(), h);
/// ```
pub fn encode<T: Serialize>(value: &T) -> std::result::Result<Vec<u8>, String> {
    let mut out = vec![0x00, 0x01, 0x00, 0x00];
    let body = cdr_encoding::to_vec::<T, byteorder::LittleEndian>(value).map_err(|e| e.to_string())?;
    out.extend_from_slice(&body);
    Ok(out)
}
