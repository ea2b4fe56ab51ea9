//! The propagation network (PropNet / DPI-Net style) over a [`GraphBatch`]:
//! encoders, `P` rounds of relation and particle propagation with residuals,
//! a decoder, and an output head giving each node's displacement.
//!
//! With hidden width `H`, node inputs `v_i` and edge inputs `e_ij`
//! (see [`crate::graph`]):
//!
//! - node encoder `c_i = MLP_n(v_i)`, edge encoder `a_ij = MLP_e(e_ij)`
//!   (ReLU after every layer), `h_i⁰ = c_i`;
//! - for `p = 1..P`: relation propagator
//!   `r_ijᵖ = ReLU(W_r [a_ij; h_iᵖ⁻¹; h_jᵖ⁻¹] + b_r)` (`i` receiver, `j` sender),
//!   particle propagator `h_iᵖ = ReLU(W_p [c_i; Σ_j r_ijᵖ] + b_p) + h_iᵖ⁻¹`;
//! - decoder `y_i = s · MLP_d(h_iᴾ)` (no ReLU on the output; `s` the
//!   displacement scale), and the output head ([`crate::head`]) turning the
//!   `y_i` into displacements `Δx_i`: `Δx_i = y_i`, or one planar rigid
//!   motion per instance decoded at its root.
//!
//! The concatenations are never formed: `W_r = [W_ra | W_rr | W_rs]` is applied
//! block-wise, `a W_raᵀ + b_r` once per forward (it does not change with `p`)
//! and `h W_rrᵀ`, `h W_rsᵀ` per node before gathering onto edges, so each round
//! costs `3·N·H²` multiply-adds in dense products plus `O(E·H)` gathers and
//! scatters.
//!
//! **Training** ([`Record::Training`]) runs every step over the whole batch
//! of graphs (faer gemms over all nodes or all edges), keeping every
//! intermediate for the backward pass. **Inference** ([`Record::Inference`])
//! splits the batch into chunks of whole scenes (every edge's sender and
//! receiver lie in one scene, see [`crate::graph`]) of about 768 KiB of
//! working set: the chunk's `E_c·H` floats of `a W_raᵀ` plus about ten
//! `N_c·H` node arrays, well inside a core's L2. Each chunk runs the whole
//! pipeline — node encoder, fused edge pipeline, `c W_pcᵀ + b_p`, all `P`
//! rounds, decoder — in per-worker scratch before the next one starts, so
//! `a W_raᵀ` is written and read `P` times in cache instead of streaming
//! `E·H` floats through memory each round. Chunks run in parallel (rayon,
//! one scratch per worker) unless `threads = 1`. The results are the training
//! forward's bit for bit: every kernel computes each output row by the same
//! operations whatever the rows around it, and faer's products are in-order
//! FMA chains per entry for any row count `n ≥ 2` (for `n = 1` faer takes a
//! matrix-vector path with another summation order, so chunks and edge tiles
//! never have exactly one row unless the whole batch has). A batch without
//! that scene structure (hand-built, with edges between scenes) runs the
//! inference steps over the whole batch instead.
//!
//! [`PropNet::backward`] is the hand-written reverse pass of the same
//! computation, including the gradient with respect to node positions (through
//! the relative-position edge inputs), so multi-step rollouts can be trained
//! through time.

use crate::error::{Error, Result, check_len};
use crate::frame::{Direction, check_frames, heading_of_node, turn, turn_rows};
use crate::graph::{EDGE_INPUTS, GraphBatch, GraphParams, NODE_INPUTS, check_roots};
use crate::head::OutputHead;
use crate::kernels::{
    DenseT, FUSED_WIDTH, bias_add, edge_messages, edge_pipeline_fused, fused_available, residual_relu,
};
use crate::layers::{Linear, Mlp, add_colsum, dw, dyw, relu_backward, xwt};
use faer::{Accum, Par};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use std::sync::{Mutex, PoisonError, TryLockError};

/// The network's shape and its graph's parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct NetworkConfig {
    /// Hidden width `H`, default 64.
    pub hidden: usize,
    /// Layers of each encoder and of the decoder (2 or 3), default 2.
    pub mlp_layers: usize,
    /// Propagation rounds `P`, default 3.
    pub propagation_steps: usize,
    /// How graphs are built and features scaled.
    pub graph: GraphParams,
    /// Threads for the dense products and edge kernels: 0 = rayon's pool, 1 = sequential.
    pub threads: usize,
    /// How decoded outputs become displacements, default
    /// [`OutputHead::Displacement`].
    pub head: OutputHead,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        Self {
            hidden: 64,
            mlp_layers: 2,
            propagation_steps: 3,
            graph: GraphParams::default(),
            threads: 0,
            head: OutputHead::Displacement,
        }
    }
}

impl NetworkConfig {
    /// Checks the values are in range.
    pub fn validate(&self) -> Result<()> {
        self.graph.validate()?;
        let bad = |name, reason: &str| Err(Error::InvalidParameter { name, reason: reason.into() });
        if self.hidden == 0 {
            return bad("hidden", "must be at least 1");
        }
        if !(2..=3).contains(&self.mlp_layers) {
            return bad("mlp_layers", "must be 2 or 3");
        }
        if self.propagation_steps == 0 {
            return bad("propagation_steps", "must be at least 1");
        }
        if self.head == OutputHead::PlanarRigid && !self.graph.instance_roots {
            return bad("head", "the planar rigid head needs instance roots (graph.instance_roots)");
        }
        Ok(())
    }
    fn par(&self) -> Par {
        match self.threads {
            1 => Par::Seq,
            0 => Par::rayon(rayon::current_num_threads()),
            n => Par::rayon(n),
        }
    }
}

/// One thread's ping-pong buffers of the tiled edge pipeline.
type TileScratch = (Vec<f32>, Vec<f32>);

/// Edges per tile of the portable edge pipeline (encoder layers and `W_ra`
/// applied tile by tile, the intermediate rows staying in cache).
const EDGE_TILE: usize = 512;

/// The working set a chunk of the chunked inference forward aims at, in
/// bytes: `4·H·(E_c + CHUNK_NODE_ARRAYS·N_c)` for `E_c` edges and `N_c`
/// nodes (a chunk is at least one scene, whatever its size).
const CHUNK_BYTES: usize = 768 * 1024;
/// The node arrays of `N_c × H` floats a chunk keeps, for sizing it: two
/// encoder layers, `c_part`, `h` twice, `proj_r`, `proj_s`, `agg`, `q`, the
/// decoder's hidden layer.
const CHUNK_NODE_ARRAYS: usize = 10;

/// One worker's buffers for the chunked inference forward, reused from
/// chunk to chunk and call to call (they grow to the largest chunk).
#[derive(Clone, Debug, Default)]
struct ChunkScratch {
    node: Vec<Vec<f32>>,
    a_rel: Vec<f32>,
    c_part: Vec<f32>,
    h: [Vec<f32>; 2],
    proj_r: Vec<f32>,
    proj_s: Vec<f32>,
    agg: Vec<f32>,
    q: Vec<f32>,
    dec: Vec<Vec<f32>>,
    tile: TileScratch,
}

impl ChunkScratch {
    /// Grows every buffer to what a chunk of `nodes` nodes and `edges` edges
    /// of `net` needs, so that no chunk allocates, whichever worker runs it.
    fn reserve(&mut self, net: &PropNet, nodes: usize, edges: usize) {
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
struct ScratchPool(Vec<Mutex<ChunkScratch>>);

impl Clone for ScratchPool {
    /// Fresh, empty scratch of the same number of slots (scratch holds no
    /// state between calls).
    fn clone(&self) -> Self {
        Self(self.0.iter().map(|_| Mutex::default()).collect())
    }
}

/// What a forward pass keeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Record {
    /// Only what the next round needs (planning).
    Inference,
    /// Every intermediate, for [`PropNet::backward`] (training).
    Training,
}

/// Forward activations and backward scratch, reused across calls.
#[derive(Clone, Debug)]
pub struct Activations {
    record: Record,
    node: Vec<Vec<f32>>,
    edge: Vec<Vec<f32>>,
    a_rel: Vec<f32>,
    c_part: Vec<f32>,
    h: Vec<Vec<f32>>,
    r: Vec<Vec<f32>>,
    agg: Vec<Vec<f32>>,
    q: Vec<Vec<f32>>,
    proj_r: Vec<f32>,
    proj_s: Vec<f32>,
    dec: Vec<Vec<f32>>,
    output: Vec<f32>,
    nodes: usize,
    edges: usize,
    back: Vec<Vec<f32>>,
    tiles: Vec<TileScratch>,
    /// The edge pipeline's weights transposed, for the fused kernel.
    fused_wt: Vec<f32>,
    /// The chunked inference forward's chunks (node ranges of whole scenes).
    chunks: Vec<(usize, usize)>,
    /// The chunked inference forward's per-worker scratch.
    pool: ScratchPool,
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

/// The propagation network with its parameters (see the module docs).
#[derive(Clone, Debug)]
pub struct PropNet {
    config: NetworkConfig,
    params: Vec<f32>,
    node_encoder: Mlp,
    edge_encoder: Mlp,
    relation: Linear,
    particle: Linear,
    decoder: Mlp,
}

impl PropNet {
    /// Makes a network with PyTorch's default initialisation
    /// (`U(−1/√in, 1/√in)` for weights and biases), seeded.
    ///
    /// ```
    /// use d3fields_mppi::{NetworkConfig, PropNet};
    /// let net = PropNet::new(NetworkConfig::default(), 0)?;
    /// assert!(net.num_params() > 20_000);
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn new(config: NetworkConfig, seed: u64) -> Result<Self> {
        let mut net = Self::zeros(config)?;
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        for layer in net.linears().into_iter().cloned().collect::<Vec<_>>() {
            let bound = 1.0 / (layer.in_dim as f32).sqrt();
            for v in &mut net.params[layer.weight..layer.bias + layer.out_dim] {
                *v = rng.random_range(-bound..bound);
            }
        }
        Ok(net)
    }

    /// A network of the given shape with all parameters zero (to be filled,
    /// e.g. by [`crate::checkpoint::from_safetensors`]).
    ///
    /// ```
    /// use d3fields_mppi::{NetworkConfig, PropNet};
    /// let net = PropNet::zeros(NetworkConfig { hidden: 4, ..Default::default() })?;
    /// assert!(net.params().iter().all(|&p| p == 0.0));
    /// assert!(PropNet::zeros(NetworkConfig { mlp_layers: 1, ..Default::default() }).is_err());
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn zeros(config: NetworkConfig) -> Result<Self> {
        config.validate()?;
        let h = config.hidden;
        let mut dims = vec![h; config.mlp_layers + 1];
        let mut offset = 0;
        dims[0] = NODE_INPUTS;
        let node_encoder = Mlp::place("node_encoder", &dims, true, &mut offset);
        dims[0] = EDGE_INPUTS;
        let edge_encoder = Mlp::place("edge_encoder", &dims, true, &mut offset);
        let relation = Linear::place("relation_propagator".into(), 3 * h, h, &mut offset);
        let particle = Linear::place("particle_propagator".into(), 2 * h, h, &mut offset);
        dims[0] = h;
        dims[config.mlp_layers] = 3;
        let decoder = Mlp::place("decoder", &dims, false, &mut offset);
        Ok(Self { config, params: vec![0.0; offset], node_encoder, edge_encoder, relation, particle, decoder })
    }

    /// Sets [`NetworkConfig::threads`] (e.g. 1 when the planner already runs
    /// chunks of samples in parallel).
    pub fn set_threads(&mut self, threads: usize) {
        self.config.threads = threads;
    }
    /// The configuration.
    pub fn config(&self) -> &NetworkConfig {
        &self.config
    }
    /// All parameters as one flat vector (layout given by [`PropNet::linears`]).
    pub fn params(&self) -> &[f32] {
        &self.params
    }
    /// Mutable access to the parameters.
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }
    /// The number of parameters.
    pub fn num_params(&self) -> usize {
        self.params.len()
    }
    /// Every linear layer, in parameter order.
    pub fn linears(&self) -> Vec<&Linear> {
        let mut v: Vec<&Linear> = self.node_encoder.layers.iter().chain(&self.edge_encoder.layers).collect();
        v.push(&self.relation);
        v.push(&self.particle);
        v.extend(&self.decoder.layers);
        v
    }

    /// The multiply-adds of one forward pass over `nodes` nodes and `edges`
    /// edges (dense products only; gathers, scatters and ReLUs not counted).
    pub fn multiply_adds(&self, nodes: usize, edges: usize) -> u64 {
        let h = self.config.hidden as u64;
        let (n, e, p) = (nodes as u64, edges as u64, self.config.propagation_steps as u64);
        n * (self.node_encoder.multiply_adds() + h * h + p * 3 * h * h + self.decoder.multiply_adds())
            + e * (self.edge_encoder.multiply_adds() + h * h)
    }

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

        self.node_encoder.forward(prm, &batch.node_features, n, &mut acts.node, par);
        // a W_raᵀ (the relation bias is added on the receiver side, R_i below).
        acts.a_rel.resize(e * h, 0.0);
        if training {
            self.edge_encoder.forward(prm, &batch.edge_features, e, &mut acts.edge, par);
            let a = acts.edge.last().map(Vec::as_slice).unwrap_or(&[]);
            xwt(&mut acts.a_rel, e, a, self.relation.block(prm, 0, h), Accum::Replace, par);
        } else {
            self.edge_pipeline_tiled(batch, &mut acts.a_rel, &mut acts.tiles, &mut acts.fused_wt, par);
        }
        let c = acts.node.last().map(Vec::as_slice).unwrap_or(&[]);
        acts.c_part.resize(n * h, 0.0);
        xwt(&mut acts.c_part, n, c, self.particle.block(prm, 0, h), Accum::Replace, par);
        bias_add(&mut acts.c_part, &prm[self.particle.bias..self.particle.bias + h]);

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
            bias_add(&mut acts.proj_r, &prm[self.relation.bias..self.relation.bias + h]);
            xwt(&mut acts.proj_s, n, &hp, self.relation.block(prm, 2 * h, h), Accum::Replace, par);
            let mut agg = std::mem::take(&mut acts.agg[k]);
            agg.resize(n * h, 0.0);
            if training {
                let mut r = std::mem::take(&mut acts.r[k]);
                r.resize(e * h, 0.0);
                edge_kernel(batch, &acts.a_rel, &acts.proj_r, &acts.proj_s, h, &mut agg, Some(&mut r), Par::Seq);
                acts.r[k] = r;
            } else {
                edge_kernel(batch, &acts.a_rel, &acts.proj_r, &acts.proj_s, h, &mut agg, None, par);
            }
            let mut q = std::mem::take(&mut acts.q[k]);
            q.resize(n * h, 0.0);
            xwt(&mut q, n, &agg, self.particle.block(prm, h, h), Accum::Replace, par);
            let mut out = std::mem::take(&mut acts.h[ho]);
            out.resize(n * h, 0.0);
            residual_relu(&mut q, &acts.c_part, &hp, &mut out);
            acts.h[hi] = hp;
            acts.h[ho] = out;
            acts.agg[k] = agg;
            acts.q[k] = q;
        }
        let last = if training { p_steps } else { p_steps % 2 };
        self.decoder.forward(prm, &acts.h[last], n, &mut acts.dec, par);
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
        self.config.hidden == FUSED_WIDTH && self.edge_encoder.layers.len() < 4 && fused_available()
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
                layer.forward(prm, input, n, s1, true, Par::Seq);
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
        let fused = fused_store.as_ref().map(|(layers, k)| &layers[..*k]);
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
        fused: Option<&[DenseT<'_>]>,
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
        fused: Option<&[DenseT<'_>]>,
        s: &mut ChunkScratch,
        out: &mut [f32],
    ) {
        let h = self.config.hidden;
        let prm = &self.params;
        let rs = &batch.recv_start;
        let (e0, e1) = (rs[n0] as usize, rs[n1] as usize);
        let nc = n1 - n0;
        let ChunkScratch { node, a_rel, c_part, h: hs, proj_r, proj_s, agg, q, dec, tile } = s;
        self.node_encoder.forward(prm, &batch.node_features[n0 * NODE_INPUTS..n1 * NODE_INPUTS], nc, node, Par::Seq);
        // a W_raᵀ (the relation bias is added on the receiver side, R_i below).
        a_rel.resize((e1 - e0) * h, 0.0);
        let x = &batch.edge_features[e0 * EDGE_INPUTS..e1 * EDGE_INPUTS];
        match fused {
            Some(layers) => edge_pipeline_fused(x, layers, a_rel),
            None => self.edge_tiles(x, a_rel, tile),
        }
        let c = node.last().map(Vec::as_slice).unwrap_or(&[]);
        c_part.resize(nc * h, 0.0);
        xwt(c_part, nc, c, self.particle.block(prm, 0, h), Accum::Replace, Par::Seq);
        bias_add(c_part, &prm[self.particle.bias..self.particle.bias + h]);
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
            xwt(proj_r, nc, hp, self.relation.block(prm, h, h), Accum::Replace, Par::Seq);
            bias_add(proj_r, &prm[self.relation.bias..self.relation.bias + h]);
            xwt(proj_s, nc, hp, self.relation.block(prm, 2 * h, h), Accum::Replace, Par::Seq);
            edge_messages(recv, e0, senders, n0, a_rel, proj_r, proj_s, h, agg, &mut []);
            xwt(q, nc, agg, self.particle.block(prm, h, h), Accum::Replace, Par::Seq);
            residual_relu(q, c_part, hp, ho);
        }
        let last = if self.config.propagation_steps.is_multiple_of(2) { &*h0 } else { &*h1 };
        self.decoder.forward(prm, last, nc, dec, Par::Seq);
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
            edge_pipeline_fused(&batch.edge_features[first * EDGE_INPUTS..(first + rows) * EDGE_INPUTS], layers, out);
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

    /// The reverse pass of the last [`PropNet::forward`] (which must have used
    /// [`Record::Training`] on the same `batch`): given `d_output = ∂L/∂Δx`
    /// (`N × 3`), accumulates `∂L/∂θ` into `grads` (length
    /// [`PropNet::num_params`]) and `∂L/∂x` (through the edge inputs and
    /// the [`OutputHead`]) into
    /// `d_positions` (`N × 3`). Instance roots' positions are treated as
    /// the centroids of their members: their gradient goes to the members.
    pub fn backward(
        &self,
        batch: &GraphBatch,
        acts: &mut Activations,
        d_output: &[f32],
        grads: &mut [f32],
        d_positions: &mut [f32],
    ) -> Result<()> {
        let (n, e, h) = (acts.nodes, acts.edges, self.config.hidden);
        if acts.record != Record::Training
            || n != batch.num_nodes()
            || e != batch.num_edges()
            || acts.h.len() != self.config.propagation_steps + 1
        {
            return Err(Error::InvalidParameter {
                name: "acts",
                reason: "need a training forward pass on this batch".into(),
            });
        }
        check_len("d_output", d_output.len(), n * 3)?;
        check_len("grads", grads.len(), self.params.len())?;
        check_len("d_positions", d_positions.len(), n * 3)?;
        check_roots(batch, n)?;
        check_frames(&batch.scene_heading, &batch.scene_start, n)?;
        let par = self.config.par();
        let prm = &self.params;
        let p_steps = self.config.propagation_steps;
        acts.back.resize_with(10, Vec::new);
        let mut b = std::mem::take(&mut acts.back);
        let [dy, dh, scratch, dq, dagg, dr, ds, da_rel, dc_part, d_decoded] = &mut b[..] else {
            return Err(Error::InvalidParameter { name: "acts", reason: "scratch".into() });
        };
        self.config.head.backward(batch, &acts.output, d_output, d_decoded, d_positions);
        turn_rows(&batch.scene_heading, &batch.scene_start, d_decoded, Direction::ToFrame);
        let s = self.config.graph.displacement_scale;
        dy.clear();
        dy.extend(d_decoded.iter().map(|v| v * s));
        self.decoder.backward(prm, grads, &acts.h[p_steps], &acts.dec, dy, n, Some(dh), scratch, par);
        zero(da_rel, e * h);
        zero(dc_part, n * h);
        for p in (0..p_steps).rev() {
            // h^{p+1} = q^p + h^p with q^p = ReLU(c_part + agg^p W_paᵀ).
            dq.clear();
            dq.extend_from_slice(dh);
            relu_backward(dq, &acts.q[p]);
            for (a, v) in dc_part.iter_mut().zip(dq.iter()) {
                *a += v;
            }
            dw(grads, &self.particle, h, h, dq, &acts.agg[p], n, par);
            zero(dagg, n * h);
            dyw(dagg, n, dq, self.particle.block(prm, h, h), Accum::Replace, par);
            // r_e = ReLU(a_rel_e + R_recv + S_send), agg_i = Σ_{recv e = i} r_e.
            zero(dr, n * h);
            zero(ds, n * h);
            let r = &acts.r[p];
            for (ei, (&ri, &si)) in batch.receivers.iter().zip(&batch.senders).enumerate() {
                let (ri, si) = (ri as usize, si as usize);
                for k in 0..h {
                    if r[ei * h + k] > 0.0 {
                        let g = dagg[ri * h + k];
                        da_rel[ei * h + k] += g;
                        dr[ri * h + k] += g;
                        ds[si * h + k] += g;
                    }
                }
            }
            dw(grads, &self.relation, h, h, dr, &acts.h[p], n, par);
            dw(grads, &self.relation, 2 * h, h, ds, &acts.h[p], n, par);
            dyw(dh, n, dr, self.relation.block(prm, h, h), Accum::Add, par);
            dyw(dh, n, ds, self.relation.block(prm, 2 * h, h), Accum::Add, par);
        }
        // h⁰ = c, and c_part = c W_pcᵀ + b_p.
        let c = acts.node.last().map(Vec::as_slice).unwrap_or(&[]);
        add_colsum(&mut grads[self.particle.bias..self.particle.bias + h], dc_part, n);
        dw(grads, &self.particle, 0, h, dc_part, c, n, par);
        dyw(dh, n, dc_part, self.particle.block(prm, 0, h), Accum::Add, par);
        self.node_encoder.backward(prm, grads, &batch.node_features, &acts.node, dh, n, None, scratch, par);
        // a_rel = a W_raᵀ + b_r.
        let a = acts.edge.last().map(Vec::as_slice).unwrap_or(&[]);
        add_colsum(&mut grads[self.relation.bias..self.relation.bias + h], da_rel, e);
        dw(grads, &self.relation, 0, h, da_rel, a, e, par);
        zero(dy, e * h);
        dyw(dy, e, da_rel, self.relation.block(prm, 0, h), Accum::Replace, par);
        let mut d_edge = std::mem::take(dq);
        self.edge_encoder.backward(
            prm,
            grads,
            &batch.edge_features,
            &acts.edge,
            dy,
            e,
            Some(&mut d_edge),
            scratch,
            par,
        );
        let inv_r = 1.0 / self.config.graph.radius;
        // Root positions are their members' centroid: their gradient is spread
        // evenly over the members (and the roots' own entries are left as given).
        let saved: Vec<[f32; 3]> =
            batch.roots.iter().map(|&r| [0, 1, 2].map(|d| d_positions[r as usize * 3 + d])).collect();
        for (ei, (&ri, &si)) in batch.receivers.iter().zip(&batch.senders).enumerate() {
            // The relative position entered in the receiver's scene frame.
            let planar = turn(
                [d_edge[ei * EDGE_INPUTS], d_edge[ei * EDGE_INPUTS + 1]],
                heading_of_node(&batch.scene_heading, &batch.scene_start, ri as usize),
            );
            let g = [planar[0], planar[1], d_edge[ei * EDGE_INPUTS + 2]].map(|v| v * inv_r);
            for d in 0..3 {
                d_positions[ri as usize * 3 + d] += g[d];
                d_positions[si as usize * 3 + d] -= g[d];
            }
        }
        for (k, &r) in batch.roots.iter().enumerate() {
            let members = batch.root_members_of(k);
            let r = r as usize;
            let g = [0, 1, 2].map(|d| (d_positions[r * 3 + d] - saved[k][d]) / members.len().max(1) as f32);
            for &m in members {
                for d in 0..3 {
                    d_positions[m as usize * 3 + d] += g[d];
                }
            }
            for d in 0..3 {
                d_positions[r * 3 + d] = saved[k][d];
            }
        }
        *dq = d_edge;
        acts.back = b;
        Ok(())
    }
}

fn zero(v: &mut Vec<f32>, len: usize) {
    v.clear();
    v.resize(len, 0.0);
}

/// `agg_i = Σ_{e: recv e = i} ReLU(a_rel_e + R_i + S_{send e})`, storing the
/// edge messages in `r` when given.
#[allow(clippy::too_many_arguments)]
fn edge_kernel(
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
        (Some(r), _) => edge_messages(rs, 0, snd, 0, a_rel, proj_r, proj_s, h, agg, r),
        (None, Par::Seq) => edge_messages(rs, 0, snd, 0, a_rel, proj_r, proj_s, h, agg, &mut []),
        (None, _) => {
            const BLOCK: usize = 256;
            agg.par_chunks_mut(BLOCK * h).enumerate().for_each(|(b, rows)| {
                let first = b * BLOCK;
                edge_messages(&rs[first..], 0, snd, 0, a_rel, &proj_r[first * h..], proj_s, h, rows, &mut []);
            });
        }
    }
}

/// Splits `batch` into chunks of whole consecutive scenes for the chunked
/// inference forward, as node ranges in `chunks`, each of about
/// [`CHUNK_BYTES`] of working set for hidden width `h`. A chunk has at least
/// two nodes and never exactly one edge, unless it is the whole batch (faer's
/// one-row products sum in another order than its many-row ones). Returns
/// false, leaving the whole-batch path to run, when the batch lacks that
/// structure: no scenes, scene or receiver ranges out of order, or an edge
/// whose sender lies outside its receiver's scene.
fn plan_chunks(batch: &GraphBatch, h: usize, chunks: &mut Vec<(usize, usize)>) -> bool {
    chunks.clear();
    let (n, e) = (batch.num_nodes(), batch.num_edges());
    let (ss, rs) = (&batch.scene_start, &batch.recv_start);
    let ordered = |v: &[usize]| v.windows(2).all(|w| w[0] <= w[1]);
    if ss.len() < 2 || ss.first() != Some(&0) || ss.last() != Some(&n) || !ordered(ss) {
        return false;
    }
    if rs.first() != Some(&0) || rs.get(n).map(|&x| x as usize) != Some(e) || rs.windows(2).any(|w| w[0] > w[1]) {
        return false;
    }
    for w in ss.windows(2) {
        let (s0, s1) = (w[0], w[1]);
        if batch.senders[rs[s0] as usize..rs[s1] as usize].iter().any(|&s| !(s0..s1).contains(&(s as usize))) {
            return false;
        }
    }
    let edges = |n0: usize, n1: usize| (rs[n1] - rs[n0]) as usize;
    let bytes = |n0: usize, n1: usize| 4 * h * (edges(n0, n1) + CHUNK_NODE_ARRAYS * (n1 - n0));
    let whole_rows = |n0: usize, n1: usize| n1 - n0 >= 2 && edges(n0, n1) != 1;
    let (mut start, mut end) = (0, 0);
    for &s1 in &ss[1..] {
        if end > start && bytes(start, s1) > CHUNK_BYTES && whole_rows(start, end) {
            chunks.push((start, end));
            start = end;
        }
        end = s1;
    }
    chunks.push((start, end));
    // A last chunk short of rows joins the ones before until it is not.
    while chunks.len() > 1 && chunks.last().is_some_and(|&(a, b)| !whole_rows(a, b)) {
        if let Some((_, b)) = chunks.pop()
            && let Some(prev) = chunks.last_mut()
        {
            prev.1 = b;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{GraphBuilder, Scene};

    fn batch(sizes: &[usize], params: GraphParams) -> GraphBatch {
        let objs: Vec<Vec<f32>> = sizes
            .iter()
            .map(|&n| (0..n * 3).map(|i| 0.004 * (i % 7) as f32 + 0.001 * (i / 3) as f32).collect())
            .collect();
        let ids: Vec<Vec<u32>> = sizes.iter().map(|&n| vec![0; n]).collect();
        let scenes: Vec<Scene> = (0..sizes.len())
            .map(|k| Scene {
                objects: &objs[k],
                instance_ids: &ids[k],
                pusher: [0.0; 3],
                pusher_displacement: [0.01, 0.0, 0.0],
            })
            .collect();
        let mut b = GraphBatch::default();
        GraphBuilder::new(params).expect("builder").build(&scenes, &mut b).expect("build");
        b
    }

    /// Chunks are consecutive whole scenes covering the batch, near the byte
    /// budget, never of one node or one edge; a batch whose edges cross
    /// scenes, or that has no scenes, is not chunked.
    #[test]
    fn chunks_are_whole_scenes_within_budget() {
        let b = batch(&[60; 40], GraphParams::default());
        let mut chunks = Vec::new();
        assert!(plan_chunks(&b, 64, &mut chunks));
        assert!(chunks.len() > 4, "{chunks:?}");
        assert_eq!(chunks.first().map(|c| c.0), Some(0));
        assert_eq!(chunks.last().map(|c| c.1), Some(b.num_nodes()));
        let rs = &b.recv_start;
        for (w, &(n0, n1)) in chunks.windows(2).zip(&chunks) {
            assert_eq!(w[0].1, w[1].0);
            assert!(b.scene_start.contains(&n0) && b.scene_start.contains(&n1));
            let bytes = 4 * 64 * ((rs[n1] - rs[n0]) as usize + CHUNK_NODE_ARRAYS * (n1 - n0));
            assert!(
                bytes <= CHUNK_BYTES || b.scene_start.iter().filter(|&&s| n0 < s && s < n1).count() == 0,
                "{bytes}"
            );
        }
        // One-node scenes (no pusher nodes, no roots): chunks of at least two.
        let tiny =
            GraphParams { pusher: crate::graph::PusherShape::rod(0.0, 0), instance_roots: false, ..Default::default() };
        let b = batch(&[1; 5], tiny);
        assert!(plan_chunks(&b, 1 << 16, &mut chunks));
        assert!(chunks.iter().all(|&(n0, n1)| n1 - n0 >= 2), "{chunks:?}");
        // One-edge scenes (an object and one pusher node in reach): no one-edge chunk.
        let one =
            GraphParams { pusher: crate::graph::PusherShape::rod(0.0, 1), instance_roots: false, ..Default::default() };
        let b = batch(&[1; 5], one);
        assert_eq!(b.num_edges(), 5);
        assert!(plan_chunks(&b, 1 << 16, &mut chunks));
        assert!(
            chunks.len() > 1 && chunks.iter().all(|&(n0, n1)| b.recv_start[n1] - b.recv_start[n0] != 1),
            "{chunks:?}"
        );
        // Edges across scenes, or no scenes: the whole-batch path.
        let mut b = batch(&[20, 20], GraphParams::default());
        b.senders[0] = (b.num_nodes() - 1) as u32;
        assert!(!plan_chunks(&b, 64, &mut chunks));
        b.scene_start.clear();
        assert!(!plan_chunks(&b, 64, &mut chunks));
    }

    /// The chunked forward, the whole-batch inference forward (which runs
    /// for batches without scenes) and the training forward agree bit for
    /// bit, on a batch of one-edge scenes.
    #[test]
    fn whole_batch_inference_path_still_matches() {
        let one =
            GraphParams { pusher: crate::graph::PusherShape::rod(0.0, 1), instance_roots: false, ..Default::default() };
        let mut b = batch(&[1, 1, 3, 1, 1], one.clone());
        for hidden in [64, 24] {
            let net = PropNet::new(NetworkConfig { hidden, graph: one.clone(), threads: 1, ..Default::default() }, 3)
                .expect("net");
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let want = bits(net.forward(&b, &mut Activations::new(Record::Training)).expect("forward"));
            let chunked = bits(net.forward(&b, &mut Activations::new(Record::Inference)).expect("forward"));
            let saved = std::mem::take(&mut b.scene_start);
            let whole = bits(net.forward(&b, &mut Activations::new(Record::Inference)).expect("forward"));
            b.scene_start = saved;
            assert_eq!(chunked, want, "hidden {hidden}");
            assert_eq!(whole, want, "hidden {hidden}");
        }
    }
}
