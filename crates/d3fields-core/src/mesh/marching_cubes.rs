//! Marching cubes on a [`Grid`]: the zero level set of the signed distance
//! `d` as an indexed triangle mesh with sub-voxel vertices.
//!
//! # Algorithm
//! Every cell (8 neighbouring grid nodes) whose 8 corners are all valid is
//! classified by which corners are *inside* (`d < iso`): one of 256 cases. A
//! grid edge whose two ends are on different sides carries one vertex at the
//! linear interpolation of `d` along it,
//!
//! ```text
//! x = x_a + t·(x_b − x_a),    t = (d_a − iso) / (d_a − d_b) ∈ [0, 1],
//! ```
//!
//! shared by the (up to 4) cells around the edge, so the mesh is indexed and
//! closed wherever all cells around the surface are valid. A cell with an
//! invalid corner is skipped: unobserved space is unknown, not empty, so the
//! surface has a boundary there instead of a spurious wall.
//!
//! # The case table
//! The standard 256-case table is *generated* (once, at first use) rather
//! than typed in: on each cube face, walking the corners counter-clockwise
//! about the outward face normal, each maximal run of inside corners gives
//! one directed segment from the edge where the walk enters the run to the
//! edge where it leaves it. Ambiguous faces (two diagonal inside corners) thus
//! always separate the inside corners. The rule depends only on the face's
//! four signs, so two cells sharing a face make the same choice and the mesh
//! has no cracks. The segments of the six faces chain into closed loops
//! (each crossing edge starts one segment and ends one), and each loop is
//! fan-triangulated. With this orientation every triangle `(a, b, c)` has
//! `(b − a) × (c − a)` pointing to the outside (`d > iso`), which for the
//! field's TSDF is free space, i.e. along `∇d`.
//!
//! The reference implementation snaps vertices to grid nodes and smooths
//! them; this keeps sub-voxel precision instead.
//!
//! # Cost
//! Two parallel passes over z-layers: vertices on the crossing edges owned by
//! each node layer, then triangles of each cell layer. The dense edge→vertex
//! map and the per-layer buffers live in a reusable [`MarchingCubes`]
//! workspace.

use std::sync::OnceLock;

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::grid::Grid;

/// An indexed triangle mesh in the world frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    /// Vertex positions, world frame, metres.
    pub positions_in_world: Vec<[f32; 3]>,
    /// Triangles as vertex indices, oriented so that `(b − a) × (c − a)`
    /// points to the outside (`d > iso`, free space).
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// Number of vertices.
    pub fn num_vertices(&self) -> usize {
        self.positions_in_world.len()
    }

    /// Number of triangles.
    pub fn num_triangles(&self) -> usize {
        self.triangles.len()
    }

    /// Area-weighted face normals summed at each vertex and normalised
    /// (`[0, 0, 0]` for a vertex of only degenerate triangles).
    pub fn face_normals_at_vertices(&self) -> Vec<[f32; 3]> {
        let mut acc = vec![[0.0f64; 3]; self.positions_in_world.len()];
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.positions_in_world[i as usize].map(f64::from));
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
            for &i in t {
                for k in 0..3 {
                    acc[i as usize][k] += n[k];
                }
            }
        }
        acc.iter()
            .map(|n| {
                let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                if l > 0.0 { [(n[0] / l) as f32, (n[1] / l) as f32, (n[2] / l) as f32] } else { [0.0; 3] }
            })
            .collect()
    }

    /// Mesh edges used by other than exactly two triangles with opposite
    /// directions (boundary or non-manifold edges), as vertex pairs
    /// `(low, high)`. Empty for a closed, consistently oriented mesh.
    pub fn open_edges(&self) -> Vec<(u32, u32)> {
        let mut directed: Vec<(u32, u32)> = self
            .triangles
            .iter()
            .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
            .filter(|(a, b)| a != b)
            .collect();
        directed.sort_unstable();
        let mut open = Vec::new();
        for &(a, b) in &directed {
            if !(count(&directed, (a, b)) == 1 && count(&directed, (b, a)) == 1) {
                open.push((a.min(b), a.max(b)));
            }
        }
        open.sort_unstable();
        open.dedup();
        open
    }
}

fn count(sorted: &[(u32, u32)], key: (u32, u32)) -> usize {
    let lo = sorted.partition_point(|&e| e < key);
    let hi = sorted.partition_point(|&e| e <= key);
    hi - lo
}

/// Parameters of [`MarchingCubes::extract`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshParams {
    /// The level set extracted, metres of `d` (0: the observed surface).
    pub iso_m: f32,
}

impl Default for MeshParams {
    fn default() -> Self {
        Self { iso_m: 0.0 }
    }
}

/// Per-layer output buffers, reused across calls.
#[derive(Debug, Clone, Default)]
struct Layer {
    positions: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
}

/// The marching-cubes extractor and its workspace (edge→vertex map, per-layer
/// buffers), reused across calls to avoid reallocating.
#[derive(Debug, Clone, Default)]
pub struct MarchingCubes {
    /// Per node: bit 0 inside (`d < iso`), bit 1 valid.
    flags: Vec<u8>,
    /// Per node and axis: the layer-local index of the vertex on the edge
    /// from that node along +axis (meaningful only on crossing edges).
    edge_vertex: Vec<u32>,
    layers: Vec<Layer>,
    offsets: Vec<u32>,
    used: Vec<u32>,
}

pub(crate) const INSIDE: u8 = 1;
pub(crate) const VALID: u8 = 2;

/// An error naming `iso_m` unless the level set is finite.
pub(crate) fn check_iso(iso_m: f32) -> Result<()> {
    if iso_m.is_finite() {
        return Ok(());
    }
    Err(Error::InvalidValue {
        location: String::new(),
        argument: "iso_m",
        reason: format!("must be finite, got {iso_m}"),
    })
}

/// Each node's flags (bit 0 inside, `d < iso`; bit 1 valid) into `flags`,
/// in parallel chunks of `chunk` nodes; an error naming the first valid node
/// whose `d` is not finite. Shared by the dense and the block extractor.
pub(crate) fn classify_nodes(flags: &mut Vec<u8>, d: &[f32], valid: &[bool], iso: f32, chunk: usize) -> Result<()> {
    flags.resize(d.len(), 0);
    let bad = flags
        .par_chunks_mut(chunk)
        .zip(d.par_chunks(chunk).zip(valid.par_chunks(chunk)))
        .enumerate()
        .filter_map(|(c, (f, (d, v)))| {
            let mut any_bad = false;
            for ((f, &d), &v) in f.iter_mut().zip(d).zip(v) {
                let v8 = u8::from(v);
                *f = (v8 * VALID) | (v8 & u8::from(d < iso));
                any_bad |= v & !d.is_finite();
            }
            // Rare path: locate the offending node.
            any_bad.then(|| (0..d.len()).find(|&k| v[k] && !d[k].is_finite()).map_or(0, |k| c * chunk + k))
        })
        .min();
    match bad {
        Some(k) => Err(Error::InvalidValue {
            location: format!("node {k}: "),
            argument: "d",
            reason: format!("{} at a valid node", d[k]),
        }),
        None => Ok(()),
    }
}

impl MarchingCubes {
    /// An extractor with an empty workspace (it grows on first use).
    ///
    /// ```
    /// use d3fields_core::Grid;
    /// use d3fields_core::mesh::{MarchingCubes, MeshParams};
    /// // A sphere of radius 0.3 as an exact signed distance on a 0.1 grid.
    /// let grid = Grid::new([-0.5; 3], [0.5; 3], 0.1).unwrap();
    /// let d: Vec<f32> = grid.points().iter().map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.3).collect();
    /// let valid = vec![true; d.len()];
    /// let mesh = MarchingCubes::new().extract(&grid, &d, &valid, &MeshParams::default()).unwrap();
    /// assert!(mesh.num_triangles() > 0 && mesh.open_edges().is_empty());
    /// ```
    pub fn new() -> Self {
        Self::default()
    }

    /// The mesh of the level set `d = iso` of values `d` at the nodes of
    /// `grid` (x fastest, see [`Grid`]), skipping cells with an invalid
    /// corner. `d` and `valid` must have `grid.len()` values; `d` may be
    /// anything where `valid` is false and must be finite where it is true.
    pub fn extract(&mut self, grid: &Grid, d: &[f32], valid: &[bool], params: &MeshParams) -> Result<Mesh> {
        let mut mesh = Mesh::default();
        self.extract_into(grid, d, valid, params, &mut mesh)?;
        Ok(mesh)
    }

    /// [`MarchingCubes::extract`] into an existing mesh (its buffers are reused).
    pub fn extract_into(
        &mut self,
        grid: &Grid,
        d: &[f32],
        valid: &[bool],
        params: &MeshParams,
        mesh: &mut Mesh,
    ) -> Result<()> {
        let n = grid.len();
        for (argument, len) in [("d", d.len()), ("valid", valid.len())] {
            if len != n {
                return Err(Error::Shape {
                    location: String::new(),
                    argument,
                    expected: format!("{n} elements (grid {:?})", grid.dims),
                    actual: format!("{len} elements"),
                });
            }
        }
        let finite_min = grid.min.iter().all(|v| v.is_finite());
        if !(grid.step.is_finite() && grid.step > 0.0 && finite_min) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "grid",
                reason: format!("needs a positive finite step and a finite min, got {grid:?}"),
            });
        }
        if n == 0 {
            mesh.positions_in_world.clear();
            mesh.triangles.clear();
            return Ok(());
        }
        check_iso(params.iso_m)?;
        if n > (u32::MAX / 4) as usize {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "grid",
                reason: format!("{n} nodes exceed the u32 vertex index range"),
            });
        }
        let table = case_table();
        let [nx, ny, nz] = grid.dims;
        let layer_len = nx * ny;
        let iso = params.iso_m;

        classify_nodes(&mut self.flags, d, valid, iso, layer_len)?;

        // Pass 1: vertices on the crossing edges owned by each node layer.
        if self.edge_vertex.len() != 3 * n {
            // Entries are read only where pass 1 wrote them: a fresh zeroed
            // allocation (lazily zeroed pages) avoids writing 12 bytes per node.
            self.edge_vertex = vec![0; 3 * n];
        }
        self.layers.resize_with(nz, Layer::default);
        let flags = &self.flags;
        self.layers.par_iter_mut().zip(self.edge_vertex.par_chunks_mut(3 * layer_len)).enumerate().for_each(
            |(iz, (layer, ev))| {
                layer.positions.clear();
                layer.triangles.clear();
                let base = iz * layer_len;
                let this = &flags[base..base + layer_len];
                let above = (iz + 1 < nz).then(|| &flags[base + layer_len..base + 2 * layer_len]);
                // A crossing edge: both ends valid, inside bits different.
                let crossing = |fa: u8, fb: u8| fa != fb && (fa & fb & VALID) != 0;
                let emit = |layer: &mut Layer, ev: &mut [u32], ix: usize, iy: usize, axis: usize, kb: usize| {
                    let k = base + iy * nx + ix;
                    let (da, db) = (d[k] - iso, d[kb] - iso);
                    let t = (da / (da - db)).clamp(0.0, 1.0);
                    let mut p = grid.node(ix, iy, iz);
                    p[axis] += t * grid.step;
                    ev[3 * (iy * nx + ix) + axis] = layer.positions.len() as u32;
                    layer.positions.push(p);
                };
                for iy in 0..ny {
                    let row = &this[iy * nx..(iy + 1) * nx];
                    let next_row = (iy + 1 < ny).then(|| &this[(iy + 1) * nx..(iy + 2) * nx]);
                    let row_above = above.map(|a| &a[iy * nx..(iy + 1) * nx]);
                    for ix in 0..nx {
                        let fa = row[ix];
                        if fa & VALID == 0 {
                            continue;
                        }
                        let k = base + iy * nx + ix;
                        if ix + 1 < nx && crossing(fa, row[ix + 1]) {
                            emit(layer, ev, ix, iy, 0, k + 1);
                        }
                        if next_row.is_some_and(|r| crossing(fa, r[ix])) {
                            emit(layer, ev, ix, iy, 1, k + nx);
                        }
                        if row_above.is_some_and(|r| crossing(fa, r[ix])) {
                            emit(layer, ev, ix, iy, 2, k + layer_len);
                        }
                    }
                }
            },
        );
        self.offsets.clear();
        let mut total = 0u32;
        for layer in &self.layers {
            self.offsets.push(total);
            total += layer.positions.len() as u32;
        }

        // Pass 2: triangles of each cell layer (between node layers iz and iz + 1).
        let (edge_vertex, offsets) = (&self.edge_vertex, &self.offsets);
        let corner_offset: [usize; 8] =
            std::array::from_fn(|c| (c & 1) + ((c >> 1) & 1) * nx + ((c >> 2) & 1) * layer_len);
        self.layers.par_iter_mut().enumerate().take(nz.saturating_sub(1)).for_each(|(iz, layer)| {
            for iy in 0..ny.saturating_sub(1) {
                // The four node rows of this cell row, j = dy + 2·dz.
                let rows: [&[u8]; 4] = std::array::from_fn(|j| {
                    let start = ((iz + j / 2) * ny + iy + j % 2) * nx;
                    &flags[start..start + nx]
                });
                // Column code of node column ix: bits 0–3 inside, bits 4–7 valid, per row j.
                let column = |ix: usize| -> u8 {
                    let mut c = 0u8;
                    for (j, row) in rows.iter().enumerate() {
                        let f = row[ix];
                        c |= (f & INSIDE) << j | ((f & VALID) >> 1) << (4 + j);
                    }
                    c
                };
                let mut left = column(0);
                for ix in 0..nx.saturating_sub(1) {
                    let right = column(ix + 1);
                    let (a, b) = (left, right);
                    left = right;
                    if (a & b) >> 4 != 0xF || (a & 0xF == b & 0xF && (a & 0xF == 0 || a & 0xF == 0xF)) {
                        continue;
                    }
                    // Corner c = dx + 2j: the left column gives the even corners, the right the odd.
                    let case = SPREAD[(a & 0xF) as usize] as usize | (SPREAD[(b & 0xF) as usize] as usize) << 1;
                    let k0 = (iz * ny + iy) * nx + ix;
                    let entry = &table[case];
                    let vertex = |e: u8| -> u32 {
                        let (c0, axis) = EDGES[e as usize];
                        let kn = k0 + corner_offset[c0 as usize];
                        edge_vertex[3 * kn + axis as usize] + offsets[kn / layer_len]
                    };
                    for tri in &entry.triangles[..entry.len as usize] {
                        layer.triangles.push([vertex(tri[0]), vertex(tri[1]), vertex(tri[2])]);
                    }
                }
            }
        });

        // Assemble, dropping vertices no valid cell uses.
        mesh.positions_in_world.clear();
        mesh.triangles.clear();
        self.used.clear();
        self.used.resize(total as usize, 0);
        for layer in &self.layers {
            for t in &layer.triangles {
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
                *u = u32::MAX;
            }
        }
        mesh.positions_in_world.reserve(next as usize);
        for (layer, &off) in self.layers.iter().zip(&self.offsets) {
            for (j, p) in layer.positions.iter().enumerate() {
                if self.used[off as usize + j] != u32::MAX {
                    mesh.positions_in_world.push(*p);
                }
            }
        }
        let used = &self.used;
        mesh.triangles.extend(self.layers.iter().flat_map(|l| l.triangles.iter().map(|t| t.map(|v| used[v as usize]))));
        Ok(())
    }
}

/// The 12 cube edges as (lower corner, axis); corner `c` sits at offset
/// `(c & 1, (c >> 1) & 1, (c >> 2) & 1)`.
pub(crate) const EDGES: [(u8, u8); 12] = {
    let mut e = [(0u8, 0u8); 12];
    let mut n = 0;
    let mut axis = 0;
    while axis < 3 {
        let mut c = 0;
        while c < 8 {
            if c & (1 << axis) == 0 {
                e[n] = (c as u8, axis as u8);
                n += 1;
            }
            c += 1;
        }
        axis += 1;
    }
    e
};

/// Bit j of a 4-bit column code moved to bit 2j.
pub(crate) const SPREAD: [u8; 16] = {
    let mut t = [0u8; 16];
    let mut v = 0;
    while v < 16 {
        let mut j = 0;
        while j < 4 {
            if v >> j & 1 == 1 {
                t[v] |= 1 << (2 * j);
            }
            j += 1;
        }
        v += 1;
    }
    t
};

/// One case of the table: up to 10 triangles of cube-edge indices.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Case {
    pub(crate) triangles: [[u8; 3]; 10],
    pub(crate) len: u8,
}

fn edge_index(a: usize, b: usize) -> usize {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    let axis = (hi ^ lo).trailing_zeros() as u8;
    EDGES.iter().position(|&(c, ax)| c as usize == lo && ax == axis).unwrap_or(0)
}

/// The case table, generated once (see the module documentation).
pub(crate) fn case_table() -> &'static [Case; 256] {
    static TABLE: OnceLock<[Case; 256]> = OnceLock::new();
    TABLE.get_or_init(|| std::array::from_fn(build_case))
}

fn build_case(case: usize) -> Case {
    let inside = |c: usize| case >> c & 1 == 1;
    // next[e] = the edge ending the face segment that starts at edge e.
    let mut next = [usize::MAX; 12];
    for axis in 0..3 {
        let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in 0..2 {
            let corner = |ub: usize, uc: usize| (side << axis) | (ub << b) | (uc << c);
            // Counter-clockwise about +axis in the (b, c) plane; reversed on the low side.
            let mut face = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
            if side == 0 {
                face.reverse();
            }
            for k in 0..4 {
                if inside(face[k]) || !inside(face[(k + 1) % 4]) {
                    continue;
                }
                let entry = edge_index(face[k], face[(k + 1) % 4]);
                let mut m = (k + 1) % 4;
                while !inside(face[m]) || inside(face[(m + 1) % 4]) {
                    m = (m + 1) % 4;
                }
                next[entry] = edge_index(face[m], face[(m + 1) % 4]);
            }
        }
    }
    let mut out = Case { triangles: [[0; 3]; 10], len: 0 };
    let mut seen = [false; 12];
    for start in 0..12 {
        if next[start] == usize::MAX || seen[start] {
            continue;
        }
        let mut lp = Vec::with_capacity(12);
        let mut e = start;
        while !seen[e] && e != usize::MAX {
            seen[e] = true;
            lp.push(e as u8);
            e = next[e];
        }
        for i in 1..lp.len().saturating_sub(1) {
            if (out.len as usize) < out.triangles.len() {
                out.triangles[out.len as usize] = [lp[0], lp[i], lp[i + 1]];
                out.len += 1;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_has_no_triangles_for_uniform_cells_and_one_for_a_corner() {
        let t = case_table();
        assert_eq!(t[0].len, 0);
        assert_eq!(t[255].len, 0);
        for c in 0..8 {
            assert_eq!(t[1 << c].len, 1);
            assert_eq!(t[255 ^ (1 << c)].len, 1);
        }
        // Every case's triangles use exactly its crossing edges.
        for (case, entry) in t.iter().enumerate() {
            let mut used = [false; 12];
            for tri in &entry.triangles[..entry.len as usize] {
                for &e in tri {
                    used[e as usize] = true;
                }
            }
            for (e, &(c0, axis)) in EDGES.iter().enumerate() {
                let c1 = c0 as usize | 1 << axis;
                let crossing = (case >> c0 & 1) != (case >> c1 & 1);
                assert_eq!(used[e], crossing, "case {case} edge {e}");
            }
        }
    }
}
