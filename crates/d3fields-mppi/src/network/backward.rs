//! The backward pass: the hand-written reverse of the training forward,
//! with the gradient with respect to node positions.

use super::prop_net::PropNet;
use super::record::Record;
use super::scratch::Activations;
use crate::error::{Error, Result, check_len};
use crate::frame::{Direction, check_frames, heading_of_node, turn, turn_rows};
use crate::graph::{EDGE_INPUTS, GraphBatch, check_roots};
use crate::layers::{add_colsum, dw, dyw, relu_backward};
use faer::Accum;

impl PropNet {
    /// The reverse pass of the last [`PropNet::forward`] (which must have used
    /// [`Record::Training`] on the same `batch`): given `d_output = ∂L/∂Δx`
    /// (`N × 3`), accumulates `∂L/∂θ` into `grads` (length
    /// [`PropNet::num_params`]) and `∂L/∂x` (through the edge inputs and
    /// the [`OutputHead`](crate::head::OutputHead)) into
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

/// `v` as `len` zeros.
fn zero(v: &mut Vec<f32>, len: usize) {
    v.clear();
    v.resize(len, 0.0);
}
