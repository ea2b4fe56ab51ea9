//! Regular grids of query points.

use crate::error::{Error, Result};

/// The most nodes [`Grid::new`] accepts (2²⁸ ≈ 268 M: about 8 GB once the
/// points, the field and the marching-cubes workspace are allocated).
/// Larger volumes go through the sparse [`crate::BlockGrid`].
pub const MAX_DENSE_NODES: usize = 1 << 28;

/// An axis-aligned regular grid: `dims[a]` nodes along axis `a` at
/// `min[a] + i·step`, covering `[min, max)` like `numpy.arange` (the reference
/// implementation's convention). Flattened with x fastest:
/// `index = (iz·ny + iy)·nx + ix`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// First node, metres.
    pub min: [f32; 3],
    /// Node spacing, metres.
    pub step: f32,
    /// Nodes per axis `[nx, ny, nz]`.
    pub dims: [usize; 3],
}

impl Grid {
    /// The grid covering `[min, max)` at `step`; an error if it would have
    /// more than [`MAX_DENSE_NODES`] nodes.
    ///
    /// ```
    /// use d3fields_core::Grid;
    /// // The reference implementation's default workload: 200 × 175 × 55 nodes.
    /// let g = Grid::new([-0.4, -0.4, -0.2], [0.4, 0.3, 0.02], 0.004).unwrap();
    /// assert_eq!(g.dims, [200, 175, 55]);
    /// ```
    pub fn new(min: [f32; 3], max: [f32; 3], step: f32) -> Result<Self> {
        let grid = Self::lattice(min, max, step)?;
        if grid.dims.iter().map(|&n| n as u128).product::<u128>() > MAX_DENSE_NODES as u128 {
            let [nx, ny, nz] = grid.dims;
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "step",
                reason: format!(
                    "a dense grid of [{}, {}, {}]–[{}, {}, {}] m at {step} m would need {nx} × {ny} × {nz} = {} nodes, \
                     more than {MAX_DENSE_NODES}; use a coarser step, smaller bounds, or the sparse BlockGrid",
                    min[0],
                    min[1],
                    min[2],
                    max[0],
                    max[1],
                    max[2],
                    nx as u128 * ny as u128 * nz as u128
                ),
            });
        }
        Ok(grid)
    }

    /// The grid covering `[min, max)` at `step` without the total node cap of
    /// [`Grid::new`] (each axis is still capped at 10⁵ nodes): the lattice a
    /// [`crate::BlockGrid`] allocates blocks in, never materialised whole.
    pub fn lattice(min: [f32; 3], max: [f32; 3], step: f32) -> Result<Self> {
        if !(step.is_finite() && step > 0.0) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "step",
                reason: format!("must be positive and finite, got {step}"),
            });
        }
        let mut dims = [0usize; 3];
        for a in 0..3 {
            if !(min[a].is_finite() && max[a].is_finite() && max[a] > min[a]) {
                return Err(Error::InvalidValue {
                    location: String::new(),
                    argument: "bounds",
                    reason: format!("axis {a}: need finite min < max, got [{}, {})", min[a], max[a]),
                });
            }
            // Nodes strictly below max, with a little slack for rounding.
            let n = (((max[a] - min[a]) as f64 / step as f64) - 1e-4).ceil();
            if n > 1e5 {
                return Err(Error::InvalidValue {
                    location: String::new(),
                    argument: "step",
                    reason: format!("axis {a} would have {n} nodes (at most 100000)"),
                });
            }
            dims[a] = (n as usize).max(1);
        }
        Ok(Self { min, step, dims })
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    /// Whether the grid has no nodes (never, once built).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Node `(ix, iy, iz)` in the world frame.
    pub fn node(&self, ix: usize, iy: usize, iz: usize) -> [f32; 3] {
        [self.min[0] + ix as f32 * self.step, self.min[1] + iy as f32 * self.step, self.min[2] + iz as f32 * self.step]
    }

    /// All nodes, x fastest.
    pub fn points(&self) -> Vec<[f32; 3]> {
        let [nx, ny, nz] = self.dims;
        let mut out = Vec::with_capacity(self.len());
        for iz in 0..nz {
            for iy in 0..ny {
                for ix in 0..nx {
                    out.push(self.node(ix, iy, iz));
                }
            }
        }
        out
    }
}
