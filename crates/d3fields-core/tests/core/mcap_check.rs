//! `mcap_check::check` against files the writers make (accepted, for each
//! compression) and hand-made files whose lengths lie (refused, by the
//! check and by both readers that call it, with no panic).

use std::borrow::Cow;
use std::collections::BTreeMap;

use d3fields_core::mcap_check::{MAX_CHUNK_BYTES, check};
use d3fields_core::record::Replay;
use d3fields_core::ros2::{Bag, TopicLayout};
use mcap::records::op;

/// A file the `mcap` crate writes: one schema, one channel with metadata,
/// three messages, an attachment and a metadata record, chunks compressed
/// with `compression`.
fn written(compression: Option<mcap::Compression>) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut w = mcap::WriteOptions::new().compression(compression).create(std::io::Cursor::new(&mut out)).unwrap();
        let schema = w.add_schema("s", "jsonschema", b"{}").unwrap();
        let metadata = BTreeMap::from([("k".to_string(), "v".to_string())]);
        let channel = w.add_channel(schema, "/t", "json", &metadata).unwrap();
        for t in 0..3u64 {
            let header =
                mcap::records::MessageHeader { channel_id: channel, sequence: t as u32, log_time: t, publish_time: t };
            w.write_to_known_channel(&header, &vec![b'x'; 1000 + t as usize]).unwrap();
        }
        let attachment = mcap::Attachment {
            log_time: 1,
            create_time: 1,
            name: "a".into(),
            media_type: "text/plain".into(),
            data: Cow::Borrowed(b"hello"),
        };
        w.attach(&attachment).unwrap();
        w.write_metadata(&mcap::records::Metadata { name: "m".into(), metadata }).unwrap();
        w.finish().unwrap();
    }
    out
}

#[test]
fn files_the_writers_make_pass() {
    for compression in [None, Some(mcap::Compression::Zstd), Some(mcap::Compression::Lz4)] {
        let file = written(compression);
        check(&file).unwrap_or_else(|e| panic!("{compression:?}: {e}"));
        // And the crate reads them (the check refuses nothing it reads).
        assert_eq!(mcap::MessageStream::new(&file).unwrap().count(), 3);
    }
}

fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut out = vec![opcode];
    out.extend((body.len() as u64).to_le_bytes());
    out.extend(body);
    out
}

fn string(s: &[u8]) -> Vec<u8> {
    let mut out = (s.len() as u32).to_le_bytes().to_vec();
    out.extend(s);
    out
}

/// The magic, a Header, `records`, a Footer, the magic.
fn file_of(records: &[Vec<u8>]) -> Vec<u8> {
    let mut out = mcap::MAGIC.to_vec();
    out.extend(record(op::HEADER, &[string(b"ros2"), string(b"test")].concat()));
    for r in records {
        out.extend(r);
    }
    out.extend(record(op::FOOTER, &[0u8; 20]));
    out.extend(mcap::MAGIC);
    out
}

/// A Channel record of `topic`, schema 0, no metadata.
fn channel(topic: &[u8]) -> Vec<u8> {
    record(op::CHANNEL, &[vec![1, 0, 0, 0], string(topic), string(b"cdr"), 0u32.to_le_bytes().to_vec()].concat())
}

fn message(len: usize) -> Vec<u8> {
    record(op::MESSAGE, &[vec![1, 0], vec![0; 4 + 8 + 8], vec![7; len]].concat())
}

/// A Chunk record holding `records` (already compressed with `compression`)
/// whose header claims `uncompressed_size`.
fn chunk(compression: &[u8], uncompressed_size: u64, records: &[u8]) -> Vec<u8> {
    let body = [
        vec![0; 16],
        uncompressed_size.to_le_bytes().to_vec(),
        vec![0; 4],
        string(compression),
        (records.len() as u64).to_le_bytes().to_vec(),
        records.to_vec(),
    ]
    .concat();
    record(op::CHUNK, &body)
}

fn zstd(bytes: &[u8]) -> Vec<u8> {
    zstd::encode_all(bytes, 3).unwrap()
}

/// Each of these lies about a length; each is refused by the check (with
/// `words` in the message) and by both readers, without a panic.
#[test]
fn lying_lengths_are_refused() {
    let inner = [channel(b"/t"), message(100)].concat();
    let huge_string = record(op::CHANNEL, &[vec![1, 0, 0, 0], u32::MAX.to_le_bytes().to_vec(), vec![b'a'; 8]].concat());
    let mut record_past_end = channel(b"/t");
    record_past_end[1..9].copy_from_slice(&u64::MAX.to_le_bytes());
    let mut inner_past_chunk = inner.clone();
    let m = channel(b"/t").len();
    inner_past_chunk[m + 1..m + 9].copy_from_slice(&1000u64.to_le_bytes());
    let map_half_entry = record(
        op::CHANNEL,
        &[vec![1, 0, 0, 0], string(b"/t"), string(b"cdr"), 6u32.to_le_bytes().to_vec(), string(b"ab")].concat(),
    );
    let short_attachment = record(
        op::ATTACHMENT,
        &[vec![0; 16], string(b"a"), string(b"t"), 3u64.to_le_bytes().to_vec(), b"abc".to_vec()].concat(),
    );
    let index_not_whole = record(op::MESSAGE_INDEX, &[vec![1, 0], 17u32.to_le_bytes().to_vec(), vec![0; 17]].concat());
    let cases: Vec<(&str, Vec<u8>, &[&str])> = vec![
        ("a string claiming 4 GiB", file_of(&[huge_string]), &["Channel record at byte", "topic", "4294967295"]),
        ("a record claiming 2^64 bytes", file_of(&[record_past_end]), &["Channel record", "18446744073709551615"]),
        (
            "a chunk record past its chunk",
            file_of(&[chunk(b"", 0, &inner_past_chunk)]),
            &["of a chunk's records", "claims 1000"],
        ),
        (
            "a zstd chunk claiming 2^40 bytes",
            file_of(&[chunk(b"zstd", 1 << 40, &zstd(&inner))]),
            &["uncompressed_size 1099511627776", "MAX_CHUNK_BYTES"],
        ),
        (
            "a zstd chunk claiming fewer bytes",
            file_of(&[chunk(b"zstd", 10, &zstd(&inner))]),
            &["decompress to more than the 10 bytes"],
        ),
        (
            "a zstd chunk claiming more bytes",
            file_of(&[chunk(b"zstd", inner.len() as u64 + 5, &zstd(&inner))]),
            &["bytes, not the"],
        ),
        ("a zstd chunk of garbage", file_of(&[chunk(b"zstd", 100, &[1, 2, 3, 4, 5, 6, 7, 8])]), &["do not decompress"]),
        ("an unknown compression", file_of(&[chunk(b"brotli", 100, &inner)]), &["unsupported compression `brotli`"]),
        (
            "a chunk inside a chunk",
            file_of(&[chunk(b"", 0, &chunk(b"", 0, &inner))]),
            &["Chunk record", "inside a chunk"],
        ),
        ("a map holding half an entry", file_of(&[map_half_entry]), &["in `metadata`"]),
        ("an attachment without its CRC", file_of(&[short_attachment]), &["Attachment record", "`crc` needs 4 bytes"]),
        ("an index of partial entries", file_of(&[index_not_whole]), &["MessageIndex", "not whole entries of 16"]),
        ("a truncated record header", file_of(&[])[..mcap::MAGIC.len() + 5].to_vec(), &["not a whole record header"]),
    ];
    for (what, file, words) in cases {
        let err = check(&file).expect_err(what);
        for w in words {
            assert!(err.contains(w), "{what}: `{err}` lacks `{w}`");
        }
        let replay = Replay::from_bytes(&file, "x.mcap").err().unwrap_or_else(|| panic!("{what}: Replay read it"));
        assert!(replay.to_string().contains("corrupt MCAP"), "{what}: {replay}");
        let bag = Bag::from_bytes(&file, "x.mcap", &TopicLayout::default())
            .err()
            .unwrap_or_else(|| panic!("{what}: Bag read it"));
        assert!(bag.to_string().contains("corrupt or truncated MCAP"), "{what}: {bag}");
    }
    // The same records with honest lengths pass.
    check(&file_of(&[chunk(b"", 0, &inner)])).unwrap();
    check(&file_of(&[chunk(b"zstd", inner.len() as u64, &zstd(&inner))])).unwrap();
    check(&file_of(&[channel(b"/t"), message(0)])).unwrap();
    assert_eq!(MAX_CHUNK_BYTES, 1 << 30);
}
