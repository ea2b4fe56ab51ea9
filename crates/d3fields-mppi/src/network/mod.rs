//! The propagation network (PropNet / DPI-Net style) over a
//! [`GraphBatch`](crate::graph::GraphBatch):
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
//!
//! **SIMD.** The network's own kernels (biases, ReLUs, the edge messages, the
//! fused edge pipeline) run at the [`PropNet::simd`] level, detected when the
//! network is made and forceable with [`PropNet::with_simd`]; every level
//! gives the same bits (see `kernels.rs`). faer chooses the instruction set
//! of its products itself. For `H = 64` on a CPU with FMA, the chunked
//! inference forward runs its node-side products (the node encoder, `W_pc`,
//! `W_rr`, `W_rs`, `W_pa`, the decoder's hidden layers) in the fused
//! kernel too: the same in-order FMA chains as faer's products on a chunk's
//! `N_c ≥ 2` rows, without faer's packing and dispatch per product; the
//! decoder's last layer (3 outputs) stays with faer.
//!
//! The files, by stage: `config.rs` ([`NetworkConfig`]), `prop_net.rs`
//! ([`PropNet`]: parameters and layout), `record.rs` ([`Record`]),
//! `scratch.rs` ([`Activations`] and the inference scratch), `chunks.rs`
//! (splitting a batch into chunks of scenes), `forward.rs`, `backward.rs`.

mod backward;
mod chunks;
mod config;
mod forward;
mod prop_net;
mod record;
mod scratch;
#[cfg(test)]
mod tests;

pub use config::NetworkConfig;
pub use prop_net::PropNet;
pub use record::Record;
pub use scratch::Activations;
