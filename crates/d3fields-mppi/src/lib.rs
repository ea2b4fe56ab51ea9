//! MPPI (model predictive path integral) planning and a learned message-passing
//! dynamics model over object keypoints.
//!
//! - [`mppi`]: the planner [`Mppi`], generic over [`BatchDynamics`] and
//!   [`BatchCost`] ([`dynamics`]), with exploration noise from [`noise`].
#![warn(missing_docs)]

pub mod dynamics;
pub mod error;
pub mod mppi;
pub mod noise;

pub use dynamics::{BatchCost, BatchDynamics, FnCost, FnDynamics, NoTerminal, PlannerRng};
pub use error::{Error, Result};
pub use mppi::{Bounds, Mppi, MppiParams};
pub use noise::{Covariance, NoiseSampler, NoiseShape};
