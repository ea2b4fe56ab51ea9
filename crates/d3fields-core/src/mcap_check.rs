//! Structural checks of an MCAP file before the `mcap` crate reads it.
//!
//! The `mcap` crate (0.26) trusts the lengths inside a file: a string's
//! `u32` length is reserved before its bytes are read (up to 4 GiB), a
//! chunk's `uncompressed_size` sizes its decompression buffer, an attachment
//! shorter than its CRC underflows a subtraction, and a record claiming more
//! bytes than its chunk holds overflows one (found by fuzzing, see
//! `fuzz/README.md`). [`check`] walks the file once and refuses it unless
//! every length fits in what holds it:
//!
//! * the file starts with the magic; records are `[opcode u8][len u64 LE]
//!   [body]`, and each body lies inside the file (or inside its chunk);
//! * the fields of each record the specification defines fit in its body:
//!   strings (`u32` length, bytes), byte arrays (`u32` or `u64` length),
//!   maps and arrays (`u32` length in bytes) holding whole entries;
//! * a chunk's compression is `""`, `"zstd"` or `"lz4"`; its records fit in
//!   its body; a compressed chunk's `uncompressed_size` is at most
//!   [`MAX_CHUNK_BYTES`] and is what its records decompress to (read with
//!   that bound, so a lying header costs no memory); and the records inside
//!   are checked the same way, where only schemas, channels, messages and
//!   records of unknown opcodes may appear.
//!
//! The walk stops at the footer. CRCs, indexes and the summary's offsets are
//! not checked here (the `mcap` crate reports them, and the readers of this
//! crate read linearly). A file that passes costs one extra decompression of
//! its chunks.

use std::borrow::Cow;
use std::io::Read;

use mcap::records::op;

/// The most bytes a compressed chunk may decompress to (2³⁰ = 1 GiB: a
/// chunk holds a few messages, and a raw 8192 × 8192 `32FC1` depth image is
/// 256 MiB).
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// `Ok` when every length in `file` fits (module documentation); otherwise
/// one sentence naming the record, its byte offset and the length that does
/// not fit.
///
/// ```
/// use d3fields_core::mcap_check::check;
/// assert!(check(b"not an mcap").unwrap_err().contains("magic"));
/// // The magic, then a Header record whose profile string claims 4 GiB.
/// let mut file = mcap::MAGIC.to_vec();
/// file.extend([0x01, 4, 0, 0, 0, 0, 0, 0, 0, 0xff, 0xff, 0xff, 0xff]);
/// let err = check(&file).unwrap_err();
/// assert!(err.contains("Header record at byte 8") && err.contains("profile"), "{err}");
/// ```
pub fn check(file: &[u8]) -> Result<(), String> {
    let magic = mcap::MAGIC;
    if !file.starts_with(magic) {
        return Err("the file does not start with the MCAP magic".into());
    }
    records(file, magic.len(), file.len(), Place::File)
}

/// Where records are walked: the file (chunks allowed, the walk ends at the
/// footer) or a chunk's records.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Place {
    File,
    Chunk,
}

/// Checks the records of `bytes[start..stop]` (the file after its magic,
/// or a chunk's decompressed records from 0); messages give offsets into
/// `bytes`.
fn records(bytes: &[u8], start: usize, stop: usize, place: Place) -> Result<(), String> {
    let mut at = start;
    while at < stop {
        let left = stop - at;
        // Formatted only for an error.
        let where_ = || match place {
            Place::File => format!("byte {at}"),
            Place::Chunk => format!("byte {at} of a chunk's records"),
        };
        if left < 9 {
            return Err(format!("{left} bytes at {} are not a whole record header (9 bytes)", where_()));
        }
        let opcode = bytes[at];
        let known = name(opcode);
        let record = known.unwrap_or("unknown");
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().map_err(|_| "record header".to_string())?);
        let body_len = usize::try_from(len)
            .ok()
            .filter(|&n| n <= left - 9)
            .ok_or_else(|| format!("{record} record at {} claims {len} bytes, only {} are left", where_(), left - 9))?;
        let body = &bytes[at + 9..at + 9 + body_len];
        let allowed_in_chunk = matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) || known.is_none();
        if place == Place::Chunk && !allowed_in_chunk {
            return Err(format!("{record} record at {} is inside a chunk", where_()));
        }
        fields(opcode, body).map_err(|e| format!("{record} record at {}: {e}", where_()))?;
        if place == Place::File && opcode == op::FOOTER {
            return Ok(());
        }
        at += 9 + body_len;
    }
    Ok(())
}

/// The record's name in the specification; `None` for an opcode it does
/// not define (skipped, as the specification asks).
fn name(opcode: u8) -> Option<&'static str> {
    Some(match opcode {
        op::HEADER => "Header",
        op::FOOTER => "Footer",
        op::SCHEMA => "Schema",
        op::CHANNEL => "Channel",
        op::MESSAGE => "Message",
        op::CHUNK => "Chunk",
        op::MESSAGE_INDEX => "MessageIndex",
        op::CHUNK_INDEX => "ChunkIndex",
        op::ATTACHMENT => "Attachment",
        op::ATTACHMENT_INDEX => "AttachmentIndex",
        op::STATISTICS => "Statistics",
        op::METADATA => "Metadata",
        op::METADATA_INDEX => "MetadataIndex",
        op::SUMMARY_OFFSET => "SummaryOffset",
        op::DATA_END => "DataEnd",
        _ => return None,
    })
}

/// Checks that the fields of a record with `opcode` fit in `body` (and, for
/// a chunk, its records).
fn fields(opcode: u8, body: &[u8]) -> Result<(), String> {
    let mut f = Fields { body, at: 0 };
    match opcode {
        op::HEADER => {
            f.string("profile")?;
            f.string("library")?;
        }
        op::FOOTER => f.skip(8 + 8 + 4, "summary offsets and CRC")?,
        op::SCHEMA => {
            f.skip(2, "id")?;
            f.string("name")?;
            f.string("encoding")?;
            f.bytes32("data")?;
        }
        op::CHANNEL => {
            f.skip(2 + 2, "id and schema id")?;
            f.string("topic")?;
            f.string("message_encoding")?;
            f.string_map("metadata")?;
        }
        op::MESSAGE => f.skip(2 + 4 + 8 + 8, "header")?,
        op::CHUNK => chunk(&mut f)?,
        op::MESSAGE_INDEX => {
            f.skip(2, "channel id")?;
            f.entries("records", 16)?;
        }
        op::CHUNK_INDEX => {
            f.skip(4 * 8, "times and chunk offset")?;
            f.entries("message_index_offsets", 2 + 8)?;
            f.skip(8, "message_index_length")?;
            f.string("compression")?;
            f.skip(8 + 8, "sizes")?;
        }
        op::ATTACHMENT => {
            f.skip(8 + 8, "times")?;
            f.string("name")?;
            f.string("media_type")?;
            f.bytes64("data")?;
            f.skip(4, "crc")?;
        }
        op::ATTACHMENT_INDEX => {
            f.skip(5 * 8, "offsets, times and size")?;
            f.string("name")?;
            f.string("media_type")?;
        }
        op::STATISTICS => {
            f.skip(8 + 2 + 4 * 4 + 8 + 8, "counts and times")?;
            f.entries("channel_message_counts", 2 + 8)?;
        }
        op::METADATA => {
            f.string("name")?;
            f.string_map("metadata")?;
        }
        op::METADATA_INDEX => {
            f.skip(8 + 8, "offset and length")?;
            f.string("name")?;
        }
        op::SUMMARY_OFFSET => f.skip(1 + 8 + 8, "group")?,
        op::DATA_END => f.skip(4, "data_section_crc")?,
        _ => {}
    }
    Ok(())
}

/// A chunk: its header, then its records (decompressed with a bound).
fn chunk(f: &mut Fields<'_>) -> Result<(), String> {
    f.skip(8 + 8, "times")?;
    let uncompressed_size = f.u64("uncompressed_size")?;
    f.skip(4, "uncompressed_crc")?;
    let compression = f.string("compression")?;
    let data = f.bytes64("records")?;
    let records_bytes = chunk_records(compression, data, uncompressed_size)?;
    records(&records_bytes, 0, records_bytes.len(), Place::Chunk)
}

/// The records of a chunk, decompressed when `compression` says so.
fn chunk_records<'a>(compression: &[u8], data: &'a [u8], uncompressed_size: u64) -> Result<Cow<'a, [u8]>, String> {
    if compression.is_empty() {
        return Ok(Cow::Borrowed(data));
    }
    if uncompressed_size > MAX_CHUNK_BYTES {
        return Err(format!(
            "uncompressed_size {uncompressed_size} is more than the limit {MAX_CHUNK_BYTES} (MAX_CHUNK_BYTES)"
        ));
    }
    let decoder: Box<dyn Read + '_> = match compression {
        b"zstd" => Box::new(zstd::stream::read::Decoder::with_buffer(data).map_err(|e| format!("zstd: {e}"))?),
        b"lz4" => Box::new(lz4::Decoder::new(data).map_err(|e| format!("lz4: {e}"))?),
        other => return Err(format!("unsupported compression `{}`", String::from_utf8_lossy(other))),
    };
    let mut out = Vec::new();
    decoder
        .take(uncompressed_size + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("the records do not decompress: {e}"))?;
    if out.len() as u64 > uncompressed_size {
        return Err(format!("the records decompress to more than the {uncompressed_size} bytes of uncompressed_size"));
    }
    if (out.len() as u64) < uncompressed_size {
        return Err(format!(
            "the records decompress to {} bytes, not the {uncompressed_size} of uncompressed_size",
            out.len()
        ));
    }
    Ok(Cow::Owned(out))
}

/// A cursor over a record's body.
struct Fields<'a> {
    body: &'a [u8],
    at: usize,
}

impl<'a> Fields<'a> {
    /// The next `n` bytes, or an error naming the field.
    fn take(&mut self, n: u64, what: &str) -> Result<&'a [u8], String> {
        let left = self.body.len() - self.at;
        match usize::try_from(n) {
            Ok(n) if n <= left => {
                let out = &self.body[self.at..self.at + n];
                self.at += n;
                Ok(out)
            }
            _ => Err(format!("`{what}` needs {n} bytes at byte {} of the record, only {left} are left", self.at)),
        }
    }

    fn skip(&mut self, n: u64, what: &str) -> Result<(), String> {
        self.take(n, what).map(|_| ())
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn u64(&mut self, what: &str) -> Result<u64, String> {
        let b = self.take(8, what)?;
        Ok(u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
    }

    /// A string: `u32` length, then its bytes.
    fn string(&mut self, what: &str) -> Result<&'a [u8], String> {
        let n = self.u32(what)?;
        self.take(u64::from(n), what)
    }

    /// Bytes with a `u32` length.
    fn bytes32(&mut self, what: &str) -> Result<&'a [u8], String> {
        self.string(what)
    }

    /// Bytes with a `u64` length.
    fn bytes64(&mut self, what: &str) -> Result<&'a [u8], String> {
        let n = self.u64(what)?;
        self.take(n, what)
    }

    /// A map or array of fixed-size entries: `u32` length in bytes, a
    /// multiple of `entry` bytes.
    fn entries(&mut self, what: &str, entry: u32) -> Result<(), String> {
        let n = self.u32(what)?;
        if n % entry != 0 {
            return Err(format!("`{what}` is {n} bytes, not whole entries of {entry} bytes"));
        }
        self.skip(u64::from(n), what)
    }

    /// A map of strings to strings: `u32` length in bytes, then key and
    /// value strings that fill it exactly.
    fn string_map(&mut self, what: &str) -> Result<(), String> {
        let n = self.u32(what)?;
        let mut map = Fields { body: self.take(u64::from(n), what)?, at: 0 };
        while map.at < map.body.len() {
            map.string(what).and_then(|_| map.string(what)).map_err(|e| format!("in `{what}`: {e}"))?;
        }
        Ok(())
    }
}
