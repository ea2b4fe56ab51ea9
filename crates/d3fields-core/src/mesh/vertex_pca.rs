//! PCA colours at mesh vertices without a C-wide pass over every vertex.
//!
//! Colouring `V` vertices by the PCA of their fused descriptors the direct
//! way fuses `V × C` floats (V = 56 k, C = 1 024 on W1: 230 MB) only to keep
//! 3 numbers of each. [`VertexPca::evaluate`] instead
//!
//! 1. draws a seeded subset of vertices: `min(V, 4 · fit_rows)` candidates
//!    uniformly, their instance probabilities give the foreground
//!    (`argmax p ≠ 0`; every candidate counts when the field has a single
//!    instance channel or none of them is foreground), and the first
//!    `fit_rows` of those get full descriptors — `fit_rows × C` floats;
//! 2. fits the basis `U` (3 × C) and mean `m` on them ([`PcaSolver::FAST`]
//!    by default);
//! 3. evaluates normals, masks, colour and `U f(x)` at every vertex in one
//!    attribute pass over the field [projected](crate::Field::project) by `U`
//!    (exactly `U` times the fused descriptor; see [`crate::projection`]);
//! 4. takes the colour ranges of `U f − U m` over the foreground vertices, as
//!    [`Pca::fit_foreground`] does over its rows, and colours every vertex.
//!
//! The colours differ from a PCA fitted on every vertex only through the
//! subset's effect on `m`, `U` and the solver's error, which the tests bound
//! by the principal angles between the two bases.

use rand::SeedableRng;
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;

use super::attributes::{VertexAttributes, VertexOutputs, argmax};
use super::marching_cubes::Mesh;
use crate::error::Result;
use crate::field::Field;
use crate::pca::{Pca, PcaParams, PcaSolver};
use crate::projection::Projection;

/// Parameters of [`VertexPca::evaluate`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VertexPcaParams {
    /// At most this many vertices get full descriptors for the fit. Default 4 096.
    pub fit_rows: usize,
    /// Seed of the subset and the solver.
    pub seed: u64,
    /// The PCA solver. Default [`PcaSolver::FAST`].
    pub solver: PcaSolver,
}

impl Default for VertexPcaParams {
    fn default() -> Self {
        Self { fit_rows: 4096, seed: 0, solver: PcaSolver::FAST }
    }
}

/// PCA colours and the other attributes of a mesh's vertices.
#[derive(Debug, Clone, PartialEq)]
pub struct VertexPca {
    /// The PCA (basis from the subset, ranges from every foreground vertex).
    pub pca: Pca,
    /// Normals, masks, instances and colour as asked for, and `features` =
    /// `U f(x)` (`V × 3`, `channels` = 3).
    pub attributes: VertexAttributes,
    /// 8-bit PCA colours, background grey where the field has instances.
    pub colors: Vec<[u8; 3]>,
    /// The vertices whose descriptors the basis was fitted on, ascending
    /// (empty for [`VertexPca::with_basis`]).
    pub fit_vertices: Vec<usize>,
}

impl VertexPca {
    /// Fits a PCA on a seeded subset of `mesh`'s vertices and colours them
    /// all (see the module documentation). `outputs.features` is ignored:
    /// the projected descriptors are always computed.
    ///
    /// ```
    /// use d3fields_core::mesh::{Surface, SurfaceParams, VertexOutputs, VertexPca, VertexPcaParams};
    /// use d3fields_core::{Bounds, Field, FieldParams};
    /// use d3fields_core::synthetic::w1_views;
    /// let field = Field::new(w1_views(8, 0).unwrap(), FieldParams::default()).unwrap();
    /// let bounds = Bounds::new([-0.1, -0.1, -0.16], [0.1, 0.1, -0.12]).unwrap();
    /// let params = SurfaceParams { step_m: 0.008, bounds: Some(bounds), ..SurfaceParams::default() };
    /// let surface = Surface::extract(&field, &params).unwrap();
    /// let colored = VertexPca::evaluate(&field, &surface.mesh, &VertexOutputs::default(), &VertexPcaParams::default()).unwrap();
    /// assert_eq!(colored.colors.len(), surface.mesh.num_vertices());
    /// assert_eq!(colored.attributes.channels, 3);
    /// ```
    pub fn evaluate(field: &Field, mesh: &Mesh, outputs: &VertexOutputs, params: &VertexPcaParams) -> Result<Self> {
        let points = &mesh.positions_in_world;
        let fit_vertices = fit_sample(field, points, params)?;
        let subset: Vec<[f32; 3]> = fit_vertices.iter().map(|&i| points[i]).collect();
        let c = field.channels();
        let mut rows = vec![0.0f32; subset.len() * c];
        field.describe_into(&subset, &mut rows, &mut [], &mut [])?;
        let basis =
            Pca::fit_basis(&rows, c, &PcaParams { max_samples: usize::MAX, seed: params.seed, solver: params.solver })?;
        let attributes = projected_attributes(field, mesh, outputs, &basis)?;
        let foreground = (attributes.num_instances > 1).then_some(&attributes.instances[..]);
        let pca = basis.with_ranges_of_projected(&attributes.features, foreground)?;
        let colors = pca.colors_of_projected(&attributes.features, foreground)?;
        Ok(Self { pca, attributes, colors, fit_vertices })
    }

    /// Colours `mesh`'s vertices with a given PCA (its basis and ranges, e.g.
    /// one [loaded](Pca::load) to colour several scenes alike).
    pub fn with_basis(field: &Field, mesh: &Mesh, outputs: &VertexOutputs, pca: &Pca) -> Result<Self> {
        let attributes = projected_attributes(field, mesh, outputs, pca)?;
        let foreground = (attributes.num_instances > 1).then_some(&attributes.instances[..]);
        let colors = pca.colors_of_projected(&attributes.features, foreground)?;
        Ok(Self { pca: pca.clone(), attributes, colors, fit_vertices: Vec::new() })
    }
}

/// The attribute pass over the field projected by `pca`'s basis.
fn projected_attributes(field: &Field, mesh: &Mesh, outputs: &VertexOutputs, pca: &Pca) -> Result<VertexAttributes> {
    let projected = field.project(&Projection::pca(pca))?;
    VertexAttributes::evaluate(&projected, mesh, &VertexOutputs { features: true, ..*outputs })
}

/// The fit subset of `points` (indices, ascending).
fn fit_sample(field: &Field, points: &[[f32; 3]], params: &VertexPcaParams) -> Result<Vec<usize>> {
    let m = field.instances();
    let want = params.fit_rows.max(2);
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let candidates: Vec<usize> =
        sample(&mut rng, points.len(), want.saturating_mul(4).min(points.len())).into_iter().collect();
    let mut picked: Vec<usize> = if m > 1 {
        let cand_points: Vec<[f32; 3]> = candidates.iter().map(|&i| points[i]).collect();
        let mut masks = vec![0.0f32; cand_points.len() * m];
        field.describe_into(&cand_points, &mut [], &mut masks, &mut [])?;
        let fg: Vec<usize> = candidates
            .iter()
            .zip(masks.chunks_exact(m))
            .filter(|(_, p)| argmax(p) != 0)
            .map(|(&i, _)| i)
            .take(want)
            .collect();
        if fg.is_empty() { candidates.into_iter().take(want).collect() } else { fg }
    } else {
        candidates.into_iter().take(want).collect()
    };
    picked.sort_unstable();
    Ok(picked)
}
