//! Mesh decimation by vertex clustering (Rossignac & Borrel 1993; Open3D's
//! `simplify_vertex_clustering`), for viewers that cannot take a room-sized
//! mesh.
//!
//! Space is cut into cubes of side `c` anchored at the mesh's lowest corner
//! `m`; vertex `x` falls in cell `⌊(x − m) / c⌋`. Every cell's vertices
//! become one vertex at their mean position with their mean (rounded) colour;
//! each triangle is re-indexed to the cells of its corners, and dropped if two
//! corners share a cell. Duplicates (the same three cells in the same cyclic
//! order) are kept once, so the orientation of the surviving triangles is
//! the original one. Cells that no surviving triangle uses are dropped.
//!
//! Vertices move by less than one cell diagonal `√3 c`, and a surface of area
//! `A` keeps about `2A / c²` triangles (an axis-aligned plane; up to `√3`
//! times more when tilted), which [`decimate_to`] uses to choose `c`.
//!
//! Cost: one parallel sort of `V` (cell, vertex) keys and one pass over the
//! triangles; deterministic (no hashing, no thread-order dependence).

use rayon::prelude::*;

use super::marching_cubes::Mesh;
use crate::error::{Error, Result};

/// A decimated mesh and its vertex colours.
#[derive(Debug, Clone, PartialEq)]
pub struct ClusteredMesh {
    /// The decimated mesh.
    pub mesh: Mesh,
    /// One colour per vertex of `mesh` (the mean of its cell's vertices).
    pub colors: Vec<[u8; 3]>,
    /// The cell side `c`, metres.
    pub cell_m: f32,
}

/// Bits of one axis's cell index in the sort key (three of them in a `u64`).
const AXIS_BITS: u32 = 21;

/// `mesh` clustered on cells of side `cell_m` (see the module documentation),
/// `colors` (one per vertex) averaged per cell.
///
/// ```
/// use d3fields_core::mesh::{Mesh, cluster_vertices};
/// // Two triangles of a 1 cm square; 1 m cells merge all four corners.
/// let mesh = Mesh {
///     positions_in_world: vec![[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.01, 0.01, 0.0], [0.0, 0.01, 0.0]],
///     triangles: vec![[0, 1, 2], [0, 2, 3]],
/// };
/// let c = cluster_vertices(&mesh, &[[0, 0, 0]; 4], 1.0).unwrap();
/// assert_eq!(c.mesh.num_triangles(), 0);
/// let c = cluster_vertices(&mesh, &[[10, 20, 30]; 4], 0.001).unwrap();
/// assert_eq!(c.mesh, mesh);
/// ```
pub fn cluster_vertices(mesh: &Mesh, colors: &[[u8; 3]], cell_m: f32) -> Result<ClusteredMesh> {
    let points = &mesh.positions_in_world;
    let n = points.len();
    crate::error::check_colors(colors, n)?;
    if !(cell_m.is_finite() && cell_m > 0.0) {
        return Err(invalid("cell_m", format!("must be positive and finite, got {cell_m}")));
    }
    if let Some(k) = points.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
        return Err(invalid("positions_in_world", format!("vertex {k} = {:?} is not finite", points[k])));
    }
    if let Some(k) = mesh.triangles.iter().position(|t| t.iter().any(|&i| i as usize >= n)) {
        return Err(invalid("triangles", format!("triangle {k} = {:?} indexes past {n} vertices", mesh.triangles[k])));
    }
    let lo = points.par_iter().copied().reduce(|| [f32::INFINITY; 3], |a, b| std::array::from_fn(|i| a[i].min(b[i])));
    let inv = 1.0 / f64::from(cell_m);
    let cell = |p: &[f32; 3]| -> [u64; 3] {
        std::array::from_fn(|a| ((f64::from(p[a]) - f64::from(lo[a])) * inv).floor().max(0.0) as u64)
    };
    let limit = 1u64 << AXIS_BITS;
    let mut keys: Vec<(u64, u32)> = points
        .par_iter()
        .enumerate()
        .map(|(k, p)| match cell(p) {
            [i, j, l] if i < limit && j < limit && l < limit => {
                Ok((i | j << AXIS_BITS | l << (2 * AXIS_BITS), k as u32))
            }
            _ => Err(invalid(
                "cell_m",
                format!("{cell_m} m cells over the mesh's extent (to {p:?}) need more than {limit} cells per axis"),
            )),
        })
        .collect::<Result<_>>()?;
    keys.par_sort_unstable();

    // Cells in key order; every vertex's cell.
    let mut cell_of = vec![0u32; n];
    let mut sums: Vec<([f64; 3], [u32; 3], u32)> = Vec::new();
    let mut first_vertex: Vec<u32> = Vec::new();
    let mut last = None;
    for &(key, k) in &keys {
        if last != Some(key) {
            sums.push(([0.0; 3], [0; 3], 0));
            first_vertex.push(k);
            last = Some(key);
        }
        let id = sums.len() - 1;
        cell_of[k as usize] = id as u32;
        let (p, c, count) = &mut sums[id];
        for a in 0..3 {
            p[a] += f64::from(points[k as usize][a]);
            c[a] += u32::from(colors[k as usize][a]);
        }
        *count += 1;
    }
    drop(keys);

    // Surviving triangles, rotated to start at their smallest cell (which keeps
    // their orientation), sorted and deduplicated.
    let mut triangles: Vec<[u32; 3]> = mesh
        .triangles
        .par_iter()
        .filter_map(|t| {
            let [a, b, c] = t.map(|i| cell_of[i as usize]);
            if a == b || b == c || a == c {
                return None;
            }
            Some(if a < b && a < c {
                [a, b, c]
            } else if b < c {
                [b, c, a]
            } else {
                [c, a, b]
            })
        })
        .collect();
    triangles.par_sort_unstable();
    triangles.dedup();

    // Keep the cells that a triangle uses, in the order of their first vertex
    // (so a mesh whose cells hold one vertex each comes back unchanged).
    let mut used = vec![false; sums.len()];
    for &i in triangles.iter().flatten() {
        used[i as usize] = true;
    }
    let mut order: Vec<u32> = (0..sums.len() as u32).filter(|&i| used[i as usize]).collect();
    order.par_sort_unstable_by_key(|&i| first_vertex[i as usize]);
    let mut new_index = vec![u32::MAX; sums.len()];
    let mut positions_in_world = Vec::with_capacity(order.len());
    let mut out_colors = Vec::with_capacity(order.len());
    for (slot, &i) in order.iter().enumerate() {
        new_index[i as usize] = slot as u32;
        let (p, c, count) = &sums[i as usize];
        let w = f64::from(*count);
        positions_in_world.push(p.map(|v| (v / w) as f32));
        out_colors.push(c.map(|v| (f64::from(v) / w).round() as u8));
    }
    for t in &mut triangles {
        *t = t.map(|i| new_index[i as usize]);
    }
    // Rotated to start at their smallest new index, in index order.
    for t in &mut triangles {
        let r = (0..3).min_by_key(|&k| t[k]).unwrap_or(0);
        *t = [t[r], t[(r + 1) % 3], t[(r + 2) % 3]];
    }
    triangles.par_sort_unstable();
    Ok(ClusteredMesh { mesh: Mesh { positions_in_world, triangles }, colors: out_colors, cell_m })
}

/// `mesh` clustered on the smallest cells (growing by 25 % a try) that leave
/// at most `max_triangles` triangles, or `None` if it has no more than that
/// already. The first try takes `c = √(2A / max_triangles)` for the mesh's
/// area `A` (see the module documentation).
///
/// ```
/// use d3fields_core::mesh::{Mesh, decimate_to};
/// let mesh = Mesh { positions_in_world: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], triangles: vec![[0, 1, 2]] };
/// assert!(decimate_to(&mesh, &[[0, 0, 0]; 3], 1).unwrap().is_none());
/// ```
pub fn decimate_to(mesh: &Mesh, colors: &[[u8; 3]], max_triangles: usize) -> Result<Option<ClusteredMesh>> {
    if mesh.num_triangles() <= max_triangles {
        return Ok(None);
    }
    if max_triangles == 0 {
        return Err(invalid("max_triangles", "must be at least 1".into()));
    }
    let area: f64 = mesh
        .triangles
        .par_iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions_in_world.get(i as usize).copied().unwrap_or([0.0; 3]));
            let u: [f64; 3] = std::array::from_fn(|k| f64::from(b[k] - a[k]));
            let v: [f64; 3] = std::array::from_fn(|k| f64::from(c[k] - a[k]));
            let x = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
            0.5 * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
        })
        .sum();
    let mut cell_m = ((2.0 * area / max_triangles as f64).sqrt() as f32).max(f32::MIN_POSITIVE);
    loop {
        let c = cluster_vertices(mesh, colors, cell_m)?;
        if c.mesh.num_triangles() <= max_triangles {
            return Ok(Some(c));
        }
        cell_m *= 1.25;
    }
}

fn invalid(argument: &'static str, reason: String) -> Error {
    Error::InvalidValue { location: String::new(), argument, reason }
}
