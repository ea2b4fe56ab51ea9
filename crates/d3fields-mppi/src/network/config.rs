//! The network's shape ([`NetworkConfig`]) and how many threads it runs on.

use crate::error::{Error, Result};
use crate::graph::GraphParams;
use crate::head::OutputHead;
use faer::Par;

/// The network's shape and its graph's parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct NetworkConfig {
    /// Hidden width `H`, default 64.
    pub hidden: usize,
    /// Layers of each encoder and of the decoder (2 or 3), default 2.
    pub mlp_layers: usize,
    /// Propagation rounds `P`, default 3.
    pub propagation_steps: usize,
    /// How graphs are built and features scaled.
    pub graph: GraphParams,
    /// Threads for the dense products and edge kernels: 0 = rayon's pool, 1 = sequential.
    pub threads: usize,
    /// How decoded outputs become displacements, default
    /// [`OutputHead::Displacement`].
    pub head: OutputHead,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        Self {
            hidden: 64,
            mlp_layers: 2,
            propagation_steps: 3,
            graph: GraphParams::default(),
            threads: 0,
            head: OutputHead::Displacement,
        }
    }
}

impl NetworkConfig {
    /// Checks the values are in range.
    pub fn validate(&self) -> Result<()> {
        self.graph.validate()?;
        let bad = |name, reason: &str| Err(Error::InvalidParameter { name, reason: reason.into() });
        if self.hidden == 0 {
            return bad("hidden", "must be at least 1");
        }
        if !(2..=3).contains(&self.mlp_layers) {
            return bad("mlp_layers", "must be 2 or 3");
        }
        if self.propagation_steps == 0 {
            return bad("propagation_steps", "must be at least 1");
        }
        if self.head == OutputHead::PlanarRigid && !self.graph.instance_roots {
            return bad("head", "the planar rigid head needs instance roots (graph.instance_roots)");
        }
        Ok(())
    }
    /// The parallelism of the dense products and edge kernels.
    pub(super) fn par(&self) -> Par {
        match self.threads {
            1 => Par::Seq,
            0 => Par::rayon(rayon::current_num_threads()),
            n => Par::rayon(n),
        }
    }
}
