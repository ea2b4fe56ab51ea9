//! The trained push dynamics shipped with the crate, and the network a
//! [`DynamicsChoice`] stands for in each task.

use d3fields_mppi::{PropNet, checkpoint};

use super::params::DynamicsChoice;
use crate::error::{Error, Result};

/// The trained push dynamics shipped with the crate
/// (`crates/d3fields-mppi/assets/push_dynamics.safetensors`, made by
/// `cargo run --release --example train_dynamics`).
pub const SHIPPED_MODEL: &[u8] = include_bytes!("../../crates/d3fields-mppi/assets/push_dynamics.safetensors");

/// The shipped model, loaded.
pub fn shipped_model() -> Result<PropNet> {
    Ok(checkpoint::from_safetensors(SHIPPED_MODEL)?)
}

/// The trained debris dynamics shipped with the crate
/// (`crates/d3fields-mppi/assets/debris_dynamics.safetensors`, made by
/// `cargo run --release --example train_dynamics -- --debris`).
pub const SHIPPED_DEBRIS_MODEL: &[u8] = include_bytes!("../../crates/d3fields-mppi/assets/debris_dynamics.safetensors");

/// The shipped debris model, loaded.
pub fn shipped_debris_model() -> Result<PropNet> {
    Ok(checkpoint::from_safetensors(SHIPPED_DEBRIS_MODEL)?)
}

/// The network the object tasks plan with: the shipped model, the given
/// one, or `None` for the simulator oracle.
pub(super) fn object_network(dynamics: &DynamicsChoice) -> Result<Option<PropNet>> {
    Ok(match dynamics {
        DynamicsChoice::Learned => Some(shipped_model()?),
        DynamicsChoice::Network(net) => Some((**net).clone()),
        DynamicsChoice::Simulator => None,
    })
}

/// The network the debris task plans with: the shipped debris model or the
/// given one; the oracle is refused.
pub(super) fn debris_network(dynamics: &DynamicsChoice) -> Result<PropNet> {
    match dynamics {
        DynamicsChoice::Learned => shipped_debris_model(),
        DynamicsChoice::Network(net) => Ok((**net).clone()),
        DynamicsChoice::Simulator => Err(Error::InvalidArgument {
            argument: "dynamics",
            reason: "the simulator oracle does not copy debris scenes (one rollout of a 300-piece push takes 1–8 s); use the learned model".into(),
        }),
    }
}
