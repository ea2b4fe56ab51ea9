//! The forward pass: the training forward over the whole batch, and the
//! chunked and tiled inference forward (see the module docs of
//! [`crate::network`]).

use super::chunks::plan_chunks;
use super::prop_net::PropNet;
use super::record::Record;
use super::scratch::{Activations, ChunkScratch, EDGE_TILE, TileScratch};
use crate::error::{Error, Result, check_len};
use crate::frame::{Direction, check_frames, turn_rows};
use crate::graph::{EDGE_INPUTS, GraphBatch, NODE_INPUTS, check_roots};
use crate::kernels::{
    DenseT, FUSED_WIDTH, bias_add, edge_messages, edge_pipeline_fused, fused_available, residual_relu,
};
use crate::layers::{Block, Linear, xwt};
use d3fields_core::SimdLevel;
use faer::{Accum, Par};
use rayon::prelude::*;
use std::sync::{Mutex, PoisonError, TryLockError};

impl PropNet {
    /// Runs the network on `batch`; the displacements are in
    /// [`Activations::output`] (also returned).
    pub fn forward<'a>(&self, batch: &GraphBatch, acts: &'a mut Activations) -> Result<&'a [f32]> {
        let (n, e, h) = (batch.num_nodes(), batch.num_edges(), self.config.hidden);
        check_len("node_features", batch.node_features.len(), n * NODE_INPUTS)?;
        check_len("edge_features", batch.edge_features.len(), e * EDGE_INPUTS)?;
        check_len("senders", batch.senders.len(), e)?;
        check_len("recv_start", batch.recv_start.len(), n + 1)?;
        if batch.senders.iter().chain(&batch.receivers).any(|&i| i as usize >= n) {
            return Err(Error::InvalidParameter { name: "senders", reason: "node index out of range".into() });
        }
        check_roots(batch, n)?;
        check_frames(&batch.scene_heading, &batch.scene_start, n)?;
        let par = self.config.par();
        let p_steps = self.config.propagation_steps;
        let training = acts.record == Record::Training;
        let prm = &self.params;
        acts.nodes = n;
        acts.edges = e;
        if !training && plan_chunks(batch, h, &mut acts.chunks) {
            self.forward_chunked(batch, acts);
            self.to_displacements(batch, &mut acts.output);
            return Ok(&acts.output);
        }

        self.node_encoder.forward(prm, &batch.node_features, n, &mut acts.node, par, self.simd);
        // a W_raᵀ (the relation bias is added on the receiver side, R_i below).
        acts.a_rel.resize(e * h, 0.0);
        if training {
            self.edge_encoder.forward(prm, &batch.edge_features, e, &mut acts.edge, par, self.simd);
            let a = acts.edge.last().map(Vec::as_slice).unwrap_or(&[]);
            xwt(&mut acts.a_rel, e, a, self.relation.block(prm, 0, h), Accum::Replace, par);
        } else {
            self.edge_pipeline_tiled(batch, &mut acts.a_rel, &mut acts.tiles, &mut acts.fused_wt, par);
        }
        let c = acts.node.last().map(Vec::as_slice).unwrap_or(&[]);
        acts.c_part.resize(n * h, 0.0);
        xwt(&mut acts.c_part, n, c, self.particle.block(prm, 0, h), Accum::Replace, par);
        bias_add(self.simd, &mut acts.c_part, &prm[self.particle.bias..self.particle.bias + h]);

        let slots = if training { p_steps + 1 } else { 2 };
        acts.h.resize_with(slots, Vec::new);
        let inner = if training { p_steps } else { 1 };
        acts.agg.resize_with(inner, Vec::new);
        acts.q.resize_with(inner, Vec::new);
        acts.r.resize_with(if training { p_steps } else { 0 }, Vec::new);
        acts.h[0].clear();
        acts.h[0].extend_from_slice(c);
        acts.proj_r.resize(n * h, 0.0);
        acts.proj_s.resize(n * h, 0.0);
        for p in 0..p_steps {
            let (hi, ho, k) = if training { (p, p + 1, p) } else { (p % 2, (p + 1) % 2, 0) };
            let hp = std::mem::take(&mut acts.h[hi]);
            xwt(&mut acts.proj_r, n, &hp, self.relation.block(prm, h, h), Accum::Replace, par);
            bias_add(self.simd, &mut acts.proj_r, &prm[self.relation.bias..self.relation.bias + h]);
            xwt(&mut acts.proj_s, n, &hp, self.relation.block(prm, 2 * h, h), Accum::Replace, par);
            let mut agg = std::mem::take(&mut acts.agg[k]);
            agg.resize(n * h, 0.0);
            if training {
                let mut r = std::mem::take(&mut acts.r[k]);
                r.resize(e * h, 0.0);
                edge_kernel(
                    self.simd,
                    batch,
                    &acts.a_rel,
                    &acts.proj_r,
                    &acts.proj_s,
                    h,
                    &mut agg,
                    Some(&mut r),
                    Par::Seq,
                );
                acts.r[k] = r;
            } else {
                edge_kernel(self.simd, batch, &acts.a_rel, &acts.proj_r, &acts.proj_s, h, &mut agg, None, par);
            }
            let mut q = std::mem::take(&mut acts.q[k]);
            q.resize(n * h, 0.0);
            xwt(&mut q, n, &agg, self.particle.block(prm, h, h), Accum::Replace, par);
            let mut out = std::mem::take(&mut acts.h[ho]);
            out.resize(n * h, 0.0);
            residual_relu(self.simd, &mut q, &acts.c_part, &hp, &mut out);
            acts.h[hi] = hp;
            acts.h[ho] = out;
            acts.agg[k] = agg;
            acts.q[k] = q;
        }
        let last = if training { p_steps } else { p_steps % 2 };
        self.decoder.forward(prm, &acts.h[last], n, &mut acts.dec, par, self.simd);
        let s = self.config.graph.displacement_scale;
        acts.output.clear();
        if let Some(d) = acts.dec.last() {
            acts.output.extend(d.iter().map(|v| v * s));
        }
        self.to_displacements(batch, &mut acts.output);
        Ok(&acts.output)
    }

    /// The decoded rows (`N × 3`, metres, in each scene's feature frame)
    /// become displacements in place: turned to the world, then through the
    /// output head. `backward` reverses both, in the opposite order.
    fn to_displacements(&self, batch: &GraphBatch, output: &mut [f32]) {
        turn_rows(&batch.scene_heading, &batch.scene_start, output, Direction::ToWorld);
        self.config.head.apply(batch, output);
    }

    /// Inference only: the edge encoder and `a W_raᵀ` fused over tiles of
    /// edges that stay in cache, so only `a W_raᵀ` is written to memory. Each
    /// thread runs its contiguous range of tiles with its own scratch.
    fn edge_pipeline_tiled(
        &self,
        batch: &GraphBatch,
        a_rel: &mut [f32],
        tiles: &mut Vec<TileScratch>,
        fused_wt: &mut Vec<f32>,
        par: Par,
    ) {
        let (h, e) = (self.config.hidden, batch.num_edges());
        if e == 0 {
            return;
        }
        let threads = match par {
            Par::Seq => 1,
            _ => rayon::current_num_threads().max(1),
        };
        let per_thread = e.div_ceil(threads).div_ceil(EDGE_TILE) * EDGE_TILE;
        if self.fused_edges() {
            self.edge_pipeline_fused(batch, a_rel, fused_wt, threads, per_thread);
            return;
        }
        tiles.resize_with(threads, || (Vec::new(), Vec::new()));
        let run = |(ti, (out, tile)): (usize, (&mut [f32], &mut TileScratch))| {
            let first = ti * per_thread;
            let rows = out.len() / h;
            self.edge_tiles(&batch.edge_features[first * EDGE_INPUTS..(first + rows) * EDGE_INPUTS], out, tile);
        };
        if threads == 1 {
            run((0, (a_rel, &mut tiles[0])));
        } else {
            a_rel.par_chunks_mut(per_thread * h).zip(tiles.par_iter_mut()).enumerate().for_each(run);
        }
    }

    /// Whether the inference edge pipeline runs in the fused kernel
    /// (`H = 64`, at most 3 encoder layers, a CPU with FMA).
    fn fused_edges(&self) -> bool {
        self.config.hidden == FUSED_WIDTH && self.edge_encoder.layers.len() < 4 && fused_available(self.simd)
    }

    /// The portable inference edge pipeline over the edges whose inputs are
    /// `x` (`rows × EDGE_INPUTS`): `out = MLP_e(x) W_raᵀ` (`rows × H`), in
    /// tiles of [`EDGE_TILE`] edges through faer with `s0`, `s1` as the
    /// tiles' intermediate rows. A last tile of one edge joins the one before
    /// (faer's one-row product sums in another order, see the module docs).
    fn edge_tiles(&self, x: &[f32], out: &mut [f32], (s0, s1): &mut TileScratch) {
        let h = self.config.hidden;
        let prm = &self.params;
        let rows = out.len() / h;
        let mut start = 0;
        while start < rows {
            let mut end = (start + EDGE_TILE).min(rows);
            if rows - end == 1 {
                end = rows;
            }
            let n = end - start;
            let xt = &x[start * EDGE_INPUTS..end * EDGE_INPUTS];
            for (i, layer) in self.edge_encoder.layers.iter().enumerate() {
                s1.resize(n * layer.out_dim, 0.0);
                let input: &[f32] = if i == 0 { xt } else { s0 };
                layer.forward(prm, input, n, s1, true, Par::Seq, self.simd);
                std::mem::swap(s0, s1);
            }
            xwt(&mut out[start * h..end * h], n, s0, self.relation.block(prm, 0, h), Accum::Replace, Par::Seq);
            start = end;
        }
    }

    /// The inference forward over the chunks of whole scenes in
    /// `acts.chunks` (see the module docs): each chunk through the whole
    /// network in one worker's [`ChunkScratch`], the chunks in turn when
    /// `threads = 1`, else in parallel.
    fn forward_chunked(&self, batch: &GraphBatch, acts: &mut Activations) {
        let fused_store = if self.fused_edges() {
            let pad = self.fused_weights(&mut acts.fused_wt);
            Some(self.fused_layers(&acts.fused_wt[pad..]))
        } else {
            None
        };
        let fused_nodes = if fused_store.is_some() {
            let pad = self.fused_node_weights(&mut acts.fused_node_wt);
            Some(self.fused_node_layers(&acts.fused_node_wt[pad..]))
        } else {
            None
        };
        let fused = fused_store.as_ref().map(|(layers, k)| &layers[..*k]);
        let fused = fused.zip(fused_nodes.as_ref());
        acts.output.clear();
        acts.output.resize(batch.num_nodes() * 3, 0.0);
        let slots = if self.config.threads == 1 { 1 } else { rayon::current_num_threads().max(1) };
        acts.pool.0.resize_with(slots, Mutex::default);
        let rs = &batch.recv_start;
        let nodes = acts.chunks.iter().map(|&(n0, n1)| n1 - n0).max().unwrap_or(0);
        let edges = acts.chunks.iter().map(|&(n0, n1)| (rs[n1] - rs[n0]) as usize).max().unwrap_or(0);
        for slot in &mut acts.pool.0 {
            slot.get_mut().unwrap_or_else(PoisonError::into_inner).reserve(self, nodes, edges);
        }
        if self.config.threads == 1 {
            let Some(slot) = acts.pool.0.first_mut() else { return };
            let scratch = slot.get_mut().unwrap_or_else(PoisonError::into_inner);
            for &(n0, n1) in &acts.chunks {
                self.chunk_forward(batch, (n0, n1), fused, scratch, &mut acts.output[n0 * 3..n1 * 3]);
            }
        } else {
            self.run_chunks(batch, &acts.chunks, &mut acts.output, 0, &acts.pool.0, fused);
        }
    }

    /// [`PropNet::forward_chunked`]'s parallel part: `chunks` (whose output
    /// rows are `out`, from node `base`) split in halves by `rayon::join`
    /// down to single chunks, each run in its worker's slot of `pool`.
    fn run_chunks(
        &self,
        batch: &GraphBatch,
        chunks: &[(usize, usize)],
        out: &mut [f32],
        base: usize,
        pool: &[Mutex<ChunkScratch>],
        fused: Option<(&[DenseT<'_>], &FusedNodes<'_>)>,
    ) {
        match chunks {
            [] => {}
            &[(n0, n1)] => {
                let slot = rayon::current_thread_index().unwrap_or(0) % pool.len().max(1);
                let mut guard = match pool.get(slot).map(Mutex::try_lock) {
                    Some(Ok(g)) => Some(g),
                    Some(Err(TryLockError::Poisoned(p))) => Some(p.into_inner()),
                    Some(Err(TryLockError::WouldBlock)) | None => None,
                };
                let mut own = ChunkScratch::default();
                let scratch = guard.as_deref_mut().unwrap_or(&mut own);
                self.chunk_forward(batch, (n0, n1), fused, scratch, &mut out[(n0 - base) * 3..(n1 - base) * 3]);
            }
            _ => {
                let (left, right) = chunks.split_at(chunks.len() / 2);
                let mid = right[0].0;
                let (out_l, out_r) = out.split_at_mut((mid - base) * 3);
                rayon::join(
                    || self.run_chunks(batch, left, out_l, base, pool, fused),
                    || self.run_chunks(batch, right, out_r, mid, pool, fused),
                );
            }
        }
    }

    /// The whole inference forward for the nodes `n0..n1` (whole scenes, so
    /// their edges are `recv_start[n0]..recv_start[n1]` and have senders in
    /// the range), sequentially in `s`; `out` receives the `(n1 − n0) × 3`
    /// displacements. The same operations per row as the whole-batch forward.
    fn chunk_forward(
        &self,
        batch: &GraphBatch,
        (n0, n1): (usize, usize),
        fused: Option<(&[DenseT<'_>], &FusedNodes<'_>)>,
        s: &mut ChunkScratch,
        out: &mut [f32],
    ) {
        let h = self.config.hidden;
        let prm = &self.params;
        let rs = &batch.recv_start;
        let (e0, e1) = (rs[n0] as usize, rs[n1] as usize);
        let nc = n1 - n0;
        let ChunkScratch { node, a_rel, c_part, h: hs, proj_r, proj_s, agg, q, dec, tile } = s;
        let (fused_edges, nodes) = match fused {
            Some((edges, nodes)) => (Some(edges), Some(nodes)),
            None => (None, None),
        };
        // `x Wᵀ` for the node rows `x` into `y`: with the fused kernel when it
        // runs (the same in-order FMA chains as faer's product), else faer.
        let simd = self.simd;
        let product = |y: &mut [f32], x: &[f32], fused: Option<&DenseT<'_>>, w: Block<'_>| match fused {
            Some(layer) => edge_pipeline_fused(simd, x, std::slice::from_ref(layer), y),
            None => xwt(y, nc, x, w, Accum::Replace, Par::Seq),
        };
        let features = &batch.node_features[n0 * NODE_INPUTS..n1 * NODE_INPUTS];
        match nodes {
            Some(f) => {
                // The whole encoder in one pass, into its last layer's buffer.
                node.resize_with(self.node_encoder.layers.len(), Vec::new);
                if let Some(y) = node.last_mut() {
                    y.resize(nc * h, 0.0);
                    edge_pipeline_fused(simd, features, &f.encoder[..f.n_encoder], y);
                }
            }
            None => self.node_encoder.forward(prm, features, nc, node, Par::Seq, simd),
        }
        // a W_raᵀ (the relation bias is added on the receiver side, R_i below).
        a_rel.resize((e1 - e0) * h, 0.0);
        let x = &batch.edge_features[e0 * EDGE_INPUTS..e1 * EDGE_INPUTS];
        match fused_edges {
            Some(layers) => edge_pipeline_fused(simd, x, layers, a_rel),
            None => self.edge_tiles(x, a_rel, tile),
        }
        let c = node.last().map(Vec::as_slice).unwrap_or(&[]);
        c_part.resize(nc * h, 0.0);
        product(c_part, c, nodes.map(|f| &f.w_pc), self.particle.block(prm, 0, h));
        bias_add(simd, c_part, &prm[self.particle.bias..self.particle.bias + h]);
        let [h0, h1] = hs;
        h0.clear();
        h0.extend_from_slice(c);
        h1.resize(nc * h, 0.0);
        for buf in [&mut *proj_r, &mut *proj_s, &mut *agg, &mut *q] {
            buf.resize(nc * h, 0.0);
        }
        let (recv, senders) = (&rs[n0..=n1], &batch.senders[e0..e1]);
        for p in 0..self.config.propagation_steps {
            let (hp, ho) = if p % 2 == 0 { (&*h0, &mut *h1) } else { (&*h1, &mut *h0) };
            product(proj_r, hp, nodes.map(|f| &f.w_rr), self.relation.block(prm, h, h));
            bias_add(simd, proj_r, &prm[self.relation.bias..self.relation.bias + h]);
            product(proj_s, hp, nodes.map(|f| &f.w_rs), self.relation.block(prm, 2 * h, h));
            edge_messages(simd, recv, e0, senders, n0, a_rel, proj_r, proj_s, h, agg, &mut []);
            product(q, agg, nodes.map(|f| &f.w_pa), self.particle.block(prm, h, h));
            residual_relu(simd, q, c_part, hp, ho);
        }
        let last = if self.config.propagation_steps.is_multiple_of(2) { &*h0 } else { &*h1 };
        match (nodes, self.decoder.layers.last()) {
            (Some(f), Some(out_layer)) => {
                // The hidden layers in one pass, into the last hidden layer's
                // buffer; the last layer (to 3 outputs) through faer.
                dec.resize_with(self.decoder.layers.len(), Vec::new);
                if let [.., hidden, y] = dec.as_mut_slice() {
                    hidden.resize(nc * h, 0.0);
                    edge_pipeline_fused(simd, last, &f.decoder[..f.n_decoder], hidden);
                    y.resize(nc * out_layer.out_dim, 0.0);
                    out_layer.forward(prm, hidden, nc, y, false, Par::Seq, simd);
                }
            }
            _ => self.decoder.forward(prm, last, nc, dec, Par::Seq, simd),
        }
        let scale = self.config.graph.displacement_scale;
        if let Some(d) = dec.last() {
            for (o, v) in out.iter_mut().zip(d) {
                *o = v * scale;
            }
        }
    }

    /// [`PropNet::edge_pipeline_tiled`] for `H = 64` on a CPU with FMA: every
    /// edge through the edge encoder and `W_ra` in one kernel that keeps the
    /// intermediate rows in registers (bit-identical to the faer path).
    fn edge_pipeline_fused(
        &self,
        batch: &GraphBatch,
        a_rel: &mut [f32],
        fused_wt: &mut Vec<f32>,
        threads: usize,
        per_thread: usize,
    ) {
        let pad = self.fused_weights(fused_wt);
        let (layers, n_layers) = self.fused_layers(&fused_wt[pad..]);
        let layers = &layers[..n_layers];
        let h = self.config.hidden;
        let run = |(ti, out): (usize, &mut [f32])| {
            let first = ti * per_thread;
            let rows = out.len() / h;
            edge_pipeline_fused(
                self.simd,
                &batch.edge_features[first * EDGE_INPUTS..(first + rows) * EDGE_INPUTS],
                layers,
                out,
            );
        };
        if threads == 1 {
            run((0, a_rel));
        } else {
            a_rel.par_chunks_mut(per_thread * h).enumerate().for_each(run);
        }
    }

    /// Fills `fused_wt` with the fused edge pipeline's weights: `Wᵀ` of each
    /// edge encoder layer, then of `W_ra` (columns `0..H` of `W_r`), from a
    /// 64-byte boundary so that every 64-float row is whole cache lines (the
    /// capacity is reserved first, so the buffer does not move). Returns the
    /// offset of that boundary.
    fn fused_weights(&self, fused_wt: &mut Vec<f32>) -> usize {
        let h = self.config.hidden;
        let prm = &self.params;
        let total: usize = self.edge_encoder.layers.iter().map(|l| l.in_dim * h).sum::<usize>() + h * h;
        fused_wt.clear();
        fused_wt.reserve(total + 16);
        let pad = fused_wt.as_ptr().align_offset(64).min(16);
        fused_wt.resize(pad, 0.0);
        for l in &self.edge_encoder.layers {
            for k in 0..l.in_dim {
                fused_wt.extend((0..l.out_dim).map(|j| prm[l.weight + j * l.in_dim + k]));
            }
        }
        let stride = self.relation.in_dim;
        for k in 0..h {
            fused_wt.extend((0..h).map(|j| prm[self.relation.weight + j * stride + k]));
        }
        pad
    }

    /// The fused pipeline's layers over `wt` (as laid out by
    /// [`PropNet::fused_weights`], from its boundary), and how many there
    /// are: the edge encoder's (bias and ReLU) and `W_ra` (plain). At most 3
    /// encoder layers ([`NetworkConfig::validate`]); a fourth would be left out.
    fn fused_layers<'a>(&'a self, wt: &'a [f32]) -> ([DenseT<'a>; 4], usize) {
        let h = self.config.hidden;
        let prm = &self.params;
        let empty = DenseT { wt: &[], bias: &[], in_dim: 0 };
        let mut layers = [empty; 4];
        let n_layers = (self.edge_encoder.layers.len() + 1).min(layers.len());
        let mut start = 0;
        for (slot, l) in layers.iter_mut().zip(&self.edge_encoder.layers).take(n_layers - 1) {
            *slot = DenseT { wt: &wt[start..start + l.in_dim * h], bias: &prm[l.bias..l.bias + h], in_dim: l.in_dim };
            start += l.in_dim * h;
        }
        layers[n_layers - 1] = DenseT { wt: &wt[start..start + h * h], bias: &[], in_dim: h };
        (layers, n_layers)
    }
}

/// The node-side products of the chunked inference forward in the fused
/// kernel's layout ([`PropNet::fused_node_layers`]): `Wᵀ` of the node
/// encoder's layers (bias and ReLU), of the blocks `W_pc`, `W_pa` of `W_p`
/// and `W_rr`, `W_rs` of `W_r` (plain products), and of the decoder's hidden
/// layers (bias and ReLU). The decoder's last layer (to 3 outputs) stays with
/// faer.
pub(super) struct FusedNodes<'a> {
    encoder: [DenseT<'a>; 3],
    n_encoder: usize,
    w_pc: DenseT<'a>,
    w_pa: DenseT<'a>,
    w_rr: DenseT<'a>,
    w_rs: DenseT<'a>,
    decoder: [DenseT<'a>; 2],
    n_decoder: usize,
}

impl PropNet {
    /// Fills `wt` with [`FusedNodes`]' weights, each `Wᵀ` (`in × 64`,
    /// row-major) in turn: the node encoder's layers, `W_pc`, `W_pa`, `W_rr`,
    /// `W_rs`, the decoder's hidden layers; from a 64-byte boundary, whose
    /// offset it returns (as [`PropNet::fused_weights`]).
    fn fused_node_weights(&self, wt: &mut Vec<f32>) -> usize {
        let h = self.config.hidden;
        let prm = &self.params;
        let hidden = &self.decoder.layers[..self.decoder.layers.len().saturating_sub(1)];
        let total: usize =
            self.node_encoder.layers.iter().chain(hidden).map(|l| l.in_dim * h).sum::<usize>() + 4 * h * h;
        wt.clear();
        wt.reserve(total + 16);
        let pad = wt.as_ptr().align_offset(64).min(16);
        wt.resize(pad, 0.0);
        // Columns `col0..col0 + cols` of layer `l`'s `W`, transposed.
        let mut push = |l: &Linear, col0: usize, cols: usize| {
            for k in col0..col0 + cols {
                wt.extend((0..l.out_dim).map(|j| prm[l.weight + j * l.in_dim + k]));
            }
        };
        for l in &self.node_encoder.layers {
            push(l, 0, l.in_dim);
        }
        push(&self.particle, 0, h);
        push(&self.particle, h, h);
        push(&self.relation, h, h);
        push(&self.relation, 2 * h, h);
        for l in hidden {
            push(l, 0, l.in_dim);
        }
        pad
    }

    /// [`FusedNodes`] over `wt` as laid out by [`PropNet::fused_node_weights`]
    /// (from its boundary). Only for `H = 64` ([`PropNet::fused_edges`]); at
    /// most 3 encoder and 2 hidden decoder layers
    /// ([`NetworkConfig::validate`](super::NetworkConfig::validate)).
    fn fused_node_layers<'a>(&'a self, wt: &'a [f32]) -> FusedNodes<'a> {
        let h = self.config.hidden;
        let prm = &self.params;
        let empty = DenseT { wt: &[], bias: &[], in_dim: 0 };
        let mut start = 0;
        let mut take = |in_dim: usize, bias: &'a [f32]| {
            let layer = DenseT { wt: &wt[start..start + in_dim * h], bias, in_dim };
            start += in_dim * h;
            layer
        };
        let mut encoder = [empty; 3];
        let n_encoder = self.node_encoder.layers.len().min(encoder.len());
        for (slot, l) in encoder.iter_mut().zip(&self.node_encoder.layers) {
            *slot = take(l.in_dim, &prm[l.bias..l.bias + h]);
        }
        let (w_pc, w_pa, w_rr, w_rs) = (take(h, &[]), take(h, &[]), take(h, &[]), take(h, &[]));
        let mut decoder = [empty; 2];
        let hidden = &self.decoder.layers[..self.decoder.layers.len().saturating_sub(1)];
        let n_decoder = hidden.len().min(decoder.len());
        for (slot, l) in decoder.iter_mut().zip(hidden) {
            *slot = take(l.in_dim, &prm[l.bias..l.bias + h]);
        }
        FusedNodes { encoder, n_encoder, w_pc, w_pa, w_rr, w_rs, decoder, n_decoder }
    }
}

/// `agg_i = Σ_{e: recv e = i} ReLU(a_rel_e + R_i + S_{send e})`, storing the
/// edge messages in `r` when given, at SIMD level `simd`.
#[allow(clippy::too_many_arguments)] // One kernel, its inputs and outputs as slices.
fn edge_kernel(
    simd: SimdLevel,
    batch: &GraphBatch,
    a_rel: &[f32],
    proj_r: &[f32],
    proj_s: &[f32],
    h: usize,
    agg: &mut [f32],
    r: Option<&mut [f32]>,
    par: Par,
) {
    let (rs, snd) = (&batch.recv_start, &batch.senders);
    match (r, par) {
        (Some(r), _) => edge_messages(simd, rs, 0, snd, 0, a_rel, proj_r, proj_s, h, agg, r),
        (None, Par::Seq) => edge_messages(simd, rs, 0, snd, 0, a_rel, proj_r, proj_s, h, agg, &mut []),
        (None, _) => {
            const BLOCK: usize = 256;
            agg.par_chunks_mut(BLOCK * h).enumerate().for_each(|(b, rows)| {
                let first = b * BLOCK;
                edge_messages(simd, &rs[first..], 0, snd, 0, a_rel, &proj_r[first * h..], proj_s, h, rows, &mut []);
            });
        }
    }
}
