//! The geometry pass on a [`BlockGrid`]: `d` and `valid` at the nodes of the
//! allocated blocks only, generated block by block (the points are never
//! materialised for the whole grid).
//!
//! # Culling views per block
//! A view gives `v_i = 0` at a point that projects outside its image or lies
//! behind it (`r_i ≤ 10⁻⁴`). A block is a box, so when all 8 of its corners
//! are in front of the camera its image is inside the box of the 8 projected
//! corners; when that box misses the image (widened by the half-pixel of the
//! nearest lookup), or when all 8 corners are behind the camera, no node of
//! the block sees the view and the block is evaluated without it. The result
//! is the same as evaluating every view, with fewer views per node: in a room
//! each camera sees a part of the walls.

use rayon::prelude::*;

use super::fused_field::{Field, Geometry};
use super::geometry::geometry_chunk;
use super::projection::ViewKernel;
use crate::block_grid::{BLOCK_EDGE, BLOCK_NODES, BlockGrid};
use crate::error::Result;

/// Blocks per parallel task (8192 nodes, as the dense pass).
const BLOCKS_PER_TASK: usize = 16;

/// Per-task scratch: the block's points and its visible views.
struct Scratch<'a> {
    points: Vec<[f32; 3]>,
    kernels: Vec<ViewKernel>,
    depths: Vec<&'a [f32]>,
}

impl Field {
    /// `d` and `valid` at every node of `blocks`, in its order
    /// (`b·512 + l`, see [`crate::block_grid`]). Nodes past the end of the
    /// lattice are invalid (`d = μ`), like the nodes the field does not see.
    ///
    /// ```
    /// use d3fields_core::{BlockGrid, Field, FieldParams, Grid};
    /// use d3fields_core::synthetic::w1_views;
    /// let field = Field::new(w1_views(4, 0).unwrap(), FieldParams::default()).unwrap();
    /// let lattice = Grid::new([-0.1, -0.1, -0.2], [0.1, 0.1, -0.1], 0.004).unwrap();
    /// let blocks = BlockGrid::from_blocks(lattice, &[0, 5]).unwrap();
    /// let g = field.geometry_on_blocks(&blocks).unwrap();
    /// assert_eq!(g.d.len(), 2 * 512);
    /// assert_eq!(g.d[600], field.geometry(&[blocks.node(1, 88)]).unwrap().d[0]);
    /// ```
    pub fn geometry_on_blocks(&self, blocks: &BlockGrid) -> Result<Geometry> {
        let n = blocks.len();
        let mut out = Geometry { d: vec![0.0; n], valid: vec![false; n] };
        let depths: Vec<&[f32]> = self.depths_rel().iter().map(|d| d.as_slice()).collect();
        let consts = self.consts();
        let mu = self.params().mu as f32;
        let nearest = self.params().depth_interp == crate::params::DepthInterp::Nearest;
        let task = BLOCKS_PER_TASK * BLOCK_NODES;
        out.d.par_chunks_mut(task).zip(out.valid.par_chunks_mut(task)).enumerate().for_each_init(
            || Scratch { points: vec![[0.0f32; 3]; BLOCK_NODES], kernels: Vec::new(), depths: Vec::new() },
            |scratch, (t, (d, valid))| {
                let first = t * BLOCKS_PER_TASK;
                for (k, (d, v)) in d.chunks_mut(BLOCK_NODES).zip(valid.chunks_mut(BLOCK_NODES)).enumerate() {
                    let b = first + k;
                    let (lo, hi) = block_box(blocks, b);
                    scratch.kernels.clear();
                    scratch.depths.clear();
                    for (kernel, &depth) in self.kernels().iter().zip(&depths) {
                        if sees_box(kernel, lo, hi, nearest) {
                            scratch.kernels.push(*kernel);
                            scratch.depths.push(depth);
                        }
                    }
                    if scratch.kernels.is_empty() {
                        d.fill(mu);
                        v.fill(false);
                        continue;
                    }
                    blocks.points_into(b, &mut scratch.points);
                    geometry_chunk(self.simd(), &scratch.kernels, &scratch.depths, &consts, &scratch.points, d, v);
                    // Partial blocks at the lattice's far faces: their outer nodes do not exist.
                    let c = blocks.block(b);
                    if (0..3).all(|a| (c[a] as usize + 1) * BLOCK_EDGE <= blocks.lattice().dims[a]) {
                        continue;
                    }
                    for l in 0..BLOCK_NODES {
                        if !blocks.in_lattice(blocks.node_index(b, l)) {
                            d[l] = mu;
                            v[l] = false;
                        }
                    }
                }
            },
        );
        Ok(out)
    }
}

/// The box spanned by block `b`'s nodes (first to last), metres.
fn block_box(blocks: &BlockGrid, b: usize) -> ([f32; 3], [f32; 3]) {
    (blocks.node(b, 0), blocks.node(b, BLOCK_NODES - 1))
}

/// Whether some point of the box `[lo, hi]` may project into `kernel`'s
/// image in front of it (conservative: `true` when unsure).
fn sees_box(kernel: &ViewKernel, lo: [f32; 3], hi: [f32; 3], nearest: bool) -> bool {
    let r = &kernel.rot;
    let (mut u_lo, mut u_hi, mut v_lo, mut v_hi) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    let mut behind = 0;
    for corner in 0..8 {
        let p: [f64; 3] = std::array::from_fn(|a| f64::from(if corner >> a & 1 == 1 { hi[a] } else { lo[a] }));
        let cam: [f64; 3] = std::array::from_fn(|row| {
            f64::from(r[3 * row]) * p[0]
                + f64::from(r[3 * row + 1]) * p[1]
                + f64::from(r[3 * row + 2]) * p[2]
                + f64::from(kernel.trans[row])
        });
        // A margin well beyond f32 rounding of the kernels' own projection.
        if cam[2] <= 1e-3 {
            behind += 1;
            continue;
        }
        let u = f64::from(kernel.fx) * cam[0] / cam[2] + f64::from(kernel.cx);
        let v = f64::from(kernel.fy) * cam[1] / cam[2] + f64::from(kernel.cy);
        u_lo = u_lo.min(u);
        u_hi = u_hi.max(u);
        v_lo = v_lo.min(v);
        v_hi = v_hi.max(v);
    }
    if behind == 8 {
        return false;
    }
    if behind > 0 {
        return true;
    }
    // Nearest reads pixel round(u), so u ∈ [−0.5, W − 0.5) can read; bilinear needs u ∈ [0, W − 1].
    let pad = if nearest { 0.5 } else { 0.0 } + 0.01;
    let (w, h) = (kernel.width as f64, kernel.height as f64);
    u_hi >= -pad && u_lo <= w - 1.0 + pad && v_hi >= -pad && v_lo <= h - 1.0 + pad
}
