//! Meshes of the field's zero level set and their per-vertex attributes.

pub mod attributes;
pub mod block_marching_cubes;
pub mod marching_cubes;
pub mod surface;
pub mod vertex_clustering;
pub mod vertex_pca;

pub use attributes::{NormalMethod, VertexAttributes, VertexOutputs};
pub use block_marching_cubes::BlockMarchingCubes;
pub use marching_cubes::{MarchingCubes, Mesh, MeshParams};
pub use surface::{Evaluation, Surface, SurfaceParams};
pub use vertex_clustering::{ClusteredMesh, cluster_vertices, decimate_to};
pub use vertex_pca::{VertexPca, VertexPcaParams};
