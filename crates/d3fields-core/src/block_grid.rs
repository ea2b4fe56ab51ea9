//! A sparse grid: blocks of 8³ nodes of a regular lattice, allocated only
//! around the observed surface (after Open3D's `VoxelBlockGrid` and nvblox).
//!
//! # Which blocks
//! The lattice is that of a [`Grid`] (nodes `min + i·step`, `i < dims`), cut
//! into blocks of [`BLOCK_EDGE`]³ nodes. A node can only have `d < iso` if, in
//! some view, it lies between `iso` in front of and μ_i behind a reading along
//! that pixel's ray (`v_i` needs `d_i > −μ_i`, and `d < 0` needs some `d_i < 0`;
//! see [`crate::field::reference`]). So for every reading `z = depth(u, v)`
//! within the field's depth range, [`BlockGrid::around_readings`] takes the
//! segment of the pixel's ray
//!
//! ```text
//! z ∈ [z − max(iso, 0) − a,  z + b(z) + a],      a = margin_steps · step
//! ```
//!
//! where `b(z)` is how far behind a reading the field still sees it
//! ([`crate::FieldParams::band_behind_m`]: μ, or more with a noise truncation)
//!
//! grows its box by `a` plus the pixel's footprint at the far end (the
//! distance from a pixel's ray to the points that read it: half a pixel
//! diagonal for nearest depth, one and a half for bilinear), and allocates
//! every block that box touches. Bilinear depth mixes the four readings
//! around a point, so there the segment runs from the nearest to the farthest
//! reading of the pixel's 3×3 neighbourhood (the mixed depths across a depth
//! edge), split into pieces of at most a block. Tiles of 8 × 8 readings that
//! span little depth are marked as one frustum piece (see `mark_view`). With `a ≥ √3·step` every corner of every
//! cell that holds a piece of the level set is allocated, so marching cubes
//! over the blocks gives the same mesh as over the dense grid.
//!
//! # Order
//! Blocks are numbered in increasing lattice order, z slowest then y then x
//! (`(bz·bny + by)·bnx + bx`); the nodes of block `b` are `b·512 + l` with
//! `l = (lz·8 + ly)·8 + lx` (x fastest). Per-node arrays use that order.
//!
//! # Memory
//! One bit per block of the bounds' lattice (a 10 m cube at 4 mm: 3.8 MB), a
//! word of rank per 64 blocks, and 12 bytes per allocated block; per-node
//! arrays grow with the allocated blocks, not the volume.

use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

use crate::bounds::Bounds;
use crate::error::{Error, Result};
use crate::field::Field;
use crate::grid::Grid;
use crate::params::DepthInterp;

/// Nodes per block edge.
pub const BLOCK_EDGE: usize = 8;
/// Nodes per block (`BLOCK_EDGE³`).
pub const BLOCK_NODES: usize = BLOCK_EDGE * BLOCK_EDGE * BLOCK_EDGE;
/// The most blocks the bounds' lattice may have (one bit each: 256 MB).
pub const MAX_LATTICE_BLOCKS: u64 = 1 << 31;

/// Parameters of [`BlockGrid::around_readings`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockParams {
    /// Node spacing, metres.
    pub step_m: f32,
    /// The level set to be meshed (the band in front of readings grows by it
    /// when positive), metres of `d`.
    pub iso_m: f32,
    /// The margin `a` around each reading's band, in steps (≥ √3 keeps the
    /// sparse mesh equal to the dense one).
    pub margin_steps: f32,
    /// The most blocks to allocate; more is an error naming what it would need.
    pub max_blocks: usize,
}

impl Default for BlockParams {
    /// 4 mm, iso 0, a margin of 2 steps, at most 2²⁰ blocks (512 M nodes).
    fn default() -> Self {
        Self { step_m: 0.004, iso_m: 0.0, margin_steps: 2.0, max_blocks: (1 << 29) / BLOCK_NODES }
    }
}

/// Blocks of [`BLOCK_EDGE`]³ nodes of a lattice, allocated where they are
/// needed. See the module documentation for the order and the rule.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockGrid {
    lattice: Grid,
    block_dims: [usize; 3],
    /// Allocated blocks, in lattice order.
    blocks: Vec<[u32; 3]>,
    /// Occupancy bit per lattice block.
    bits: Vec<u64>,
    /// Allocated blocks before each word of `bits`.
    rank: Vec<u32>,
}

impl BlockGrid {
    /// The blocks of `lattice` given by their linear block indices (any
    /// order, repeats allowed; out-of-range ones are an error).
    ///
    /// ```
    /// use d3fields_core::{BlockGrid, Grid};
    /// let lattice = Grid::new([0.0; 3], [0.2; 3], 0.01).unwrap(); // 20³ nodes = 3³ blocks
    /// let blocks = BlockGrid::from_blocks(lattice, &[13, 0, 13]).unwrap();
    /// assert_eq!(blocks.num_blocks(), 2);
    /// assert_eq!(blocks.block(1), [1, 1, 1]);
    /// assert_eq!(blocks.find([1, 1, 1]), Some(1));
    /// ```
    pub fn from_blocks(lattice: Grid, linear: &[u64]) -> Result<Self> {
        let (block_dims, total) = block_dims(&lattice)?;
        let bits: Vec<AtomicU64> = (0..total.div_ceil(64)).map(|_| AtomicU64::new(0)).collect();
        for &k in linear {
            if k >= total {
                return Err(Error::InvalidValue {
                    location: String::new(),
                    argument: "blocks",
                    reason: format!("block {k} is outside the lattice's {total} blocks"),
                });
            }
            bits[(k / 64) as usize].fetch_or(1 << (k % 64), Ordering::Relaxed);
        }
        Self::from_bits(lattice, block_dims, bits, usize::MAX)
    }

    /// The blocks of `bounds` at `params.step_m` around the readings of the
    /// field's views (see the module documentation), with the field's μ,
    /// depth range and depth lookup.
    ///
    /// ```
    /// use d3fields_core::{BlockGrid, BlockParams, Bounds, BoundsParams, Field, FieldParams};
    /// use d3fields_core::synthetic::w1_views;
    /// let field = Field::new(w1_views(4, 0).unwrap(), FieldParams::default()).unwrap();
    /// let bounds = Bounds::from_views(field.views(), &BoundsParams::default()).unwrap();
    /// let blocks = BlockGrid::around_readings(&field, &bounds, &BlockParams::default()).unwrap();
    /// let dense = bounds.grid(0.004).unwrap().len();
    /// assert!(blocks.len() < dense / 2, "{} of {dense}", blocks.len());
    /// ```
    pub fn around_readings(field: &Field, bounds: &Bounds, params: &BlockParams) -> Result<Self> {
        let lattice = bounds.lattice(params.step_m)?;
        if !(params.margin_steps.is_finite() && params.margin_steps >= 0.0) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "margin_steps",
                reason: format!("must be finite and ≥ 0, got {}", params.margin_steps),
            });
        }
        crate::mesh::marching_cubes::check_iso(params.iso_m)?;
        let (block_dims, total) = block_dims(&lattice)?;
        let bits: Vec<AtomicU64> = (0..total.div_ceil(64)).map(|_| AtomicU64::new(0)).collect();
        let fp = field.params();
        let band = Band {
            front_m: f64::from(params.iso_m.max(0.0)),
            field: *fp,
            margin_m: f64::from(params.margin_steps) * f64::from(params.step_m),
            footprint_px: match fp.depth_interp {
                DepthInterp::Nearest => std::f64::consts::FRAC_1_SQRT_2,
                DepthInterp::Bilinear => 1.5 * std::f64::consts::SQRT_2,
            },
        };
        for view in field.views() {
            mark_view(view, fp, &band, &lattice, block_dims, &bits);
        }
        Self::from_bits(lattice, block_dims, bits, params.max_blocks)
    }

    fn from_bits(lattice: Grid, block_dims: [usize; 3], bits: Vec<AtomicU64>, max_blocks: usize) -> Result<Self> {
        let bits: Vec<u64> = bits.into_iter().map(AtomicU64::into_inner).collect();
        let count: u64 = bits.iter().map(|w| u64::from(w.count_ones())).sum();
        if count > max_blocks as u64 || count > u64::from(u32::MAX / BLOCK_NODES as u32) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "max_blocks",
                reason: format!(
                    "the surface needs {count} blocks of {BLOCK_EDGE}³ nodes at {} m ({} M nodes), more than the \
                     budget of {max_blocks}; use a coarser step, a depth cap (max_depth_m), smaller bounds, or a \
                     larger budget",
                    lattice.step,
                    count * BLOCK_NODES as u64 / 1_000_000
                ),
            });
        }
        let mut rank = Vec::with_capacity(bits.len());
        let mut blocks = Vec::with_capacity(count as usize);
        let [bnx, bny, _] = block_dims;
        let mut acc = 0u32;
        for (w, &word) in bits.iter().enumerate() {
            rank.push(acc);
            acc += word.count_ones();
            let mut rest = word;
            while rest != 0 {
                let k = w * 64 + rest.trailing_zeros() as usize;
                rest &= rest - 1;
                blocks.push([(k % bnx) as u32, ((k / bnx) % bny) as u32, (k / (bnx * bny)) as u32]);
            }
        }
        Ok(Self { lattice, block_dims, blocks, bits, rank })
    }

    /// The lattice the blocks cut (its `dims` bound the nodes that exist).
    pub fn lattice(&self) -> &Grid {
        &self.lattice
    }
    /// Node spacing, metres.
    pub fn step(&self) -> f32 {
        self.lattice.step
    }
    /// Blocks per axis of the lattice.
    pub fn block_dims(&self) -> [usize; 3] {
        self.block_dims
    }
    /// Number of allocated blocks.
    pub fn num_blocks(&self) -> usize {
        self.blocks.len()
    }
    /// Number of nodes of the allocated blocks (`num_blocks · 512`), those
    /// past the lattice's end included.
    pub fn len(&self) -> usize {
        self.blocks.len() * BLOCK_NODES
    }
    /// Whether no block is allocated.
    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }
    /// Block coordinates `[bx, by, bz]` of allocated block `b`.
    pub fn block(&self, b: usize) -> [u32; 3] {
        self.blocks[b]
    }
    /// All allocated blocks, in order.
    pub fn blocks(&self) -> &[[u32; 3]] {
        &self.blocks
    }

    /// The index of the allocated block at block coordinates `c`, if any.
    #[inline]
    pub fn find(&self, c: [u32; 3]) -> Option<usize> {
        let [bnx, bny, bnz] = self.block_dims;
        let [x, y, z] = c.map(|v| v as usize);
        if x >= bnx || y >= bny || z >= bnz {
            return None;
        }
        let k = (z * bny + y) * bnx + x;
        let (w, bit) = (k / 64, k % 64);
        let word = self.bits[w];
        (word >> bit & 1 == 1).then(|| self.rank[w] as usize + (word & ((1u64 << bit) - 1)).count_ones() as usize)
    }

    /// Lattice index `[ix, iy, iz]` of node `l` of block `b`.
    #[inline]
    pub fn node_index(&self, b: usize, l: usize) -> [usize; 3] {
        let c = self.blocks[b];
        let local = [l % BLOCK_EDGE, (l / BLOCK_EDGE) % BLOCK_EDGE, l / (BLOCK_EDGE * BLOCK_EDGE)];
        std::array::from_fn(|a| c[a] as usize * BLOCK_EDGE + local[a])
    }

    /// Whether node `[ix, iy, iz]` is inside the lattice (`i < dims`).
    #[inline]
    pub fn in_lattice(&self, index: [usize; 3]) -> bool {
        (0..3).all(|a| index[a] < self.lattice.dims[a])
    }

    /// Position of node `l` of block `b`, world frame, metres (the same f32
    /// value as [`Grid::node`] of the lattice).
    #[inline]
    pub fn node(&self, b: usize, l: usize) -> [f32; 3] {
        let [ix, iy, iz] = self.node_index(b, l);
        self.lattice.node(ix, iy, iz)
    }

    /// The nodes of blocks `first..first + out.len() / 512` into `out`.
    pub fn points_into(&self, first: usize, out: &mut [[f32; 3]]) {
        for (k, chunk) in out.chunks_mut(BLOCK_NODES).enumerate() {
            let b = first + k;
            for (l, p) in chunk.iter_mut().enumerate() {
                *p = self.node(b, l);
            }
        }
    }

    /// All nodes of the allocated blocks, in order.
    pub fn points(&self) -> Vec<[f32; 3]> {
        let mut out = vec![[0.0; 3]; self.len()];
        self.points_into(0, &mut out);
        out
    }
}

/// Blocks per axis and in all, within [`MAX_LATTICE_BLOCKS`].
fn block_dims(lattice: &Grid) -> Result<([usize; 3], u64)> {
    let dims = lattice.dims.map(|n| n.div_ceil(BLOCK_EDGE));
    let total = dims.iter().map(|&n| n as u64).product::<u64>();
    if total > MAX_LATTICE_BLOCKS {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "step",
            reason: format!(
                "the bounds at {} m span {} × {} × {} = {total} blocks, more than {MAX_LATTICE_BLOCKS}; use a \
                 coarser step, a depth cap or smaller bounds",
                lattice.step, dims[0], dims[1], dims[2]
            ),
        });
    }
    Ok((dims, total))
}

/// The band around each reading, in metres (see the module documentation).
struct Band {
    front_m: f64,
    /// The field's parameters, for the band behind a reading
    /// ([`crate::FieldParams::band_behind_m`]).
    field: crate::params::FieldParams,
    margin_m: f64,
    footprint_px: f64,
}

/// Pixels per side of the tiles the readings are marked by.
const TILE: usize = 8;
/// Tiles whose readings span at most this many blocks in depth are marked as one frustum.
const TILE_DEPTH_BLOCKS: f64 = 1.0;

/// Marks the blocks around every reading of `view`.
///
/// The image is taken in tiles of 8 × 8 pixels. Where a tile's readings (and,
/// for bilinear depth, its one-pixel border's) span at most one block in
/// depth, the union of their bands lies in the frustum of the tile's corner
/// rays between the nearest band start and the farthest band end, a convex
/// solid whose box is that of its 8 corners: one box for 64 readings. Other
/// tiles (depth edges, grazing surfaces) are marked reading by reading.
fn mark_view(
    view: &crate::view::View,
    params: &crate::params::FieldParams,
    band: &Band,
    lattice: &Grid,
    block_dims: [usize; 3],
    bits: &[AtomicU64],
) {
    let cam = view.camera();
    let k = *cam.intrinsics();
    // The camera's z-depth is linear in the point, so over the lattice's box it
    // ranges between the box corners' depths: bands outside that range touch no block.
    let size = lattice.dims.map(|n| n as f64 * f64::from(lattice.step));
    let (mut z_box_lo, mut z_box_hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for corner in 0..8 {
        let p = nalgebra::Point3::from(std::array::from_fn(|a| {
            f64::from(lattice.min[a]) + if corner >> a & 1 == 1 { size[a] } else { 0.0 }
        }));
        let z = cam.to_camera(p).z;
        z_box_lo = z_box_lo.min(z);
        z_box_hi = z_box_hi.max(z);
    }
    let marker = Marker {
        r_t: cam.rotation().transpose(),
        center: cam.center_in_world().coords,
        min: lattice.min.map(f64::from),
        block_m: f64::from(lattice.step) * BLOCK_EDGE as f64,
        n: block_dims,
        bits,
    };
    let f_min = k.fx.min(k.fy);
    let depth = view.depth_m();
    let (w, h) = (k.width, k.height);
    let bilinear = params.depth_interp == DepthInterp::Bilinear;
    let ray =
        |col: usize, row: usize| nalgebra::Vector3::new((col as f64 - k.cx) / k.fx, (row as f64 - k.cy) / k.fy, 1.0);
    // Readings whose own band cannot reach the box (an inside node is between
    // `front` in front of and μ behind its reading, and lies in the box) are left
    // out. Bilinear depth mixes a kept reading with its neighbours, so there a
    // neighbour outside [near, far] counts as at the bound: the mixed depths
    // reach that far into the box.
    let far_m = z_box_hi + band.front_m + band.margin_m + band.footprint_px * 2.0 * z_box_hi / f_min + 1e-3;
    // b(z) grows with z, so a reading nearer than `z_box_lo − b(z_box_lo)`
    // reaches no node of the box.
    let near_m = z_box_lo - band.field.band_behind_m(z_box_lo) - 2.0 * band.margin_m - 1e-3;
    let kept = |z: f32| params.is_reading(z) && (near_m..=far_m).contains(&f64::from(z));
    // The nearest and farthest depth among pixels `cols × rows` (clipped to the
    // image), if one of them is a kept reading.
    let range = |cols: std::ops::Range<usize>, rows: std::ops::Range<usize>| -> Option<(f64, f64)> {
        let (mut lo, mut hi, mut any) = (f64::INFINITY, f64::NEG_INFINITY, false);
        for r in rows {
            for &z in &depth[r * w + cols.start..r * w + cols.end] {
                let keep = kept(z);
                if keep || (bilinear && params.is_reading(z)) {
                    let z = f64::from(z).clamp(near_m, far_m);
                    lo = lo.min(z);
                    hi = hi.max(z);
                }
                any |= keep;
            }
        }
        any.then_some((lo, hi))
    };
    let border = usize::from(bilinear);
    // The band of depths [z_lo, z_hi] along the rays `corners`.
    let mark_band = |corners: &[nalgebra::Vector3<f64>], z_lo: f64, z_hi: f64, last: &mut [[usize; 3]; 2]| {
        // Nodes deeper than the box's far corner do not exist: the band need not reach past it.
        let back_m = band.field.band_behind_m(z_hi).min((z_box_hi - z_hi).max(0.0) + band.margin_m);
        let z1 = z_hi + back_m + band.margin_m;
        let grow = band.margin_m + band.footprint_px * z1 / f_min;
        // Clipped to the box's depths, widened by the growth (a rotation keeps lengths).
        let z0 = (z_lo - band.front_m - band.margin_m).max(z_box_lo - grow).max(1e-4);
        let z1 = z1.min(z_box_hi + grow);
        if z0 <= z1 {
            marker.frustum(corners, z0, z1, grow, last);
        }
    };
    let tiles_x = w.div_ceil(TILE);
    (0..h.div_ceil(TILE)).into_par_iter().for_each(|ty| {
        let mut last = [[usize::MAX; 3]; 2];
        let rows = ty * TILE..((ty + 1) * TILE).min(h);
        for tx in 0..tiles_x {
            let cols = tx * TILE..((tx + 1) * TILE).min(w);
            let Some((lo, hi)) = range(
                cols.start.saturating_sub(border)..(cols.end + border).min(w),
                rows.start.saturating_sub(border)..(rows.end + border).min(h),
            ) else {
                continue; // no reading in the tile
            };
            if hi - lo <= TILE_DEPTH_BLOCKS * marker.block_m {
                let (c0, c1, r0, r1) = (cols.start, cols.end - 1, rows.start, rows.end - 1);
                let corners = [ray(c0, r0), ray(c1, r0), ray(c0, r1), ray(c1, r1)];
                mark_band(&corners, lo, hi, &mut last);
                continue;
            }
            for row in rows.clone() {
                for col in cols.clone() {
                    if !params.is_reading(depth[row * w + col]) {
                        continue;
                    }
                    // Bilinear depth mixes the 2×2 readings around a point: a pixel's band
                    // spans its 3×3 neighbours' readings (the mixed depths of a depth edge).
                    let Some((lo, hi)) = range(
                        col.saturating_sub(border)..(col + 1 + border).min(w),
                        row.saturating_sub(border)..(row + 1 + border).min(h),
                    ) else {
                        continue;
                    };
                    mark_band(&[ray(col, row)], lo, hi, &mut last);
                }
            }
        }
    });
}

/// Sets the occupancy bits of the blocks a frustum piece touches.
struct Marker<'a> {
    /// Camera→world rotation.
    r_t: nalgebra::Matrix3<f64>,
    /// Camera centre, world frame.
    center: nalgebra::Vector3<f64>,
    /// Lattice origin.
    min: [f64; 3],
    block_m: f64,
    n: [usize; 3],
    bits: &'a [AtomicU64],
}

impl Marker<'_> {
    /// Marks the blocks touched by the points `ray·z` (`ray` among `corners`,
    /// camera frame, z = 1), `z ∈ [z0, z1]`, grown by `grow` metres; long
    /// pieces are split into slabs of at most a block along the rays so their
    /// boxes stay tight. `last` skips a box equal to the previous one.
    fn frustum(&self, corners: &[nalgebra::Vector3<f64>], z0: f64, z1: f64, grow: f64, last: &mut [[usize; 3]; 2]) {
        let mut dirs = [nalgebra::Vector3::zeros(); 4];
        let dirs = &mut dirs[..corners.len().min(4)];
        for (d, r) in dirs.iter_mut().zip(corners) {
            *d = self.r_t * r;
        }
        let longest = dirs.iter().map(|d| d.norm()).fold(0.0, f64::max);
        let pieces = ((z1 - z0) * longest / self.block_m).ceil().clamp(1.0, 1e6) as usize;
        for piece in 0..pieces {
            let za = z0 + (z1 - z0) * piece as f64 / pieces as f64;
            let zb = z0 + (z1 - z0) * (piece + 1) as f64 / pieces as f64;
            let (mut lo_m, mut hi_m) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for d in dirs.iter() {
                for z in [za, zb] {
                    let p = self.center + d * z;
                    for a in 0..3 {
                        lo_m[a] = lo_m[a].min(p[a]);
                        hi_m[a] = hi_m[a].max(p[a]);
                    }
                }
            }
            let mut lo = [0usize; 3];
            let mut hi = [0usize; 3];
            let mut outside = false;
            for a in 0..3 {
                let l = floor((lo_m[a] - grow - self.min[a]) / self.block_m);
                let u = floor((hi_m[a] + grow - self.min[a]) / self.block_m);
                if u < 0.0 || l >= self.n[a] as f64 {
                    outside = true;
                    break;
                }
                lo[a] = l.max(0.0) as usize;
                hi[a] = (u as usize).min(self.n[a] - 1);
            }
            if outside || [lo, hi] == *last {
                continue;
            }
            *last = [lo, hi];
            mark_box(lo, hi, self.n, self.bits);
        }
    }
}

/// `x.floor()` without the libm call baseline x86-64 makes of it (no SSE4.1
/// `roundsd`); exact for |x| < 2⁶³.
#[inline]
fn floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x { t - 1.0 } else { t }
}

/// Sets the bits of the blocks `lo..=hi`.
fn mark_box(lo: [usize; 3], hi: [usize; 3], n: [usize; 3], bits: &[AtomicU64]) {
    for bz in lo[2]..=hi[2] {
        for by in lo[1]..=hi[1] {
            for bx in lo[0]..=hi[0] {
                let k = (bz * n[1] + by) * n[0] + bx;
                let (word, bit) = (&bits[k / 64], 1u64 << (k % 64));
                // Most blocks are already marked by a neighbouring pixel: read before writing.
                if word.load(Ordering::Relaxed) & bit == 0 {
                    word.fetch_or(bit, Ordering::Relaxed);
                }
            }
        }
    }
}
