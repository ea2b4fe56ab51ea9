//! Which scene object goes to which goal instance: the minimum-cost
//! assignment (the Hungarian algorithm).
//!
//! Given an `R × C` cost matrix `c_rc ≥ 0` (`+∞` = forbidden, e.g. another
//! category), find the injective map σ from rows to columns (or columns to
//! rows when `R > C`) that minimises
//!
//! ```text
//! Σ_r c_{r σ(r)}
//! ```
//!
//! over the `min(R, C)` matched pairs. Rows left without a column (more
//! rows than columns) and pairs that could only be matched through a
//! forbidden cost are reported as unassigned: the assignment is partial, and
//! says so. Solved by Kuhn–Munkres (`pathfinding::kuhn_munkres`, `O(n³)`) on
//! costs quantised to integers at 10⁻⁹ of the largest finite cost, so ties
//! below that resolution go to the lower index.

use pathfinding::kuhn_munkres::kuhn_munkres_min;
use pathfinding::matrix::Matrix;

use crate::error::{Error, Result};

/// The largest side of a cost matrix [`assign`] takes.
pub const MAX_ASSIGNMENT_SIDE: usize = 1024;

/// A (possibly partial) assignment of rows to columns.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// For every row, its column (`None`: unassigned).
    pub row_to_column: Vec<Option<usize>>,
    /// The summed cost of the assigned pairs.
    pub total_cost: f64,
}

impl Assignment {
    /// The number of assigned rows.
    pub fn assigned(&self) -> usize {
        self.row_to_column.iter().flatten().count()
    }
}

/// The minimum-cost assignment of the `rows × columns` row-major `costs`
/// (see the module documentation).
///
/// Errors: a size that does not match `costs`, a side above
/// [`MAX_ASSIGNMENT_SIDE`], or a cost that is NaN, negative or `−∞`.
///
/// ```
/// use d3fields_core::assignment::assign;
/// // Two shoes, two goal slots: crossing over costs more.
/// let a = assign(&[1.0, 5.0, 4.0, 2.0], 2, 2).unwrap();
/// assert_eq!(a.row_to_column, vec![Some(0), Some(1)]);
/// assert_eq!(a.total_cost, 3.0);
/// // One slot is forbidden to row 0 (another category).
/// let b = assign(&[f64::INFINITY, 1.0, 1.0, 9.0], 2, 2).unwrap();
/// assert_eq!(b.row_to_column, vec![Some(1), Some(0)]);
/// ```
pub fn assign(costs: &[f64], rows: usize, columns: usize) -> Result<Assignment> {
    if rows.checked_mul(columns) != Some(costs.len()) {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "costs",
            reason: format!("expected {rows} × {columns} values, got {}", costs.len()),
        });
    }
    if rows > MAX_ASSIGNMENT_SIDE || columns > MAX_ASSIGNMENT_SIDE {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "costs",
            reason: format!("{rows} × {columns} is larger than {MAX_ASSIGNMENT_SIDE} × {MAX_ASSIGNMENT_SIDE}"),
        });
    }
    if let Some(c) = costs.iter().find(|c| c.is_nan() || **c < 0.0) {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "costs",
            reason: format!("{c} is not a cost (≥ 0, or +inf for forbidden)"),
        });
    }
    if rows == 0 || columns == 0 {
        return Ok(Assignment { row_to_column: vec![None; rows], total_cost: 0.0 });
    }
    // Quantise: finite costs to [0, 10⁹]; a forbidden pair costs more than
    // every finite assignment together.
    let largest = costs.iter().copied().filter(|c| c.is_finite()).fold(0.0f64, f64::max);
    let scale = if largest > 0.0 { 1e9 / largest } else { 1.0 };
    let forbidden = 1_000_000_000i64 * (rows.min(columns) as i64 + 1);
    let quantised = |c: f64| if c.is_finite() { (c * scale).round() as i64 } else { forbidden };
    let transposed = rows > columns;
    let (n, m) = if transposed { (columns, rows) } else { (rows, columns) };
    let weights: Vec<i64> = (0..n * m)
        .map(|k| {
            let (i, j) = (k / m, k % m);
            let (r, c) = if transposed { (j, i) } else { (i, j) };
            quantised(costs[r * columns + c])
        })
        .collect();
    let matrix = Matrix::from_vec(n, m, weights).map_err(|e| Error::InvalidValue {
        location: String::new(),
        argument: "costs",
        reason: e.to_string(),
    })?;
    let (_, matched) = kuhn_munkres_min(&matrix);
    let mut row_to_column = vec![None; rows];
    for (i, &j) in matched.iter().enumerate() {
        let (r, c) = if transposed { (j, i) } else { (i, j) };
        if costs[r * columns + c].is_finite() {
            row_to_column[r] = Some(c);
        }
    }
    let total_cost = row_to_column.iter().enumerate().filter_map(|(r, c)| c.map(|c| costs[r * columns + c])).sum();
    Ok(Assignment { row_to_column, total_cost })
}
