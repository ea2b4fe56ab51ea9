//! The geometry pass on a [`BlockGrid`]: `d` and `valid` at the nodes of the
//! allocated blocks only, generated block by block (the points are never
//! materialised for the whole grid).

use rayon::prelude::*;

use super::fused_field::{Field, Geometry};
use super::geometry::geometry_chunk;
use crate::block_grid::{BLOCK_NODES, BlockGrid};
use crate::error::Result;

/// Blocks per parallel task (8192 nodes, as the dense pass).
const BLOCKS_PER_TASK: usize = 16;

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
        let task = BLOCKS_PER_TASK * BLOCK_NODES;
        out.d.par_chunks_mut(task).zip(out.valid.par_chunks_mut(task)).enumerate().for_each_init(
            || vec![[0.0f32; 3]; task],
            |points, (t, (d, valid))| {
                let first = t * BLOCKS_PER_TASK;
                let points = &mut points[..d.len()];
                blocks.points_into(first, points);
                geometry_chunk(self.simd(), self.kernels(), &depths, &consts, points, d, valid);
                // Partial blocks at the lattice's far faces: their outer nodes do not exist.
                for (k, (d, v)) in d.chunks_mut(BLOCK_NODES).zip(valid.chunks_mut(BLOCK_NODES)).enumerate() {
                    let c = blocks.block(first + k);
                    let full =
                        (0..3).all(|a| (c[a] as usize + 1) * crate::block_grid::BLOCK_EDGE <= blocks.lattice().dims[a]);
                    if full {
                        continue;
                    }
                    for l in 0..BLOCK_NODES {
                        if !blocks.in_lattice(blocks.node_index(first + k, l)) {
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
