//! Marching cubes on a [`BlockGrid`]: the same cells, cases and vertices as
//! [`super::MarchingCubes`] on the dense lattice, visited block by block.
//!
//! Every cell belongs to the block of its lowest corner; a cell on a block's
//! upper face takes its other corners from the neighbouring blocks (+x, +y,
//! +z and their combinations, found through the grid's occupancy bits), and a
//! cell with a corner in an unallocated block is skipped, as a cell with an
//! unobserved corner is. An edge's vertex belongs to the block of the edge's
//! lower end and is shared with the cells of other blocks around it, so the
//! mesh stays indexed and closes across block faces. Vertex positions and
//! triangles equal the dense extractor's on the same lattice (the vertices
//! are in block order instead of layer order).

use rayon::prelude::*;

use super::marching_cubes::{EDGES, INSIDE, Mesh, MeshParams, VALID, case_table};
use crate::block_grid::{BLOCK_EDGE, BLOCK_NODES, BlockGrid};
use crate::error::{Error, Result};

const NONE: u32 = u32::MAX;
/// Local index stride per axis inside a block.
const STRIDE: [usize; 3] = [1, BLOCK_EDGE, BLOCK_EDGE * BLOCK_EDGE];

/// Per-block output buffers, reused across calls.
#[derive(Debug, Clone, Default)]
struct BlockOut {
    positions: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
}

/// The block-sparse marching-cubes extractor and its workspace, reused
/// across calls.
#[derive(Debug, Clone, Default)]
pub struct BlockMarchingCubes {
    /// Per node: bit 0 inside (`d < iso`), bit 1 valid.
    flags: Vec<u8>,
    /// Per node and axis: the block-local index of the vertex on the edge from
    /// that node along +axis (meaningful only on crossing edges).
    edge_vertex: Vec<u16>,
    /// Per block: the allocated block at offset `(m & 1, m >> 1 & 1, m >> 2 & 1)`.
    neighbours: Vec<[u32; 8]>,
    out: Vec<BlockOut>,
    offsets: Vec<u32>,
    used: Vec<u32>,
}

impl BlockMarchingCubes {
    /// An extractor with an empty workspace (it grows on first use).
    ///
    /// ```
    /// use d3fields_core::{BlockGrid, Grid};
    /// use d3fields_core::mesh::{BlockMarchingCubes, MeshParams};
    /// // A sphere of radius 0.3 as an exact signed distance, on all blocks of a 0.05 lattice.
    /// let lattice = Grid::new([-0.5; 3], [0.5; 3], 0.05).unwrap(); // 20³ nodes, 3³ blocks
    /// let blocks = BlockGrid::from_blocks(lattice, &(0..27).collect::<Vec<u64>>()).unwrap();
    /// let d: Vec<f32> = blocks.points().iter().map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.3).collect();
    /// let valid: Vec<bool> = (0..blocks.len()).map(|k| blocks.in_lattice(blocks.node_index(k / 512, k % 512))).collect();
    /// let mesh = BlockMarchingCubes::new().extract(&blocks, &d, &valid, &MeshParams::default()).unwrap();
    /// assert!(mesh.num_triangles() > 0 && mesh.open_edges().is_empty());
    /// ```
    pub fn new() -> Self {
        Self::default()
    }

    /// The mesh of the level set `d = iso` of values `d` at the nodes of
    /// `blocks` (in its order), skipping cells with an invalid or unallocated
    /// corner. `d` and `valid` must have `blocks.len()` values; `d` must be
    /// finite where `valid` is true.
    pub fn extract(&mut self, blocks: &BlockGrid, d: &[f32], valid: &[bool], params: &MeshParams) -> Result<Mesh> {
        let mut mesh = Mesh::default();
        self.extract_into(blocks, d, valid, params, &mut mesh)?;
        Ok(mesh)
    }

    /// [`BlockMarchingCubes::extract`] into an existing mesh (its buffers are reused).
    pub fn extract_into(
        &mut self,
        blocks: &BlockGrid,
        d: &[f32],
        valid: &[bool],
        params: &MeshParams,
        mesh: &mut Mesh,
    ) -> Result<()> {
        let n = blocks.len();
        for (argument, len) in [("d", d.len()), ("valid", valid.len())] {
            if len != n {
                return Err(Error::Shape {
                    location: String::new(),
                    argument,
                    expected: format!("{n} elements ({} blocks of {BLOCK_NODES})", blocks.num_blocks()),
                    actual: format!("{len} elements"),
                });
            }
        }
        if !params.iso_m.is_finite() {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "iso_m",
                reason: format!("must be finite, got {}", params.iso_m),
            });
        }
        mesh.positions_in_world.clear();
        mesh.triangles.clear();
        if n == 0 {
            return Ok(());
        }
        let iso = params.iso_m;
        self.flags.resize(n, 0);
        let bad = self
            .flags
            .par_chunks_mut(BLOCK_NODES)
            .zip(d.par_chunks(BLOCK_NODES).zip(valid.par_chunks(BLOCK_NODES)))
            .enumerate()
            .filter_map(|(b, (f, (d, v)))| {
                let mut any_bad = false;
                for ((f, &d), &v) in f.iter_mut().zip(d).zip(v) {
                    let v8 = u8::from(v);
                    *f = (v8 * VALID) | (v8 & u8::from(d < iso));
                    any_bad |= v & !d.is_finite();
                }
                any_bad.then(|| (0..d.len()).find(|&k| v[k] && !d[k].is_finite()).map_or(0, |k| b * BLOCK_NODES + k))
            })
            .min();
        if let Some(k) = bad {
            return Err(Error::InvalidValue {
                location: format!("node {k}: "),
                argument: "d",
                reason: format!("{} at a valid node", d[k]),
            });
        }

        let num_blocks = blocks.num_blocks();
        self.neighbours.resize(num_blocks, [NONE; 8]);
        self.neighbours.par_iter_mut().enumerate().for_each(|(b, nb)| {
            let c = blocks.block(b);
            for (m, slot) in nb.iter_mut().enumerate() {
                let at = [c[0] + (m & 1) as u32, c[1] + (m >> 1 & 1) as u32, c[2] + (m >> 2 & 1) as u32];
                *slot = if m == 0 { b as u32 } else { blocks.find(at).map_or(NONE, |k| k as u32) };
            }
        });

        // Pass 1: vertices on the crossing edges owned by each block's nodes.
        if self.edge_vertex.len() != 3 * n {
            self.edge_vertex = vec![0; 3 * n];
        }
        self.out.resize_with(num_blocks, BlockOut::default);
        let (flags, neighbours) = (&self.flags, &self.neighbours);
        let step = blocks.step();
        self.out.par_iter_mut().zip(self.edge_vertex.par_chunks_mut(3 * BLOCK_NODES)).enumerate().for_each(
            |(b, (out, ev))| {
                out.positions.clear();
                out.triangles.clear();
                let own = &flags[b * BLOCK_NODES..(b + 1) * BLOCK_NODES];
                for l in 0..BLOCK_NODES {
                    let fa = own[l];
                    if fa & VALID == 0 {
                        continue;
                    }
                    let local = [l % BLOCK_EDGE, l / BLOCK_EDGE % BLOCK_EDGE, l / (BLOCK_EDGE * BLOCK_EDGE)];
                    for axis in 0..3 {
                        let kb = if local[axis] + 1 < BLOCK_EDGE {
                            b * BLOCK_NODES + l + STRIDE[axis]
                        } else {
                            match neighbours[b][1 << axis] {
                                NONE => continue,
                                nb => nb as usize * BLOCK_NODES + l - (BLOCK_EDGE - 1) * STRIDE[axis],
                            }
                        };
                        let fb = flags[kb];
                        if fa == fb || (fa & fb & VALID) == 0 {
                            continue;
                        }
                        let (da, db) = (d[b * BLOCK_NODES + l] - iso, d[kb] - iso);
                        let t = (da / (da - db)).clamp(0.0, 1.0);
                        let mut p = blocks.node(b, l);
                        p[axis] += t * step;
                        ev[3 * l + axis] = out.positions.len() as u16;
                        out.positions.push(p);
                    }
                }
            },
        );
        self.offsets.clear();
        let mut total = 0u32;
        for out in &self.out {
            self.offsets.push(total);
            total += out.positions.len() as u32;
        }

        // Pass 2: triangles of the cells whose lowest corner is in each block.
        let (edge_vertex, offsets) = (&self.edge_vertex, &self.offsets);
        let table = case_table();
        self.out.par_iter_mut().enumerate().for_each(|(b, out)| {
            let nb = &neighbours[b];
            for l in 0..BLOCK_NODES {
                if flags[b * BLOCK_NODES + l] & VALID == 0 {
                    continue;
                }
                let local = [l % BLOCK_EDGE, l / BLOCK_EDGE % BLOCK_EDGE, l / (BLOCK_EDGE * BLOCK_EDGE)];
                // Corner c at offset (c & 1, c >> 1 & 1, c >> 2 & 1): its (block, local node).
                let mut corner = [(0usize, 0usize); 8];
                let mut case = 0usize;
                let mut all_valid = true;
                for (c, slot) in corner.iter_mut().enumerate() {
                    let mut m = 0;
                    let mut lc = 0;
                    for a in 0..3 {
                        let mut i = local[a] + (c >> a & 1);
                        if i == BLOCK_EDGE {
                            m |= 1 << a;
                            i = 0;
                        }
                        lc += i * STRIDE[a];
                    }
                    let blk = nb[m];
                    if blk == NONE {
                        all_valid = false;
                        break;
                    }
                    let f = flags[blk as usize * BLOCK_NODES + lc];
                    if f & VALID == 0 {
                        all_valid = false;
                        break;
                    }
                    case |= usize::from(f & INSIDE) << c;
                    *slot = (blk as usize, lc);
                }
                if !all_valid || case == 0 || case == 255 {
                    continue;
                }
                let entry = &table[case];
                let vertex = |e: u8| -> u32 {
                    let (c0, axis) = EDGES[e as usize];
                    let (blk, lc) = corner[c0 as usize];
                    u32::from(edge_vertex[3 * (blk * BLOCK_NODES + lc) + axis as usize]) + offsets[blk]
                };
                for tri in &entry.triangles[..entry.len as usize] {
                    out.triangles.push([vertex(tri[0]), vertex(tri[1]), vertex(tri[2])]);
                }
            }
        });

        // Assemble, dropping vertices no valid cell uses.
        self.used.clear();
        self.used.resize(total as usize, 0);
        for out in &self.out {
            for t in &out.triangles {
                for &v in t {
                    self.used[v as usize] = 1;
                }
            }
        }
        let mut next = 0u32;
        for u in self.used.iter_mut() {
            if *u != 0 {
                *u = next;
                next += 1;
            } else {
                *u = NONE;
            }
        }
        mesh.positions_in_world.reserve(next as usize);
        for (out, &off) in self.out.iter().zip(&self.offsets) {
            for (j, p) in out.positions.iter().enumerate() {
                if self.used[off as usize + j] != NONE {
                    mesh.positions_in_world.push(*p);
                }
            }
        }
        let used = &self.used;
        mesh.triangles.extend(self.out.iter().flat_map(|o| o.triangles.iter().map(|t| t.map(|v| used[v as usize]))));
        Ok(())
    }
}
