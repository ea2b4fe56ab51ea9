//! The buffers a forward and backward pass reuse from call to call:
//! [`Activations`] (the caller's), and inside it the per-worker scratch of the
//! chunked inference forward and the tiles of the portable edge pipeline.

use super::prop_net::PropNet;
use super::record::Record;
use std::sync::Mutex;

/// One thread's ping-pong buffers of the tiled edge pipeline.
pub(super) type TileScratch = (Vec<f32>, Vec<f32>);

/// Edges per tile of the portable edge pipeline (encoder layers and `W_ra`
/// applied tile by tile, the intermediate rows staying in cache).
pub(super) const EDGE_TILE: usize = 512;

/// One worker's buffers for the chunked inference forward, reused from
/// chunk to chunk and call to call (they grow to the largest chunk).
#[derive(Clone, Debug, Default)]
pub(super) struct ChunkScratch {
    pub(super) node: Vec<Vec<f32>>,
    pub(super) a_rel: Vec<f32>,
    pub(super) c_part: Vec<f32>,
    pub(super) h: [Vec<f32>; 2],
    pub(super) proj_r: Vec<f32>,
    pub(super) proj_s: Vec<f32>,
    pub(super) agg: Vec<f32>,
    pub(super) q: Vec<f32>,
    pub(super) dec: Vec<Vec<f32>>,
    pub(super) tile: TileScratch,
}

impl ChunkScratch {
    /// Grows every buffer to what a chunk of `nodes` nodes and `edges` edges
    /// of `net` needs, so that no chunk allocates, whichever worker runs it.
    pub(super) fn reserve(&mut self, net: &PropNet, nodes: usize, edges: usize) {
        fn ensure(v: &mut Vec<f32>, len: usize) {
            v.reserve(len.saturating_sub(v.len()));
        }
        let h = net.config.hidden;
        for (bufs, mlp) in [(&mut self.node, &net.node_encoder), (&mut self.dec, &net.decoder)] {
            bufs.resize_with(mlp.layers.len(), Vec::new);
            for (v, l) in bufs.iter_mut().zip(&mlp.layers) {
                ensure(v, nodes * l.out_dim);
            }
        }
        ensure(&mut self.a_rel, edges * h);
        let [h0, h1] = &mut self.h;
        for v in [&mut self.c_part, h0, h1, &mut self.proj_r, &mut self.proj_s, &mut self.agg, &mut self.q] {
            ensure(v, nodes * h);
        }
        // Tiles of the portable edge pipeline: at most EDGE_TILE + 1 edges.
        for v in [&mut self.tile.0, &mut self.tile.1] {
            ensure(v, (EDGE_TILE + 1).min(edges) * h);
        }
    }
}

/// One [`ChunkScratch`] per rayon worker; a chunk run by worker `w` uses
/// slot `w` (the locks are never contended: a worker runs one chunk at a
/// time and a chunk makes no rayon calls).
#[derive(Debug, Default)]
pub(super) struct ScratchPool(pub(super) Vec<Mutex<ChunkScratch>>);

impl Clone for ScratchPool {
    /// Fresh, empty scratch of the same number of slots (scratch holds no
    /// state between calls).
    fn clone(&self) -> Self {
        Self(self.0.iter().map(|_| Mutex::default()).collect())
    }
}

/// Forward activations and backward scratch, reused across calls.
#[derive(Clone, Debug)]
pub struct Activations {
    pub(super) record: Record,
    pub(super) node: Vec<Vec<f32>>,
    pub(super) edge: Vec<Vec<f32>>,
    pub(super) a_rel: Vec<f32>,
    pub(super) c_part: Vec<f32>,
    pub(super) h: Vec<Vec<f32>>,
    pub(super) r: Vec<Vec<f32>>,
    pub(super) agg: Vec<Vec<f32>>,
    pub(super) q: Vec<Vec<f32>>,
    pub(super) proj_r: Vec<f32>,
    pub(super) proj_s: Vec<f32>,
    pub(super) dec: Vec<Vec<f32>>,
    pub(super) output: Vec<f32>,
    pub(super) nodes: usize,
    pub(super) edges: usize,
    pub(super) back: Vec<Vec<f32>>,
    pub(super) tiles: Vec<TileScratch>,
    /// The edge pipeline's weights transposed, for the fused kernel.
    pub(super) fused_wt: Vec<f32>,
    /// The chunked forward's node-side weights transposed, for the fused
    /// kernel.
    pub(super) fused_node_wt: Vec<f32>,
    /// The chunked inference forward's chunks (node ranges of whole scenes).
    pub(super) chunks: Vec<(usize, usize)>,
    /// The chunked inference forward's per-worker scratch.
    pub(super) pool: ScratchPool,
}

impl Activations {
    /// Empty activations for `record` (they grow on first use).
    ///
    /// ```
    /// use d3fields_mppi::{Activations, Record};
    /// let acts = Activations::new(Record::Inference);
    /// assert!(acts.output().is_empty());
    /// ```
    pub fn new(record: Record) -> Self {
        Self {
            record,
            node: Vec::new(),
            edge: Vec::new(),
            a_rel: Vec::new(),
            c_part: Vec::new(),
            h: Vec::new(),
            r: Vec::new(),
            agg: Vec::new(),
            q: Vec::new(),
            proj_r: Vec::new(),
            proj_s: Vec::new(),
            dec: Vec::new(),
            output: Vec::new(),
            nodes: 0,
            edges: 0,
            back: Vec::new(),
            tiles: Vec::new(),
            fused_wt: Vec::new(),
            fused_node_wt: Vec::new(),
            chunks: Vec::new(),
            pool: ScratchPool::default(),
        }
    }
    /// The predicted displacements of the last forward pass (`N × 3`; rows of
    /// pusher nodes are predicted too but meaningless).
    pub fn output(&self) -> &[f32] {
        &self.output
    }
}
