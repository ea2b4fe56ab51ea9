//! The messages of an MCAP file held in memory, found without copying them
//! when no chunk is compressed (rosbag2's default).
//!
//! An MCAP file is the 8-byte magic, records `[opcode u8][length u64
//! LE][body]`, and the magic again after the footer. A chunk's body is its
//! header (start and end time u64, uncompressed size u64, CRC u32,
//! compression string, compressed size u64) followed by the last
//! `compressed size` bytes: records again. A message body is channel id
//! u16, sequence u32, log and publish time u64, then its data. Schemas and
//! channels are parsed with the `mcap` crate's `parse_record`; messages are
//! kept as byte ranges of the file.

use std::collections::HashMap;
use std::ops::Range;

use mcap::records::{Record, op};

/// A channel: topic, schema name, message encoding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Topic.
    pub topic: String,
    /// Schema name (empty without a schema).
    pub schema: String,
    /// Message encoding, e.g. `cdr`.
    pub encoding: String,
}

/// The messages of a file in file order: channel and data range.
#[derive(Debug, Clone, Default)]
pub struct Scan {
    /// Channels by id.
    pub channels: HashMap<u16, ChannelInfo>,
    /// `(channel id, data range in the file)`.
    pub messages: Vec<(u16, Range<usize>)>,
}

/// Bytes of a message body before its data.
const MESSAGE_HEADER: usize = 2 + 4 + 8 + 8;

fn u64_at(file: &[u8], at: usize) -> Option<u64> {
    let b = file.get(at..at.checked_add(8)?)?;
    Some(u64::from_le_bytes(b.try_into().ok()?))
}

/// `Some` scan when the file is well formed and no chunk is compressed;
/// `None` otherwise (a compressed chunk, or anything malformed: the caller
/// then reads the file with the `mcap` crate's streaming reader, which
/// decompresses and reports the error).
pub fn scan(file: &[u8]) -> Option<Scan> {
    let magic = mcap::MAGIC;
    if file.len() < 2 * magic.len() || file.get(..magic.len())? != magic {
        return None;
    }
    let mut out = Scan::default();
    let mut schemas: HashMap<u16, (String, String)> = HashMap::new();
    let end = records(file, magic.len(), file.len(), &mut out, &mut schemas, true)?;
    (file.get(end..)? == magic).then_some(out)
}

/// Walks the records of `file[start..stop]`; returns where the walk ended
/// (after the footer at top level).
fn records(
    file: &[u8],
    start: usize,
    stop: usize,
    out: &mut Scan,
    schemas: &mut HashMap<u16, (String, String)>,
    top: bool,
) -> Option<usize> {
    let mut pos = start;
    while pos < stop {
        let opcode = *file.get(pos)?;
        let len = usize::try_from(u64_at(file, pos + 1)?).ok()?;
        let body_start = pos + 9;
        let body_end = body_start.checked_add(len)?;
        if body_end > stop {
            return None;
        }
        let body = file.get(body_start..body_end)?;
        match opcode {
            op::SCHEMA => match mcap::parse_record(opcode, body).ok()? {
                Record::Schema { header, .. } => {
                    schemas.insert(header.id, (header.name, header.encoding));
                }
                _ => return None,
            },
            op::CHANNEL => match mcap::parse_record(opcode, body).ok()? {
                Record::Channel(c) => {
                    let schema = match c.schema_id {
                        0 => String::new(),
                        id => schemas.get(&id)?.0.clone(),
                    };
                    out.channels.insert(c.id, ChannelInfo { topic: c.topic, schema, encoding: c.message_encoding });
                }
                _ => return None,
            },
            op::MESSAGE => {
                if len < MESSAGE_HEADER {
                    return None;
                }
                let channel = u16::from_le_bytes([*body.first()?, *body.get(1)?]);
                if !out.channels.contains_key(&channel) {
                    return None;
                }
                out.messages.push((channel, body_start + MESSAGE_HEADER..body_end));
            }
            op::CHUNK if top => match mcap::parse_record(opcode, body).ok()? {
                Record::Chunk { header, .. } => {
                    if !header.compression.is_empty() {
                        return None;
                    }
                    let size = usize::try_from(header.compressed_size).ok()?;
                    let data_start = body_end.checked_sub(size)?;
                    if data_start < body_start || records(file, data_start, body_end, out, schemas, false)? != body_end
                    {
                        return None;
                    }
                }
                _ => return None,
            },
            op::FOOTER if top => return Some(body_end),
            op::CHUNK | op::FOOTER => return None,
            _ => {}
        }
        pos = body_end;
    }
    if top { None } else { Some(pos) }
}
