//! Push data sets: sequences of keypoint sets per sub-step with instance ids
//! and pusher positions, stored as safetensors with a manifest of seeds.
//!
//! **File format** (safetensors; `i` is the zero-padded sequence index
//! `00000`, `00001`, …):
//!
//! | tensor | dtype | shape | meaning |
//! |---|---|---|---|
//! | `seq{i}.keypoints` | F32 | `[F, N, 3]` | keypoint positions per frame (m) |
//! | `seq{i}.instance_ids` | I32 | `[N]` | instance of each keypoint |
//! | `seq{i}.pusher` | F32 | `[F, 3]` | pusher centre per frame (m) |
//!
//! Metadata: `format = "d3fields-push-dataset-v1"`, `num_sequences`, and
//! `seeds`, the comma-separated simulator seed of each sequence (the manifest).
//! Frame `f + 1` is one pusher sub-step after frame `f`.

use crate::error::{Error, Result};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use std::collections::HashMap;
use std::path::Path;

const FORMAT: &str = "d3fields-push-dataset-v1";

/// One recorded push sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct Sequence {
    /// The instance of each of the `N` keypoints.
    pub instance_ids: Vec<u32>,
    /// Keypoints per frame, row-major `F × N × 3`.
    pub keypoints: Vec<f32>,
    /// Pusher centre per frame, row-major `F × 3`.
    pub pusher: Vec<f32>,
    /// The seed the sequence was generated with.
    pub seed: u64,
}

impl Sequence {
    /// The number of keypoints `N`.
    pub fn num_points(&self) -> usize {
        self.instance_ids.len()
    }
    /// The number of frames `F`.
    pub fn num_frames(&self) -> usize {
        self.pusher.len() / 3
    }
    /// Keypoints of frame `f` (`N × 3`).
    pub fn frame(&self, f: usize) -> &[f32] {
        let n = self.num_points() * 3;
        &self.keypoints[f * n..(f + 1) * n]
    }
    /// Pusher centre of frame `f`.
    pub fn pusher_at(&self, f: usize) -> [f32; 3] {
        [self.pusher[3 * f], self.pusher[3 * f + 1], self.pusher[3 * f + 2]]
    }
}

/// A training window: `steps` sub-steps of `sequence` from frame `frame`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    /// Index of the sequence.
    pub sequence: usize,
    /// First frame.
    pub frame: usize,
}

/// A validated set of sequences.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct PushSequences {
    sequences: Vec<Sequence>,
}

impl PushSequences {
    /// Checks and wraps `sequences` (consistent shapes, finite values, at least
    /// two frames each).
    ///
    /// ```
    /// use d3fields_mppi::{PushSequences, Sequence};
    /// let s = Sequence { instance_ids: vec![0], keypoints: vec![0.0; 6], pusher: vec![0.0; 6], seed: 7 };
    /// let data = PushSequences::new(vec![s])?;
    /// assert_eq!(data.seeds(), vec![7]);
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn new(sequences: Vec<Sequence>) -> Result<Self> {
        for (i, s) in sequences.iter().enumerate() {
            let f = s.num_frames();
            if s.pusher.len() != f * 3 || f < 2 {
                return Err(Error::Dataset(format!("sequence {i}: pusher must be F × 3 with F ≥ 2")));
            }
            if s.keypoints.len() != f * s.num_points() * 3 || s.num_points() == 0 {
                return Err(Error::Dataset(format!("sequence {i}: keypoints must be F × N × 3 with N ≥ 1")));
            }
            if s.keypoints.iter().chain(&s.pusher).any(|x| !x.is_finite()) {
                return Err(Error::Dataset(format!("sequence {i}: non-finite values")));
            }
            if s.instance_ids.iter().any(|&id| id > i32::MAX as u32) {
                return Err(Error::Dataset(format!("sequence {i}: instance ids must fit in i32")));
            }
        }
        Ok(Self { sequences })
    }
    /// The sequences.
    pub fn sequences(&self) -> &[Sequence] {
        &self.sequences
    }
    /// The seed of each sequence.
    pub fn seeds(&self) -> Vec<u64> {
        self.sequences.iter().map(|s| s.seed).collect()
    }
    /// Every window of `steps` sub-steps in the given sequences.
    pub fn windows(&self, sequences: &[usize], steps: usize) -> Vec<Window> {
        let mut w = Vec::new();
        for &s in sequences {
            if let Some(seq) = self.sequences.get(s) {
                for f in 0..(seq.num_frames().saturating_sub(steps)) {
                    w.push(Window { sequence: s, frame: f });
                }
            }
        }
        w
    }
    /// Splits the sequence indices into (train, validation), putting about
    /// `validation_fraction` of them (at least one when there are two or more)
    /// in validation, shuffled with `seed`.
    pub fn split(&self, validation_fraction: f32, seed: u64) -> (Vec<usize>, Vec<usize>) {
        let mut idx: Vec<usize> = (0..self.sequences.len()).collect();
        idx.shuffle(&mut rand_pcg::Pcg64Mcg::seed_from_u64(seed));
        let n = idx.len();
        let mut n_val = ((n as f32) * validation_fraction.clamp(0.0, 1.0)).round() as usize;
        if n >= 2 {
            n_val = n_val.clamp(1, n - 1);
        } else {
            n_val = 0;
        }
        let val = idx.split_off(n - n_val);
        (idx, val)
    }

    /// Serialises to safetensors bytes (see the module docs).
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let mut bufs: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = Vec::new();
        for (i, s) in self.sequences.iter().enumerate() {
            let (f, n) = (s.num_frames(), s.num_points());
            bufs.push((format!("seq{i:05}.keypoints"), Dtype::F32, vec![f, n, 3], f32_bytes(&s.keypoints)));
            let ids: Vec<u8> = s.instance_ids.iter().flat_map(|&v| (v as i32).to_le_bytes()).collect();
            bufs.push((format!("seq{i:05}.instance_ids"), Dtype::I32, vec![n], ids));
            bufs.push((format!("seq{i:05}.pusher"), Dtype::F32, vec![f, 3], f32_bytes(&s.pusher)));
        }
        let mut views = Vec::new();
        for (name, dtype, shape, data) in &bufs {
            views.push((name.clone(), TensorView::new(*dtype, shape.clone(), data)?));
        }
        let seeds: Vec<String> = self.seeds().iter().map(u64::to_string).collect();
        let meta = HashMap::from([
            ("format".to_string(), FORMAT.to_string()),
            ("num_sequences".to_string(), self.sequences.len().to_string()),
            ("seeds".to_string(), seeds.join(",")),
        ]);
        serialize_sorted(views, meta)
    }

    /// Parses safetensors bytes written by [`PushSequences::to_bytes`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let (_, meta) = SafeTensors::read_metadata(bytes)?;
        let meta = meta.metadata().clone().unwrap_or_default();
        if meta.get("format").map(String::as_str) != Some(FORMAT) {
            return Err(Error::Safetensors(format!("not a {FORMAT} file")));
        }
        let count: usize = meta
            .get("num_sequences")
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| Error::Safetensors("bad num_sequences".into()))?;
        let seeds: Vec<u64> = match meta.get("seeds").map(String::as_str) {
            None | Some("") => Vec::new(),
            Some(s) => s
                .split(',')
                .map(|v| v.parse().map_err(|_| Error::Safetensors("bad seeds".into())))
                .collect::<Result<_>>()?,
        };
        if seeds.len() != count {
            return Err(Error::Safetensors("the seed manifest does not match num_sequences".into()));
        }
        let st = SafeTensors::deserialize(bytes)?;
        let mut sequences = Vec::with_capacity(count);
        for (i, &seed) in seeds.iter().enumerate() {
            let kp = st.tensor(&format!("seq{i:05}.keypoints"))?;
            let ids = st.tensor(&format!("seq{i:05}.instance_ids"))?;
            let pu = st.tensor(&format!("seq{i:05}.pusher"))?;
            if kp.dtype() != Dtype::F32 || pu.dtype() != Dtype::F32 || ids.dtype() != Dtype::I32 {
                return Err(Error::Safetensors(format!("sequence {i}: wrong dtypes")));
            }
            let instance_ids =
                ids.data().chunks_exact(4).map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u32).collect();
            sequences.push(Sequence {
                instance_ids,
                keypoints: bytes_f32(kp.data()),
                pusher: bytes_f32(pu.data()),
                seed,
            });
        }
        Self::new(sequences)
    }

    /// Writes the data set to `path`.
    pub fn save(&self, path: &Path) -> Result<()> {
        std::fs::write(path, self.to_bytes()?).map_err(|e| Error::Io(format!("{}: {e}", path.display())))
    }
    /// Reads a data set from `path`; errors name the path.
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::Io(format!("{}: {e}", path.display())))?;
        Self::from_bytes(&bytes)
    }
}

/// `safetensors::serialize`, with the header's keys (and the metadata's)
/// rewritten in sorted order, so that the same content gives the same bytes:
/// the crate takes the metadata as a `HashMap`, whose order changes from run
/// to run. The rewritten header has the same entries and so the same length.
pub(crate) fn serialize_sorted<'a>(
    views: Vec<(String, TensorView<'a>)>,
    meta: HashMap<String, String>,
) -> Result<Vec<u8>> {
    use serde_json::{Map, Value};
    let mut bytes = safetensors::serialize(views, Some(meta))?;
    let bad = || Error::Safetensors("unexpected header from safetensors::serialize".into());
    let n = bytes.get(..8).and_then(|b| b.try_into().ok()).map(u64::from_le_bytes).ok_or_else(bad)? as usize;
    let header = bytes.get(8..8 + n).ok_or_else(bad)?;
    let Value::Object(entries) =
        serde_json::from_slice::<Value>(header).map_err(|e| Error::Safetensors(e.to_string()))?
    else {
        return Err(bad());
    };
    let sorted = |m: Map<String, Value>| -> Map<String, Value> {
        let mut m: Vec<(String, Value)> = m.into_iter().collect();
        m.sort_by(|a, b| a.0.cmp(&b.0));
        m.into_iter().collect()
    };
    let entries = sorted(entries)
        .into_iter()
        .map(|(k, v)| (k, if let Value::Object(m) = v { Value::Object(sorted(m)) } else { v }));
    let text =
        serde_json::to_string(&Value::Object(entries.collect())).map_err(|e| Error::Safetensors(e.to_string()))?;
    if text.len() > n {
        return Err(bad());
    }
    bytes[8..8 + n].fill(b' ');
    bytes[8..8 + text.len()].copy_from_slice(text.as_bytes());
    Ok(bytes)
}

pub(crate) fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

pub(crate) fn bytes_f32(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}
