//! Writing a generated data set: the sequences as safetensors, and a text
//! manifest of the pushes.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use d3fields_mppi::PushSequences;

use super::generate::{GenerateParams, PushSample, generate_pushes};
use crate::error::{Error, Result};

/// The data set's file name inside a data folder.
pub const DATA_SET_FILE: &str = "dataset.safetensors";
/// The manifest's file name inside a data folder.
pub const MANIFEST_FILE: &str = "manifest.txt";

/// The path of the data set file in `data_dir`.
pub fn data_set_path(data_dir: &Path) -> PathBuf {
    data_dir.join(DATA_SET_FILE)
}

/// The text manifest of `samples`: a header line, then one line per push,
/// `seed category start_x start_y end_x end_y` (m, 4 decimals).
pub fn manifest(samples: &[PushSample]) -> String {
    let mut manifest = String::from("# seed category start_x start_y end_x end_y (m)\n");
    for x in samples {
        // Writing to a `String` cannot fail.
        let _ = writeln!(
            manifest,
            "{} {} {:.4} {:.4} {:.4} {:.4}",
            x.sequence.seed,
            x.category.name(),
            x.push.start[0],
            x.push.start[1],
            x.push.end[0],
            x.push.end[1]
        );
    }
    manifest
}

/// Makes a data set of `samples`' sequences, writes it to
/// `data_dir/`[`DATA_SET_FILE`] (with the seed manifest in its metadata, see
/// `d3fields_mppi::PushSequences::save`) and the text [`manifest`] to
/// `data_dir/`[`MANIFEST_FILE`], and returns it. `data_dir` must exist.
pub fn write_data_set(samples: Vec<PushSample>, data_dir: &Path) -> Result<PushSequences> {
    let manifest = manifest(&samples);
    let data = PushSequences::new(samples.into_iter().map(|x| x.sequence).collect())?;
    data.save(&data_set_path(data_dir))?;
    let path = data_dir.join(MANIFEST_FILE);
    std::fs::write(&path, manifest).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
    Ok(data)
}

/// The file name of shard `index` in a shard folder (`shard-00000.safetensors`, …):
/// names sort in shard order.
pub fn shard_file_name(index: usize) -> String {
    format!("shard-{index:05}.safetensors")
}

/// Simulates the scenes of `shard` (one of [`GenerateParams::shards`]) and
/// returns its data set as safetensors bytes
/// ([`PushSequences::to_bytes`], with the seeds in the metadata): the same
/// bytes for the same shard, on any machine and number of threads.
pub fn generate_shard(shard: &GenerateParams) -> Result<Vec<u8>> {
    let samples = generate_pushes(shard)?.samples;
    Ok(PushSequences::new(samples.into_iter().map(|x| x.sequence).collect())?.to_bytes()?)
}

/// The sequences of every `shard-*.safetensors` file in `dir`, in file-name
/// order (so, for the shards of [`shard_file_name`], in scene order), as one
/// data set.
pub fn load_shards(dir: &Path) -> Result<PushSequences> {
    let read_error = |source| Error::Read { path: dir.display().to_string(), source };
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(read_error)?
        .map(|e| e.map(|e| e.path()))
        .collect::<std::io::Result<_>>()
        .map_err(read_error)?;
    paths.retain(|p| {
        p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("shard-") && n.ends_with(".safetensors"))
    });
    paths.sort();
    if paths.is_empty() {
        return Err(Error::InvalidArgument {
            argument: "data",
            reason: format!("{} holds no shard-*.safetensors file", dir.display()),
        });
    }
    let mut sequences = Vec::new();
    for path in &paths {
        sequences.extend(PushSequences::load(path)?.sequences().iter().cloned());
    }
    Ok(PushSequences::new(sequences)?)
}
