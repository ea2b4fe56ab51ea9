//! The propagation network's parameters and layout ([`PropNet`]); its
//! passes are in `forward.rs` and `backward.rs`.

use super::config::NetworkConfig;
use crate::error::Result;
use crate::graph::{EDGE_INPUTS, NODE_INPUTS};
use crate::layers::{Linear, Mlp};
use d3fields_core::SimdLevel;
use rand::{Rng, SeedableRng};

/// The propagation network with its parameters (see the module docs).
#[derive(Clone, Debug)]
pub struct PropNet {
    pub(super) config: NetworkConfig,
    pub(super) params: Vec<f32>,
    pub(super) node_encoder: Mlp,
    pub(super) edge_encoder: Mlp,
    pub(super) relation: Linear,
    pub(super) particle: Linear,
    pub(super) decoder: Mlp,
    /// The instruction set of the kernels (see [`PropNet::with_simd`]).
    pub(super) simd: SimdLevel,
}

impl PropNet {
    /// Makes a network with PyTorch's default initialisation
    /// (`U(−1/√in, 1/√in)` for weights and biases), seeded.
    ///
    /// ```
    /// use d3fields_mppi::{NetworkConfig, PropNet};
    /// let net = PropNet::new(NetworkConfig::default(), 0)?;
    /// assert!(net.num_params() > 20_000);
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn new(config: NetworkConfig, seed: u64) -> Result<Self> {
        let mut net = Self::zeros(config)?;
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        for layer in net.linears().into_iter().cloned().collect::<Vec<_>>() {
            let bound = 1.0 / (layer.in_dim as f32).sqrt();
            for v in &mut net.params[layer.weight..layer.bias + layer.out_dim] {
                *v = rng.random_range(-bound..bound);
            }
        }
        Ok(net)
    }

    /// A network of the given shape with all parameters zero (to be filled,
    /// e.g. by [`crate::checkpoint::from_safetensors`]).
    ///
    /// ```
    /// use d3fields_mppi::{NetworkConfig, PropNet};
    /// let net = PropNet::zeros(NetworkConfig { hidden: 4, ..Default::default() })?;
    /// assert!(net.params().iter().all(|&p| p == 0.0));
    /// assert!(PropNet::zeros(NetworkConfig { mlp_layers: 1, ..Default::default() }).is_err());
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn zeros(config: NetworkConfig) -> Result<Self> {
        config.validate()?;
        let h = config.hidden;
        let mut dims = vec![h; config.mlp_layers + 1];
        let mut offset = 0;
        dims[0] = NODE_INPUTS;
        let node_encoder = Mlp::place("node_encoder", &dims, true, &mut offset);
        dims[0] = EDGE_INPUTS;
        let edge_encoder = Mlp::place("edge_encoder", &dims, true, &mut offset);
        let relation = Linear::place("relation_propagator".into(), 3 * h, h, &mut offset);
        let particle = Linear::place("particle_propagator".into(), 2 * h, h, &mut offset);
        dims[0] = h;
        dims[config.mlp_layers] = 3;
        let decoder = Mlp::place("decoder", &dims, false, &mut offset);
        Ok(Self {
            config,
            params: vec![0.0; offset],
            node_encoder,
            edge_encoder,
            relation,
            particle,
            decoder,
            simd: SimdLevel::detect(),
        })
    }

    /// The network with its kernels at SIMD `level`, or the best level this
    /// CPU supports below it ([`SimdLevel::at_most`]); [`PropNet::new`] and
    /// [`PropNet::zeros`] detect it ([`SimdLevel::detect`]). Every level
    /// gives the same results bit for bit (see [`crate::network`]); forcing
    /// one is for tests and benchmarks.
    ///
    /// ```
    /// use d3fields_mppi::{NetworkConfig, PropNet, SimdLevel};
    /// let net = PropNet::new(NetworkConfig { hidden: 8, ..Default::default() }, 0)?.with_simd(SimdLevel::Scalar);
    /// assert_eq!(net.simd(), SimdLevel::Scalar);
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn with_simd(mut self, level: SimdLevel) -> Self {
        self.simd = SimdLevel::at_most(level);
        self
    }
    /// The instruction set the kernels run at.
    pub fn simd(&self) -> SimdLevel {
        self.simd
    }
    /// Sets [`NetworkConfig::threads`] (e.g. 1 when the planner already runs
    /// chunks of samples in parallel).
    pub fn set_threads(&mut self, threads: usize) {
        self.config.threads = threads;
    }
    /// The configuration.
    pub fn config(&self) -> &NetworkConfig {
        &self.config
    }
    /// All parameters as one flat vector (layout given by [`PropNet::linears`]).
    pub fn params(&self) -> &[f32] {
        &self.params
    }
    /// Mutable access to the parameters.
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }
    /// The number of parameters.
    pub fn num_params(&self) -> usize {
        self.params.len()
    }
    /// Every linear layer, in parameter order.
    pub fn linears(&self) -> Vec<&Linear> {
        let mut v: Vec<&Linear> = self.node_encoder.layers.iter().chain(&self.edge_encoder.layers).collect();
        v.push(&self.relation);
        v.push(&self.particle);
        v.extend(&self.decoder.layers);
        v
    }

    /// The multiply-adds of one forward pass over `nodes` nodes and `edges`
    /// edges (dense products only; gathers, scatters and ReLUs not counted).
    pub fn multiply_adds(&self, nodes: usize, edges: usize) -> u64 {
        let h = self.config.hidden as u64;
        let (n, e, p) = (nodes as u64, edges as u64, self.config.propagation_steps as u64);
        n * (self.node_encoder.multiply_adds() + h * h + p * 3 * h * h + self.decoder.multiply_adds())
            + e * (self.edge_encoder.multiply_adds() + h * h)
    }
}
