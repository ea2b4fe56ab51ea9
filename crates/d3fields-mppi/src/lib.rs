//! MPPI (model predictive path integral) planning and a learned message-passing
//! dynamics model over object keypoints.
//!
//! - [`mppi`]: the planner [`Mppi`], generic over [`BatchDynamics`] and
//!   [`BatchCost`] ([`dynamics`]), with exploration noise from [`noise`].
//! - [`graph`], [`layers`], [`network`]: the propagation network [`PropNet`]
//!   over keypoint graphs, batched across many graphs.
#![warn(missing_docs)]

pub mod dynamics;
pub mod error;
pub mod graph;
pub mod layers;
pub mod mppi;
pub mod network;
pub mod noise;

pub use dynamics::{BatchCost, BatchDynamics, FnCost, FnDynamics, NoTerminal, PlannerRng};
pub use error::{Error, Result};
pub use graph::{EDGE_INPUTS, GraphBatch, GraphBuilder, GraphParams, NODE_INPUTS, PUSHER_INSTANCE, PusherShape, Scene};
pub use layers::{Linear, Mlp};
pub use mppi::{Bounds, Mppi, MppiParams};
pub use network::{Activations, NetworkConfig, PropNet, Record};
pub use noise::{Covariance, NoiseSampler, NoiseScratch, NoiseShape, standard_normals};
