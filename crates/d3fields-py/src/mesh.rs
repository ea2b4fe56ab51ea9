//! `Field.mesh` and `Mesh`: the field's zero level set by marching cubes with
//! per-vertex attributes (binds [`d3fields_core::mesh::Surface`],
//! [`d3fields_core::mesh::VertexAttributes`] and
//! [`d3fields_core::ply::write_mesh`]).

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use d3fields_core::mesh::{Mesh, Surface, SurfaceParams, VertexAttributes, VertexOutputs, VertexPca, VertexPcaParams};
use d3fields_core::pca::{Pca, PcaParams, to_u8};
use d3fields_core::ply::{MeshAttributes, write_mesh};
use d3fields_core::synthetic::label_color;
use d3fields_core::{Bounds, Field};
use pyo3::prelude::*;

use crate::convert::{self, Dim};
use crate::error::{ToPyNamed, ToPyResult, compute, type_error, value_error};
use crate::pca::PyPca;
use crate::projection::ProjectionArg;

/// (2, 3) bounds `[[xmin, ymin, zmin], [xmax, ymax, zmax]]` from an
/// array-like (`ValueError` naming `bounds` for a wrong shape, a non-finite
/// value or min ≥ max).
pub(crate) fn bounds_from(bounds: &Bound<'_, PyAny>) -> PyResult<Bounds> {
    let b = convert::floats(bounds, "bounds", &[Dim::Is(2), Dim::Is(3)])?;
    let b = b.as_slice()?;
    Bounds::new([b[0], b[1], b[2]], [b[3], b[4], b[5]]).to_py()
}

/// `bounds` as a (2, 3) float32 array.
pub(crate) fn bounds_array<'py>(py: Python<'py>, bounds: &Bounds) -> PyResult<Bound<'py, PyAny>> {
    convert::owned(py, [bounds.min_m, bounds.max_m].as_flattened().to_vec(), &[2, 3])
}

/// What `Field.mesh(features=...)` asked for.
pub(crate) enum MeshFeatures {
    /// Every vertex's C channels, or none.
    Wide(bool),
    /// PCA colours, the basis fitted on a vertex subset ([`VertexPca::evaluate`]).
    Pca,
    /// A given projection: a PCA's (with its colours) or a matrix's.
    Projected(ProjectionArg),
}

/// The surface of `field` by [`Surface::extract`] and its vertex attributes
/// (the work of `Field.mesh`), with the GIL released.
pub(crate) fn field_mesh(
    py: Python<'_>,
    field: &Field,
    params: &SurfaceParams,
    outputs: VertexOutputs,
    features: MeshFeatures,
) -> PyResult<PyMesh> {
    type Out = (Surface, VertexAttributes, Option<(Pca, Vec<[u8; 3]>)>, Option<String>);
    let has_features = !matches!(features, MeshFeatures::Wide(false));
    let (surface, attributes, pca, empty_reason) = compute(py, || -> d3fields_core::Result<Out> {
        let surface = Surface::extract(field, params)?;
        let mesh = &surface.mesh;
        let (attributes, pca) = match &features {
            MeshFeatures::Wide(wide) => {
                (VertexAttributes::evaluate(field, mesh, &VertexOutputs { features: *wide, ..outputs })?, None)
            }
            MeshFeatures::Pca => {
                let v = VertexPca::evaluate(field, mesh, &outputs, &VertexPcaParams::default())?;
                (v.attributes, Some((v.pca, v.colors)))
            }
            MeshFeatures::Projected(ProjectionArg::Pca(basis)) => {
                let v = VertexPca::with_basis(field, mesh, &outputs, basis)?;
                (v.attributes, Some((v.pca, v.colors)))
            }
            MeshFeatures::Projected(ProjectionArg::Matrix(p)) => {
                let narrow = field.project(p)?;
                (VertexAttributes::evaluate(&narrow, mesh, &VertexOutputs { features: true, ..outputs })?, None)
            }
        };
        let empty_reason = surface.empty_reason(field);
        Ok((surface, attributes, pca, empty_reason))
    })?
    // Without bounds, the box's margin is `mu + step` (mu checked by Field).
    .to_py_named(&[("iso_m", "iso"), ("matrix", "features"), ("margin_m", "step")])?;
    let Surface { mesh, bounds, nodes_evaluated, blocks } = surface;
    let projected = !matches!(features, MeshFeatures::Wide(_));
    Ok(PyMesh {
        mesh,
        attributes,
        has_features,
        projected,
        pca,
        has_masks: outputs.masks,
        has_color: outputs.color && field.has_color(),
        bounds,
        nodes_evaluated,
        blocks,
        empty_reason,
    })
}

/// Mesh
///
/// A triangle mesh of the field's zero level set (from `Field.mesh`), with
/// per-vertex attributes. V vertices, F triangles; every property returns a
/// new numpy array.
///
/// * `vertices` (V, 3) float32, metres, world frame (on the grid edges,
///   linearly interpolated).
/// * `faces` (F, 3) uint32 vertex indices, counter-clockwise seen from free
///   space.
/// * `normals` (V, 3) float32 unit normals along ∇d (out of objects).
/// * `features` (V, C) float32, `masks` (V, M) float32, `instances` (V,)
///   uint16 (argmax of `masks`, 0 = background), `colors` (V, 3) float32 in
///   [0, 1] — each only if it was asked for (`ValueError` otherwise).
/// * `bounds` (2, 3) float32, the region meshed; `nodes_evaluated`, the
///   nodes at which the field was evaluated; `blocks`, the 8³-node blocks
///   allocated (0 for `dense=True`); `empty_reason`, why the mesh has no
///   triangles (None when it has some).
#[pyclass(frozen, name = "Mesh", module = "d3fields")]
#[derive(Debug)]
pub struct PyMesh {
    mesh: Mesh,
    attributes: VertexAttributes,
    has_features: bool,
    /// Whether `features` are projected (k channels, not the field's C).
    projected: bool,
    /// The PCA and its vertex colours, for `features="pca"` or a `Pca`.
    pca: Option<(Pca, Vec<[u8; 3]>)>,
    has_masks: bool,
    has_color: bool,
    bounds: Bounds,
    nodes_evaluated: usize,
    blocks: usize,
    empty_reason: Option<String>,
}

impl PyMesh {
    fn need(&self, present: bool, what: &str, flag: &str) -> PyResult<()> {
        if present {
            Ok(())
        } else {
            Err(value_error(what, &format!("not computed; call Field.mesh(..., {flag}=True)")))
        }
    }
}

#[pymethods]
impl PyMesh {
    /// Number of vertices V.
    #[getter]
    fn num_vertices(&self) -> usize {
        self.mesh.num_vertices()
    }
    /// Number of triangles F.
    #[getter]
    fn num_faces(&self) -> usize {
        self.mesh.num_triangles()
    }
    /// (2, 3) float32 `[[xmin, ymin, zmin], [xmax, ymax, zmax]]`: the region
    /// meshed (given, or the data's), metres.
    #[getter]
    fn bounds<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        bounds_array(py, &self.bounds)
    }
    /// Nodes at which the field's geometry was evaluated.
    #[getter]
    fn nodes_evaluated(&self) -> usize {
        self.nodes_evaluated
    }
    /// Blocks of 8³ nodes allocated (0 for `dense=True`).
    #[getter]
    fn blocks(&self) -> usize {
        self.blocks
    }
    /// Why the mesh has no triangles, as a sentence; None when it has some.
    #[getter]
    fn empty_reason(&self) -> Option<&str> {
        self.empty_reason.as_deref()
    }
    /// (V, 3) float32 vertex positions, metres, world frame.
    #[getter]
    fn vertices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.mesh.num_vertices();
        convert::owned(py, self.mesh.positions_in_world.as_flattened().to_vec(), &[v, 3])
    }
    /// (F, 3) uint32 vertex indices per triangle.
    #[getter]
    fn faces<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let f = self.mesh.num_triangles();
        convert::owned(py, self.mesh.triangles.as_flattened().to_vec(), &[f, 3])
    }
    /// (V, 3) float32 unit normals, world frame (along ∇d, out of objects).
    #[getter]
    fn normals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.mesh.num_vertices();
        convert::owned(py, self.attributes.normals_in_world.as_flattened().to_vec(), &[v, 3])
    }
    /// (V, C) float32 fused descriptors at the vertices.
    #[getter]
    fn features<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.need(self.has_features, "features", "features")?;
        convert::owned(py, self.attributes.features.clone(), &[self.mesh.num_vertices(), self.attributes.channels])
    }
    /// The `Pca` of `features="pca"` (fitted on a vertex subset, ranges over
    /// every foreground vertex) or the one given as `features`; None otherwise.
    #[getter]
    fn pca(&self) -> Option<PyPca> {
        self.pca.as_ref().map(|(p, _)| PyPca { inner: p.clone() })
    }
    /// (V, 3) uint8 PCA colours (background grey) for `features="pca"` or a
    /// `Pca`; `ValueError` otherwise.
    #[getter]
    fn pca_colors<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let (_, colors) = self.pca.as_ref().ok_or_else(|| {
            value_error("pca_colors", "not computed; call Field.mesh(..., features=\"pca\") or features=a Pca")
        })?;
        convert::owned(py, colors.as_flattened().to_vec(), &[colors.len(), 3])
    }
    /// (V, M) float32 instance probabilities at the vertices.
    #[getter]
    fn masks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.need(self.has_masks, "masks", "masks")?;
        convert::owned(py, self.attributes.masks.clone(), &[self.mesh.num_vertices(), self.attributes.num_instances])
    }
    /// (V,) uint16 most probable instance per vertex (0 = background).
    #[getter]
    fn instances<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.need(self.has_masks, "instances", "masks")?;
        convert::owned(py, self.attributes.instances.clone(), &[self.mesh.num_vertices()])
    }
    /// (V, 3) float32 colour in [0, 1] (needs `color=True` and views with colour).
    #[getter]
    fn colors<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.need(self.has_color, "colors", "color")?;
        convert::owned(py, self.attributes.color.clone(), &[self.mesh.num_vertices(), 3])
    }

    /// open_edges() -> (E, 2) uint32
    ///
    /// Edges used by exactly one triangle (empty for a closed mesh).
    fn open_edges<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let edges = compute(py, || self.mesh.open_edges())?;
        let n = edges.len();
        convert::owned(py, edges.into_iter().flat_map(|(a, b)| [a, b]).collect(), &[n, 2])
    }

    /// save_ply(path, colors=None, pca=None) -> None
    ///
    /// Writes the mesh to `path` as a binary little-endian PLY: vertices
    /// (float `x y z`, float `nx ny nz`, and with colours uchar `red green
    /// blue`), faces (`vertex_indices`, a uchar-counted list of int).
    /// `colors` is None (no colour), "instances" (a fixed colour per
    /// instance; needs masks), "pca" (descriptor PCA colours, background grey;
    /// by `pca` when given, else a `Pca` fitted on the foreground vertices;
    /// needs features and masks), "color" (the field's colour; needs
    /// `color=True`) or a (V, 3) array of RGB bytes. The file is written with
    /// the GIL released; `OSError` if it cannot be created, `ValueError`
    /// for a wrong colour shape or a missing attribute, `TypeError` for a
    /// float colour array or `pca` without `colors="pca"`.
    #[pyo3(signature = (path, colors = None, pca = None))]
    fn save_ply(
        &self,
        py: Python<'_>,
        path: PathBuf,
        colors: Option<&Bound<'_, PyAny>>,
        pca: Option<PyRef<'_, PyPca>>,
    ) -> PyResult<()> {
        let v = self.mesh.num_vertices();
        let wants_pca = colors.is_some_and(|c| c.extract::<String>().is_ok_and(|n| n == "pca"));
        if pca.is_some() && !wants_pca {
            return Err(type_error("pca", "only used with colors=\"pca\""));
        }
        let colors: Option<Vec<[u8; 3]>> = match colors.filter(|c| !c.is_none()) {
            None => None,
            Some(c) => match c.extract::<String>() {
                Ok(name) => Some(match name.as_str() {
                    "instances" => {
                        self.need(self.has_masks, "colors", "masks")?;
                        self.attributes.instances.iter().map(|&l| to_u8(label_color(l))).collect()
                    }
                    "color" => {
                        self.need(self.has_color, "colors", "color")?;
                        self.attributes.color.as_chunks::<3>().0.iter().map(|&c| to_u8(c)).collect()
                    }
                    "pca" => {
                        self.need(self.has_features, "colors", "features")?;
                        self.need(self.has_masks, "colors", "masks")?;
                        let (f, c, inst) =
                            (&self.attributes.features, self.attributes.channels, &self.attributes.instances);
                        let given: Option<&Pca> = pca.as_ref().map(|p| &p.inner);
                        match (given, &self.pca) {
                            (None, Some((_, colors))) => colors.clone(),
                            (Some(p), basis) if self.projected => {
                                // Projected features are U f for their own basis U only.
                                let same = basis
                                    .as_ref()
                                    .is_some_and(|(b, _)| b.components() == p.components() && b.mean() == p.mean());
                                if !same {
                                    return Err(value_error(
                                        "pca",
                                        "the features are projected by another basis; pass that Pca to \
                                         Field.mesh(features=pca)",
                                    ));
                                }
                                compute(py, || p.colors_of_projected(f, Some(inst)))?.to_py()?
                            }
                            (Some(p), _) => compute(py, || p.colors(f, Some(inst)))?.to_py()?,
                            (None, None) if self.projected => {
                                return Err(value_error(
                                    "colors",
                                    "\"pca\" needs the field's descriptors or a PCA; the features are projected by a \
                                     matrix (use Field.mesh(features=\"pca\"))",
                                ));
                            }
                            (None, None) => {
                                let fitted =
                                    compute(py, || Pca::fit_foreground(f, c, inst, &PcaParams::default()))?.to_py()?;
                                compute(py, || fitted.colors(f, Some(inst)))?.to_py()?
                            }
                        }
                    }
                    other => {
                        return Err(value_error(
                            "colors",
                            &format!(
                                "expected None, \"instances\", \"pca\", \"color\" or a (V, 3) uint8 array, got {other:?}"
                            ),
                        ));
                    }
                }),
                Err(_) => Some(convert::bytes(c, "colors", &[Dim::Is(v), Dim::Is(3)])?.as_chunks::<3>().0.to_vec()),
            },
        };
        compute(py, || -> PyResult<()> {
            let attributes =
                MeshAttributes { normals: Some(&self.attributes.normals_in_world), colors: colors.as_deref() };
            let io = |e: std::io::Error| d3fields_core::Error::io(path.display(), e);
            let mut out = BufWriter::new(std::fs::File::create(&path).map_err(io).to_py()?);
            write_mesh(&mut out, &self.mesh.positions_in_world, &self.mesh.triangles, attributes).to_py()?;
            out.flush().map_err(io).to_py()?;
            Ok(())
        })?
    }

    fn __len__(&self) -> usize {
        self.mesh.num_vertices()
    }

    fn __repr__(&self) -> String {
        format!(
            "Mesh(num_vertices={}, num_faces={}, channels={}, num_instances={}, color={}, nodes_evaluated={}, \
             blocks={})",
            self.mesh.num_vertices(),
            self.mesh.num_triangles(),
            self.attributes.channels,
            self.attributes.num_instances,
            self.has_color,
            self.nodes_evaluated,
            self.blocks
        )
    }
}
