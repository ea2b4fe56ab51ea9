//! Meshes of the field's zero level set and their per-vertex attributes.

pub mod attributes;
pub mod marching_cubes;

pub use attributes::{NormalMethod, VertexAttributes, VertexOutputs};
pub use marching_cubes::{MarchingCubes, Mesh, MeshParams};
