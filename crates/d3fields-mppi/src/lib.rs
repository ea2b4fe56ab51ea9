//! MPPI (model predictive path integral) planning and a learned message-passing
//! dynamics model over object keypoints.
//!
//! - [`mppi`]: the planner [`Mppi`], generic over [`BatchDynamics`] and
//!   [`BatchCost`] ([`dynamics`]), with exploration noise from [`noise`];
//!   [`goal_cost`] makes the paper's goal cost a [`BatchCost`].
//! - [`graph`], [`frame`], [`layers`], [`network`], [`head`]: the
//!   propagation network [`PropNet`] over keypoint graphs, batched across
//!   many graphs; [`rigid`] projects
//!   predictions onto rigid motions; [`push`] rolls pushes out with it as
//!   [`PushDynamics`] for the planner.
//! - [`push_sequences`], [`mod@train`], [`weight_average`], [`checkpoint`]:
//!   push data sets, training with backpropagation through time, and
//!   safetensors weights; [`adam`] is the core crate's optimiser, which the
//!   tracker uses too.
#![warn(missing_docs)]
// Negated comparisons (`!(x > 0.0)`) are deliberate: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Index loops over several arrays at once (`a[i]`, `b[i * n + k]`) follow
// the equations in the docs more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod checkpoint;
pub mod dynamics;
pub mod error;
pub mod frame;
pub mod goal_cost;
pub mod graph;
pub mod head;
mod kernels;
pub mod layers;
pub mod mppi;
pub mod network;
pub mod noise;
pub mod push;
pub mod push_sequences;
pub mod rigid;
pub mod train;
pub mod weight_average;

pub use adam::{Adam, AdamParams};
pub use d3fields_core::SimdLevel;
pub use d3fields_core::adam;
pub use dynamics::{BatchCost, BatchDynamics, FnCost, FnDynamics, NoTerminal, PlannerRng};
pub use error::{Error, Result};
pub use frame::GraphFrame;
pub use goal_cost::GoalBatchCost;
pub use graph::{
    EDGE_INPUTS, GraphBatch, GraphBuilder, GraphInput, GraphParams, NODE_INPUTS, PUSHER_INSTANCE, PusherShape,
};
pub use head::{OutputHead, TURN_ARM_M};
pub use layers::{Linear, Mlp};
pub use mppi::{Bounds, MAX_HORIZON, MAX_ITERATIONS, MAX_SAMPLES, Mppi, MppiParams};
pub use network::{Activations, NetworkConfig, PropNet, Record};
pub use noise::{Covariance, NoiseSampler, NoiseScratch, NoiseShape, standard_normals};
pub use push::{PushAction, PushDynamics, PushWorkspace, RigidProjection, RolloutParams};
pub use push_sequences::{PushSequences, Sequence, Window};
pub use rigid::{project_rigid, rigid_fit};
pub use train::{
    PointLoss, Progress, RolloutWorkspace, TrainParams, TrainReport, evaluate, no_motion_loss, rollout_loss, train,
};
pub use weight_average::WeightAverage;
