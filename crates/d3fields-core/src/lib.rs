//! # d3fields-core
//!
//! The D³Fields descriptor field (Wang et al., CoRL 2024): cameras, views, and
//! the fused field `F(x) → (d, f, p)` — a truncated signed distance, a
//! descriptor and instance probabilities — evaluated at arbitrary 3D points
//! from several calibrated RGB-D views, with analytic gradients.
//!
//! Conventions: metres, seconds, radians; depth is f32 z-depth along the
//! optical axis (0 or non-finite = no reading); cameras are pinhole in the
//! OpenCV optical frame with 4×4 world→camera extrinsics; pixel centres are at
//! integer coordinates; images are row-major `H × W (× C)`. The signed
//! distance is positive in free space in front of the observed surface.
//!
//! The field equations live in [`field::reference`], a plain f64
//! implementation written for reading and testing; [`Field`] evaluates the
//! same equations in f32 with SIMD and threads.

pub mod adam;
pub mod assignment;
pub mod association;
pub mod block_grid;
pub mod bounds;
pub mod camera;
pub mod correspondence;
#[cfg(all(feature = "png", feature = "npy"))]
pub mod dataset;
pub mod depth_smoothing;
pub mod descriptor_provider;
pub mod error;
pub mod export;
pub mod field;
pub mod goal_cost;
pub mod goal_region;
pub mod grid;
pub mod interrupt;
pub mod keypoints;
pub mod limits;
#[cfg(any(feature = "mcap", feature = "ros2"))]
pub mod mcap_check;
pub mod mesh;
#[cfg(feature = "npy")]
pub mod npy;
pub mod params;
pub mod pca;
pub mod pixel_format;
pub mod ply;
pub mod projection;
#[cfg(feature = "mcap")]
pub mod record;
pub mod room;
#[cfg(feature = "ros2")]
pub mod ros2;
pub mod simd;
pub mod so3;
pub mod subspace;
pub mod synthetic;
pub mod tracking;
pub mod view;

pub use block_grid::{BlockGrid, BlockParams};
pub use bounds::{Bounds, BoundsParams};
pub use camera::{Camera, Intrinsics};
pub use error::{Error, Result};
pub use field::{Cotangents, Field, Geometry, QueryOutputs, Samples};
pub use grid::Grid;
pub use params::{DepthInterp, FieldParams, NoiseTruncation};
pub use simd::SimdLevel;
pub use view::{DescriptorMap, DescriptorStorage, InstanceMasks, View};
