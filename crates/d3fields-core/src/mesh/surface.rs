//! The field's surface in one call: bounds (given or from the data), the
//! nodes to evaluate (all of a dense [`Grid`](crate::Grid), or the blocks around the
//! readings), the geometry pass and marching cubes.

use crate::block_grid::{BlockGrid, BlockParams};
use crate::bounds::{Bounds, BoundsParams};
use crate::error::Result;
use crate::field::Field;

use super::block_marching_cubes::BlockMarchingCubes;
use super::marching_cubes::{MarchingCubes, Mesh, MeshParams};

/// Which nodes [`Surface::extract`] evaluates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Evaluation {
    /// Blocks of 8³ nodes around the readings ([`BlockGrid::around_readings`]):
    /// cost and memory grow with the observed surface. The default.
    #[default]
    Sparse,
    /// Every node of the bounds' [`crate::Grid`]: cost grows with the volume.
    Dense,
}

/// Parameters of [`Surface::extract`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceParams {
    /// Node spacing, metres.
    pub step_m: f32,
    /// The level set, metres of `d` (0: the observed surface).
    pub iso_m: f32,
    /// The region meshed; `None`: the box of the readings within the field's
    /// depth range, grown by μ + one step ([`Bounds::from_views`]).
    pub bounds: Option<Bounds>,
    /// Dense or sparse evaluation.
    pub evaluation: Evaluation,
    /// The margin around each reading's band in steps (sparse only).
    pub margin_steps: f32,
    /// The most blocks the sparse path allocates.
    pub max_blocks: usize,
}

impl Default for SurfaceParams {
    /// 4 mm, iso 0, the data's bounds, sparse, [`BlockParams`]' margin and budget.
    fn default() -> Self {
        let b = BlockParams::default();
        Self {
            step_m: b.step_m,
            iso_m: 0.0,
            bounds: None,
            evaluation: Evaluation::Sparse,
            margin_steps: b.margin_steps,
            max_blocks: b.max_blocks,
        }
    }
}

/// A mesh of the field's level set and what it took.
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    /// The mesh, world frame.
    pub mesh: Mesh,
    /// The bounds meshed.
    pub bounds: Bounds,
    /// Nodes at which the geometry pass ran.
    pub nodes_evaluated: usize,
    /// Blocks allocated (0 for dense evaluation).
    pub blocks: usize,
}

impl Surface {
    /// The level set `d = iso` of `field` (see [`SurfaceParams`]).
    ///
    /// ```
    /// use d3fields_core::{Field, FieldParams};
    /// use d3fields_core::mesh::{Surface, SurfaceParams};
    /// use d3fields_core::synthetic::w1_views;
    /// let field = Field::new(w1_views(4, 0).unwrap(), FieldParams::default()).unwrap();
    /// let s = Surface::extract(&field, &SurfaceParams { step_m: 0.008, ..Default::default() }).unwrap();
    /// assert!(s.mesh.num_triangles() > 1000 && s.blocks > 0);
    /// ```
    pub fn extract(field: &Field, params: &SurfaceParams) -> Result<Self> {
        let bounds = match params.bounds {
            Some(b) => b,
            None => {
                let fp = field.params();
                // The band behind the deepest reading: μ for a fixed truncation;
                // with a noise truncation, capped at the deepest reading (past
                // ~166 m a noise band is unbounded).
                let behind_m = match fp.noise_truncation {
                    None => fp.mu,
                    Some(_) => {
                        let deepest_m = field
                            .views()
                            .iter()
                            .flat_map(|v| v.depth_m().iter().copied())
                            .filter(|&z| fp.is_reading(z))
                            .fold(0.0f32, f32::max);
                        fp.band_behind_m(f64::from(deepest_m)).min(f64::from(deepest_m).max(fp.mu))
                    }
                };
                let margin_m = behind_m + f64::from(params.step_m.max(0.0));
                Bounds::from_views(
                    field.views(),
                    &BoundsParams { min_depth_m: fp.min_depth_m, max_depth_m: fp.max_depth_m, margin_m },
                )?
            }
        };
        let mesh_params = MeshParams { iso_m: params.iso_m };
        match params.evaluation {
            Evaluation::Dense => {
                let grid = bounds.grid(params.step_m)?;
                let g = field.geometry(&grid.points())?;
                let mesh = MarchingCubes::new().extract(&grid, &g.d, &g.valid, &mesh_params)?;
                Ok(Self { mesh, bounds, nodes_evaluated: grid.len(), blocks: 0 })
            }
            Evaluation::Sparse => {
                let block_params = BlockParams {
                    step_m: params.step_m,
                    iso_m: params.iso_m,
                    margin_steps: params.margin_steps,
                    max_blocks: params.max_blocks,
                };
                let blocks = BlockGrid::around_readings(field, &bounds, &block_params)?;
                let g = field.geometry_on_blocks(&blocks)?;
                let mesh = BlockMarchingCubes::new().extract(&blocks, &g.d, &g.valid, &mesh_params)?;
                Ok(Self { mesh, bounds, nodes_evaluated: blocks.len(), blocks: blocks.num_blocks() })
            }
        }
    }

    /// Why the mesh is empty, as a sentence, or `None` if it is not.
    pub fn empty_reason(&self, field: &Field) -> Option<String> {
        if self.mesh.num_triangles() > 0 {
            return None;
        }
        let b = &self.bounds;
        let p = field.params();
        Some(if self.nodes_evaluated == 0 {
            format!(
                "no readings within the depth range [{}, {}] m fall inside the bounds [{:?}, {:?}]",
                p.min_depth_m, p.max_depth_m, b.min_m, b.max_m
            )
        } else {
            format!(
                "the field has no surface inside the bounds [{:?}, {:?}] ({} nodes evaluated): are the bounds, \
                 the extrinsics (world→camera) and the depth scale right?",
                b.min_m, b.max_m, self.nodes_evaluated
            )
        })
    }
}
