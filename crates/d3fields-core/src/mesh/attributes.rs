//! The field evaluated at mesh vertices: normals, descriptors, instance
//! probabilities and colour.
//!
//! Normals are the normalised gradient of the signed distance,
//! `n = ∇d / |∇d|` (d grows into free space, so `n` points out of objects),
//! by one of two [`NormalMethod`]s:
//!
//! * [`NormalMethod::CentralDifference`] (the default, h = 6 mm: wide enough
//!   to average over the steps of nearest-pixel depth):
//!   `∂d/∂x_a ≈ (d(x + h e_a) − d(x − h e_a)) / 2h`, six geometry evaluations
//!   per vertex. With nearest-pixel depth lookup (the default, as in the
//!   reference) this is the only way the slope of the depth image enters.
//! * [`NormalMethod::Analytic`]: [`Field::backward`] with `∂L/∂d = 1`. Its
//!   depth reading is piecewise constant under nearest lookup, so there
//!   `∇d_i = −ẑ_i` (minus each visible view's optical axis) and the result is
//!   a mean viewing direction rather than a surface normal; it is exact only
//!   for the field's own equations.
//!
//! Where the gradient vanishes (e.g. every view truncated at ±μ) the
//! area-weighted face normal of the mesh is used instead.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::field::{Cotangents, Field};
use crate::mesh::marching_cubes::Mesh;

/// How vertex normals are computed (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NormalMethod {
    /// Central differences of d with half-width `h_m` metres.
    CentralDifference {
        /// Half-width h, metres.
        h_m: f32,
    },
    /// The analytic gradient from [`Field::backward`].
    Analytic,
}

impl Default for NormalMethod {
    fn default() -> Self {
        Self::CentralDifference { h_m: 0.006 }
    }
}

/// Which attributes [`VertexAttributes::evaluate`] computes besides normals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VertexOutputs {
    /// How normals are computed.
    pub normals: NormalMethod,
    /// Descriptors (V × C). Default on.
    pub features: bool,
    /// Instance probabilities (V × M) and the argmax instance. Default on.
    pub masks: bool,
    /// Colour (V × 3). Default on when the field has colour.
    pub color: bool,
}

impl Default for VertexOutputs {
    fn default() -> Self {
        Self { normals: NormalMethod::default(), features: true, masks: true, color: true }
    }
}

/// Per-vertex attributes of a mesh, row-major. Buffers are reused by
/// [`VertexAttributes::evaluate_into`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VertexAttributes {
    /// Unit normals, world frame (along ∇d, out of objects).
    pub normals_in_world: Vec<[f32; 3]>,
    /// `V × C` descriptors (empty if not asked for).
    pub features: Vec<f32>,
    /// Descriptor channels C (0 if not asked for).
    pub channels: usize,
    /// `V × M` instance probabilities (empty if not asked for).
    pub masks: Vec<f32>,
    /// Instance channels M (0 if not asked for).
    pub num_instances: usize,
    /// The most probable instance per vertex, `argmax_m p_m` (0 = background;
    /// empty if masks were not asked for).
    pub instances: Vec<u16>,
    /// `V × 3` colour (empty if not asked for or the field has none).
    pub color: Vec<f32>,
    grad_d: Vec<f32>,
}

impl VertexAttributes {
    /// The attributes of `mesh`'s vertices in `field`. Colour is computed
    /// only if asked for and the field has colour.
    ///
    /// ```
    /// use d3fields_core::mesh::{Mesh, VertexAttributes, VertexOutputs};
    /// use d3fields_core::{Camera, DescriptorMap, Field, FieldParams, InstanceMasks, Intrinsics, View};
    /// use nalgebra::Matrix4;
    /// let k = Intrinsics::new(4.0, 4.0, 1.5, 1.5, 4, 4).unwrap();
    /// let view = View::new(Camera::new(k, Matrix4::identity()).unwrap(), vec![1.0; 16],
    ///     DescriptorMap::new(1, 1, 2, vec![0.5, -0.5]).unwrap(), InstanceMasks::labels(vec![1; 16], 2).unwrap()).unwrap();
    /// let field = Field::new(vec![view], FieldParams::default()).unwrap();
    /// let mesh = Mesh { positions_in_world: vec![[0.0, 0.0, 1.0]], triangles: vec![] };
    /// let a = VertexAttributes::evaluate(&field, &mesh, &VertexOutputs::default()).unwrap();
    /// // The wall at z = 1 faces the camera at the origin: the normal is −z.
    /// assert!((a.normals_in_world[0][2] + 1.0).abs() < 1e-4);
    /// assert_eq!(a.instances, vec![1]);
    /// ```
    pub fn evaluate(field: &Field, mesh: &Mesh, outputs: &VertexOutputs) -> Result<Self> {
        let mut out = Self::default();
        out.evaluate_into(field, mesh, outputs)?;
        Ok(out)
    }

    /// [`VertexAttributes::evaluate`] into `self`, reusing its buffers.
    pub fn evaluate_into(&mut self, field: &Field, mesh: &Mesh, outputs: &VertexOutputs) -> Result<()> {
        let points = &mesh.positions_in_world;
        let n = points.len();
        self.grad_d.clear();
        self.grad_d.resize(n, 1.0);
        self.normals_in_world.resize(n, [0.0; 3]);
        match outputs.normals {
            NormalMethod::Analytic => field.backward_into(
                points,
                Cotangents { grad_d: &self.grad_d, ..Cotangents::default() },
                &mut self.normals_in_world,
            )?,
            NormalMethod::CentralDifference { h_m } => {
                if !(h_m.is_finite() && h_m > 0.0) {
                    return Err(Error::InvalidValue {
                        location: String::new(),
                        argument: "h_m",
                        reason: format!("must be positive and finite, got {h_m}"),
                    });
                }
                central_difference_gradients(field, points, h_m, &mut self.normals_in_world)?;
            }
        }
        // Normalise; a vanishing gradient is left zero here and takes the face normal.
        let vanished = self
            .normals_in_world
            .par_iter_mut()
            .with_min_len(VERTICES_PER_TASK)
            .map(|g| {
                let l = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
                let ok = l > 1e-6 && l.is_finite();
                *g = if ok { g.map(|c| c / l) } else { [0.0; 3] };
                !ok
            })
            .reduce(|| false, |a, b| a || b);
        if vanished {
            let faces = mesh.face_normals_at_vertices();
            for (g, f) in self.normals_in_world.iter_mut().zip(faces) {
                if *g == [0.0; 3] {
                    *g = f;
                }
            }
        }
        self.channels = if outputs.features { field.channels() } else { 0 };
        self.num_instances = if outputs.masks { field.instances() } else { 0 };
        let with_color = outputs.color && field.has_color();
        self.features.resize(n * self.channels, 0.0);
        self.masks.resize(n * self.num_instances, 0.0);
        self.color.resize(if with_color { n * 3 } else { 0 }, 0.0);
        if n > 0 && (self.channels > 0 || self.num_instances > 0 || with_color) {
            field.describe_into(points, &mut self.features, &mut self.masks, &mut self.color)?;
        }
        self.instances.clear();
        if self.num_instances > 0 {
            let m = self.num_instances;
            self.instances.extend(self.masks.chunks_exact(m).map(|p| argmax(p) as u16));
        }
        Ok(())
    }
}

/// Vertices per task of the central-difference pass (and the normalisation):
/// the six probes per vertex live only in the task's own buffers (6 144 probes,
/// under the geometry pass's serial chunk), never as a `6 V` array — 600 MB
/// of probes for an 8.4 M vertex room mesh before.
const VERTICES_PER_TASK: usize = 1024;

/// `∇d` at every point by central differences of half-width `h_m` (zero where
/// a probe is invalid), into `out`, in parallel tasks of [`VERTICES_PER_TASK`].
///
/// `∂d/∂x_a ≈ (d(x + h e_a) − d(x − h e_a)) / 2h`.
fn central_difference_gradients(field: &Field, points: &[[f32; 3]], h_m: f32, out: &mut [[f32; 3]]) -> Result<()> {
    out.par_chunks_mut(VERTICES_PER_TASK).zip(points.par_chunks(VERTICES_PER_TASK)).try_for_each_init(
        || (Vec::new(), Vec::new(), Vec::new()),
        |(probes, probe_d, probe_valid): &mut (Vec<[f32; 3]>, Vec<f32>, Vec<bool>), (grads, pts)| {
            probes.clear();
            for p in pts {
                for a in 0..3 {
                    for s in [h_m, -h_m] {
                        let mut q = *p;
                        q[a] += s;
                        probes.push(q);
                    }
                }
            }
            probe_d.resize(probes.len(), 0.0);
            probe_valid.resize(probes.len(), false);
            field.geometry_into(probes, probe_d, probe_valid)?;
            for ((g, d), v) in grads.iter_mut().zip(probe_d.chunks_exact(6)).zip(probe_valid.chunks_exact(6)) {
                // An invalid probe has no distance: the whole gradient is then
                // unknown (zero), and the face normal takes over.
                *g = if v.iter().all(|&b| b) {
                    std::array::from_fn(|a| (d[2 * a] - d[2 * a + 1]) / (2.0 * h_m))
                } else {
                    [0.0; 3]
                };
            }
            Ok(())
        },
    )
}

/// The index of the largest value (the first of equals; 0 for an empty slice).
pub(crate) fn argmax(p: &[f32]) -> usize {
    let mut best = 0;
    for (j, &v) in p.iter().enumerate() {
        if v > p[best] {
            best = j;
        }
    }
    best
}
