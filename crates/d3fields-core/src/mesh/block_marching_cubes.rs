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

use std::sync::atomic::{AtomicU32, Ordering};

use rayon::prelude::*;

use super::marching_cubes::{EDGES, INSIDE, Mesh, MeshParams, SPREAD, VALID, case_table, check_iso, classify_nodes};
use crate::block_grid::{BLOCK_EDGE, BLOCK_NODES, BlockGrid};
use crate::error::{Error, Result};

const NONE: u32 = u32::MAX;
/// Local index stride per axis inside a block.
const STRIDE: [usize; 3] = [1, BLOCK_EDGE, BLOCK_EDGE * BLOCK_EDGE];

/// Nodes per side of a block with its +x, +y, +z neighbours' first layers.
const P: usize = BLOCK_EDGE + 1;
/// Nodes of that padded block.
const PADDED: usize = P * P * P;
/// Padded index stride per axis.
const PAD_STRIDE: [usize; 3] = [1, P, P * P];

/// Bit 0 of each byte.
const LOW_BITS: u64 = 0x0101_0101_0101_0101;

/// Eight consecutive padded flags as the bytes of a word (byte k = node x + k).
#[inline]
fn row8(pad: &[u8; PADDED], start: usize) -> u64 {
    let mut bytes = [0u8; 8];
    bytes.copy_from_slice(&pad[start..start + 8]);
    u64::from_le_bytes(bytes)
}

/// The flags of a block and of its neighbours' first node layers along
/// +x, +y, +z, as a `P³` array (0 = invalid where a neighbour is missing).
/// Returns whether every entry is the same (no crossing edge, no surface cell).
fn fill_padded(flags: &[u8], nb: &[u32; 8], pad: &mut [u8; PADDED]) -> bool {
    const E: usize = BLOCK_EDGE;
    let block = |m: usize| (nb[m] != NONE).then(|| &flags[nb[m] as usize * BLOCK_NODES..][..BLOCK_NODES]);
    let empty = [0u8; BLOCK_NODES];
    let own = block(0).unwrap_or(&empty);
    let [bx, by, bxy, bz, bxz, byz, bxyz] = [1, 2, 3, 4, 5, 6, 7].map(|m| block(m).unwrap_or(&empty));
    for z in 0..E {
        for y in 0..E {
            let row = (z * P + y) * P;
            pad[row..row + E].copy_from_slice(&own[(z * E + y) * E..][..E]);
            pad[row + E] = bx[(z * E + y) * E];
        }
        let row = (z * P + E) * P;
        pad[row..row + E].copy_from_slice(&by[z * E * E..][..E]);
        pad[row + E] = bxy[z * E * E];
    }
    for y in 0..E {
        let row = (E * P + y) * P;
        pad[row..row + E].copy_from_slice(&bz[y * E..][..E]);
        pad[row + E] = bxz[y * E];
    }
    let row = (E * P + E) * P;
    pad[row..row + E].copy_from_slice(&byz[..E]);
    pad[row + E] = bxyz[0];
    let first = pad[0];
    pad.iter().all(|&f| f == first)
}

/// The crossing edges a block owns: bit `3·l + axis` for the edge from its
/// node `l` along +axis, with the count of set bits before each word.
#[derive(Debug, Clone, Copy)]
struct CrossingEdges {
    bits: [u64; EDGE_WORDS],
    rank: [u16; EDGE_WORDS],
    count: u16,
}

/// Words of 64 edge bits per block.
const EDGE_WORDS: usize = 3 * BLOCK_NODES / 64;

impl Default for CrossingEdges {
    fn default() -> Self {
        Self { bits: [0; EDGE_WORDS], rank: [0; EDGE_WORDS], count: 0 }
    }
}

impl CrossingEdges {
    /// The block-local index of the vertex on edge `bit` (which must cross).
    #[inline]
    fn rank_of(&self, bit: usize) -> u32 {
        let (w, b) = (bit / 64, bit % 64);
        u32::from(self.rank[w]) + (self.bits[w] & ((1u64 << b) - 1)).count_ones()
    }
}

/// The block-sparse marching-cubes extractor and its workspace, reused
/// across calls. Its memory grows with the blocks: a node flag each, 240
/// bytes of crossing-edge bits per block, and the vertices and triangles.
#[derive(Debug, Default)]
pub struct BlockMarchingCubes {
    /// Per node: bit 0 inside (`d < iso`), bit 1 valid.
    flags: Vec<u8>,
    /// Per block: the allocated block at offset `(m & 1, m >> 1 & 1, m >> 2 & 1)`.
    neighbours: Vec<[u32; 8]>,
    edges: Vec<CrossingEdges>,
    /// First vertex of each block.
    offsets: Vec<u32>,
    positions: Vec<[f32; 3]>,
    /// Per block: its cells' triangles.
    triangles: Vec<Vec<[u32; 3]>>,
    used: Vec<AtomicU32>,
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
        check_iso(params.iso_m)?;
        mesh.positions_in_world.clear();
        mesh.triangles.clear();
        if n == 0 {
            return Ok(());
        }
        let iso = params.iso_m;
        classify_nodes(&mut self.flags, d, valid, iso, BLOCK_NODES)?;

        let num_blocks = blocks.num_blocks();
        self.neighbours.resize(num_blocks, [NONE; 8]);
        self.neighbours.par_iter_mut().enumerate().for_each(|(b, nb)| {
            let c = blocks.block(b);
            for (m, slot) in nb.iter_mut().enumerate() {
                let at = [c[0] + (m & 1) as u32, c[1] + (m >> 1 & 1) as u32, c[2] + (m >> 2 & 1) as u32];
                *slot = if m == 0 { b as u32 } else { blocks.find(at).map_or(NONE, |k| k as u32) };
            }
        });

        // Pass 1: which edges owned by each block's nodes cross the level set
        // (bit 3·l + axis), and their count; a block's vertices are numbered in bit order.
        self.edges.resize(num_blocks, CrossingEdges::default());
        let (flags, neighbours) = (&self.flags, &self.neighbours);
        self.edges.par_iter_mut().enumerate().for_each_init(
            || [0u8; PADDED],
            |pad, (b, edges)| {
                *edges = CrossingEdges::default();
                if fill_padded(flags, &neighbours[b], pad) {
                    return;
                }
                // Eight nodes of a row at once: flags are 0 (invalid), 2 (valid, outside) or
                // 3 (valid, inside), so an edge crosses iff both ends have bit 1 and the ends
                // differ in bit 0.
                for lz in 0..BLOCK_EDGE {
                    for ly in 0..BLOCK_EDGE {
                        let pi = (lz * P + ly) * P;
                        let a = row8(pad, pi);
                        for (axis, stride) in PAD_STRIDE.iter().enumerate() {
                            let b = row8(pad, pi + stride);
                            let mut cross = ((a & b) >> 1) & (a ^ b) & LOW_BITS;
                            while cross != 0 {
                                let lx = cross.trailing_zeros() as usize / 8;
                                cross &= cross - 1;
                                let bit = 3 * ((lz * BLOCK_EDGE + ly) * BLOCK_EDGE + lx) + axis;
                                edges.bits[bit / 64] |= 1 << (bit % 64);
                            }
                        }
                    }
                }
                let mut acc = 0u16;
                for (rank, word) in edges.rank.iter_mut().zip(&edges.bits) {
                    *rank = acc;
                    acc += word.count_ones() as u16;
                }
                edges.count = acc;
            },
        );
        self.offsets.clear();
        let mut total = 0u32;
        for e in &self.edges {
            self.offsets.push(total);
            total += u32::from(e.count);
        }

        // Pass 1b: the vertices, each block writing its own slice.
        self.positions.resize(total as usize, [0.0; 3]);
        let mut slices: Vec<&mut [[f32; 3]]> = Vec::with_capacity(num_blocks);
        let mut rest = &mut self.positions[..];
        for e in &self.edges {
            let (head, tail) = rest.split_at_mut(e.count as usize);
            slices.push(head);
            rest = tail;
        }
        let step = blocks.step();
        let edges = &self.edges;
        slices.into_par_iter().enumerate().for_each(|(b, out)| {
            let mut k = 0;
            for (w, &word) in edges[b].bits.iter().enumerate() {
                let mut bits = word;
                while bits != 0 {
                    let bit = w * 64 + bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    let (l, axis) = (bit / 3, bit % 3);
                    let local = [l % BLOCK_EDGE, l / BLOCK_EDGE % BLOCK_EDGE, l / (BLOCK_EDGE * BLOCK_EDGE)];
                    // The edge's far end is in this block or the neighbour along +axis.
                    let kb = if local[axis] + 1 < BLOCK_EDGE {
                        b * BLOCK_NODES + l + STRIDE[axis]
                    } else {
                        neighbours[b][1 << axis] as usize * BLOCK_NODES + l - (BLOCK_EDGE - 1) * STRIDE[axis]
                    };
                    let (da, db) = (d[b * BLOCK_NODES + l] - iso, d[kb] - iso);
                    let t = (da / (da - db)).clamp(0.0, 1.0);
                    let mut p = blocks.node(b, l);
                    p[axis] += t * step;
                    out[k] = p;
                    k += 1;
                }
            }
        });

        // Pass 2: triangles of the cells whose lowest corner is in each block.
        self.triangles.resize_with(num_blocks, Vec::new);
        let offsets = &self.offsets;
        let table = case_table();
        self.triangles.par_iter_mut().enumerate().for_each_init(
            || [0u8; PADDED],
            |pad, (b, out)| {
                out.clear();
                let nb = &neighbours[b];
                if fill_padded(flags, nb, pad) {
                    return;
                }
                for lz in 0..BLOCK_EDGE {
                    for ly in 0..BLOCK_EDGE {
                        // Column code of padded column x: bits 0–3 inside, 4–7 valid, of the
                        // four nodes (y, z), (y + 1, z), (y, z + 1), (y + 1, z + 1).
                        let base = (lz * P + ly) * P;
                        // A row of cells is all on one side when the 4 node rows, and their
                        // shifts by one node, are all inside or all outside.
                        let rows =
                            [0, P, P * P, P * P + P].map(|off| [row8(pad, base + off), row8(pad, base + off + 1)]);
                        let any = rows.iter().flatten().fold(0, |acc, r| acc | r) & LOW_BITS;
                        let all = rows.iter().flatten().fold(u64::MAX, |acc, r| acc & r) & LOW_BITS;
                        if any == 0 || all == LOW_BITS {
                            continue;
                        }
                        let column = |x: usize| -> u8 {
                            let mut c = 0u8;
                            for (j, off) in [0, P, P * P, P * P + P].into_iter().enumerate() {
                                let f = pad[base + off + x];
                                c |= (f & INSIDE) << j | ((f & VALID) >> 1) << (4 + j);
                            }
                            c
                        };
                        let mut left = column(0);
                        for lx in 0..BLOCK_EDGE {
                            let right = column(lx + 1);
                            let (a, c) = (left, right);
                            left = right;
                            if (a & c) >> 4 != 0xF || (a & 0xF == c & 0xF && (a & 0xF == 0 || a & 0xF == 0xF)) {
                                continue;
                            }
                            // Corner c = dx + 2j: the left column gives the even corners, the right the odd.
                            let case = SPREAD[(a & 0xF) as usize] as usize | (SPREAD[(c & 0xF) as usize] as usize) << 1;
                            let entry = &table[case];
                            let vertex = |e: u8| -> u32 {
                                let (c0, axis) = EDGES[e as usize];
                                let c0 = c0 as usize;
                                let local = [lx + (c0 & 1), ly + (c0 >> 1 & 1), lz + (c0 >> 2 & 1)];
                                let (mut m, mut lc) = (0, 0);
                                for a in 0..3 {
                                    if local[a] == BLOCK_EDGE {
                                        m |= 1 << a;
                                    } else {
                                        lc += local[a] * STRIDE[a];
                                    }
                                }
                                // The corner is valid, so its block exists.
                                let blk = nb[m] as usize;
                                edges[blk].rank_of(3 * lc + axis as usize) + offsets[blk]
                            };
                            for tri in &entry.triangles[..entry.len as usize] {
                                out.push([vertex(tri[0]), vertex(tri[1]), vertex(tri[2])]);
                            }
                        }
                    }
                }
            },
        );

        // Assemble, dropping vertices no valid cell uses.
        self.used.clear();
        self.used.resize_with(total as usize, || AtomicU32::new(0));
        {
            let used = &self.used;
            self.triangles.par_iter().for_each(|block| {
                for t in block {
                    for &v in t {
                        used[v as usize].store(1, Ordering::Relaxed);
                    }
                }
            });
        }
        let mut next = 0u32;
        for u in self.used.iter_mut() {
            let u = u.get_mut();
            if *u != 0 {
                *u = next;
                next += 1;
            } else {
                *u = NONE;
            }
        }
        mesh.positions_in_world.reserve(next as usize);
        mesh.positions_in_world.extend(
            self.positions.iter().zip(&self.used).filter(|(_, u)| u.load(Ordering::Relaxed) != NONE).map(|(p, _)| *p),
        );
        let used = &self.used;
        self.triangles.par_iter_mut().for_each(|block| {
            for t in block.iter_mut() {
                *t = t.map(|v| used[v as usize].load(Ordering::Relaxed));
            }
        });
        mesh.triangles.reserve(self.triangles.iter().map(Vec::len).sum());
        for t in &self.triangles {
            mesh.triangles.extend_from_slice(t);
        }
        Ok(())
    }
}
