//! Saving and loading [`PropNet`] weights as safetensors, loadable from PyTorch.
//!
//! Tensor names follow a PyTorch module with `nn.Sequential` MLPs of
//! `Linear, ReLU, Linear, …` (so linear layers sit at even indices) and
//! `nn.Linear` weights of shape `[out, in]`:
//!
//! | name | shape |
//! |---|---|
//! | `node_encoder.0`, `.2` (and `.4`) `.weight` / `.bias` | `[H, 5]` then `[H, H]` / `[H]` |
//! | `edge_encoder.0`, `.2` (and `.4`) `.weight` / `.bias` | `[H, 8]` then `[H, H]` / `[H]` |
//! | `relation_propagator.weight` / `.bias` | `[H, 3H]` (input `[a_ij; h_recv; h_send]`) / `[H]` |
//! | `particle_propagator.weight` / `.bias` | `[H, 2H]` (input `[c_i; Σ_j r_ij]`) / `[H]` |
//! | `decoder.0.weight` (and `decoder.2` with 3 layers) / `.bias` | `[H, H]` / `[H]` |
//! | last decoder layer, `decoder.2` (`decoder.4` with 3 layers) | `[3, H]` / `[3]` |
//!
//! Metadata holds the configuration: `format = "d3fields-propnet-v2"`,
//! `hidden`, `mlp_layers`, `propagation_steps`, `radius`, `max_neighbors`,
//! `displacement_scale`, `pusher_radius`, `pusher_points`,
//! `max_pusher_neighbors`, `instance_roots` (`true`/`false`), for a
//! paddle `pusher_half_width` (files without it have a round rod), and for
//! the planar rigid output head `head = "planar_rigid"` (files without it
//! have the displacement head, [`OutputHead`]), and for push-frame
//! features `frame = "push"` (files without it use world-frame features,
//! [`GraphFrame`]). Version-1
//! files (without `max_pusher_neighbors` and `instance_roots`) load with the graph rules they were trained
//! with ([`GraphParams::legacy`]). In Python:
//! `safetensors.torch.load_file(path)` gives the state dict.

use crate::error::{Error, Result};
use crate::frame::GraphFrame;
use crate::graph::{GraphParams, PusherShape};
use crate::head::OutputHead;
use crate::network::{NetworkConfig, PropNet};
use crate::push_sequences::{bytes_f32, f32_bytes, serialize_sorted};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use std::collections::HashMap;
use std::path::Path;

const FORMAT: &str = "d3fields-propnet-v2";

/// The largest `hidden` width a checkpoint may declare. A file must also
/// hold the `[H, 3H]` and `[H, 2H]` propagator weights, so `hidden` is
/// checked against the file's size too before anything is allocated.
pub const MAX_HIDDEN: usize = 4096;
/// The most `propagation_steps` a checkpoint may declare (each push step
/// runs this many message-passing rounds).
pub const MAX_PROPAGATION_STEPS: usize = 64;
/// The most `pusher_points` a checkpoint may declare.
pub const MAX_PUSHER_POINTS: usize = 1024;
/// The most `max_neighbors` (and `max_pusher_neighbors`) a checkpoint may declare.
pub const MAX_NEIGHBORS: usize = 1024;
const FORMAT_V1: &str = "d3fields-propnet-v1";

/// Serialises the network's weights and configuration to safetensors bytes.
pub fn to_safetensors(net: &PropNet) -> Result<Vec<u8>> {
    let prm = net.params();
    let mut bufs = Vec::new();
    for l in net.linears() {
        bufs.push((format!("{}.weight", l.name), vec![l.out_dim, l.in_dim], f32_bytes(&prm[l.weight..l.bias])));
        bufs.push((format!("{}.bias", l.name), vec![l.out_dim], f32_bytes(&prm[l.bias..l.bias + l.out_dim])));
    }
    let mut views = Vec::new();
    for (name, shape, data) in &bufs {
        views.push((name.clone(), TensorView::new(Dtype::F32, shape.clone(), data)?));
    }
    let c = net.config();
    let mut meta = HashMap::from([
        ("format".to_string(), FORMAT.to_string()),
        ("hidden".to_string(), c.hidden.to_string()),
        ("mlp_layers".to_string(), c.mlp_layers.to_string()),
        ("propagation_steps".to_string(), c.propagation_steps.to_string()),
        ("radius".to_string(), c.graph.radius.to_string()),
        ("max_neighbors".to_string(), c.graph.max_neighbors.to_string()),
        ("displacement_scale".to_string(), c.graph.displacement_scale.to_string()),
        ("pusher_radius".to_string(), c.graph.pusher.radius.to_string()),
        ("pusher_points".to_string(), c.graph.pusher.points.to_string()),
        ("pusher_half_width".to_string(), c.graph.pusher.half_width.to_string()),
        ("max_pusher_neighbors".to_string(), c.graph.max_pusher_neighbors.to_string()),
        ("instance_roots".to_string(), c.graph.instance_roots.to_string()),
    ]);
    // Written only when not the default, so displacement-head files keep the
    // bytes they had before heads existed.
    if c.head != OutputHead::Displacement {
        meta.insert("head".to_string(), c.head.name().to_string());
    }
    if c.graph.frame != GraphFrame::World {
        meta.insert("frame".to_string(), c.graph.frame.name().to_string());
    }
    serialize_sorted(views, meta)
}

fn meta_value<T: std::str::FromStr>(meta: &HashMap<String, String>, key: &str) -> Result<T> {
    meta.get(key)
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| Error::Safetensors(format!("missing or bad metadata `{key}`")))
}

/// The optional metadata `key` naming a choice (`parse` reads the name):
/// `None` when absent, an error when the name is unknown.
fn named_meta<T>(meta: &HashMap<String, String>, key: &str, parse: fn(&str) -> Option<T>) -> Result<Option<T>> {
    meta.get(key)
        .map(|name| parse(name).ok_or_else(|| Error::Safetensors(format!("unknown `{key}` value `{name}`"))))
        .transpose()
}

/// Rebuilds a network from [`to_safetensors`] bytes.
pub fn from_safetensors(bytes: &[u8]) -> Result<PropNet> {
    let (_, meta) = SafeTensors::read_metadata(bytes)?;
    let meta = meta.metadata().clone().unwrap_or_default();
    let v1 = match meta.get("format").map(String::as_str) {
        Some(FORMAT) => false,
        Some(FORMAT_V1) => true,
        _ => return Err(Error::Safetensors(format!("not a {FORMAT} (or {FORMAT_V1}) file"))),
    };
    let mut graph = GraphParams::legacy(
        meta_value(&meta, "radius")?,
        meta_value(&meta, "max_neighbors")?,
        meta_value(&meta, "displacement_scale")?,
        PusherShape {
            radius: meta_value(&meta, "pusher_radius")?,
            points: meta_value(&meta, "pusher_points")?,
            // Files from before paddles have a round rod.
            half_width: if meta.contains_key("pusher_half_width") {
                meta_value(&meta, "pusher_half_width")?
            } else {
                0.0
            },
        },
    );
    if !v1 {
        graph.max_pusher_neighbors = meta_value(&meta, "max_pusher_neighbors")?;
        graph.instance_roots = meta_value(&meta, "instance_roots")?;
    }
    graph.frame = named_meta(&meta, "frame", GraphFrame::from_name)?.unwrap_or_default();
    let hidden: usize = meta_value(&meta, "hidden")?;
    let propagation_steps: usize = meta_value(&meta, "propagation_steps")?;
    // The propagators alone hold 5 H² f32 weights.
    let hidden_in_file = ((bytes.len() / 20) as f64).sqrt() as usize;
    if hidden > MAX_HIDDEN {
        return Err(Error::Safetensors(format!(
            "metadata `hidden` = {hidden} is too large: the limit is {MAX_HIDDEN}"
        )));
    }
    if hidden > hidden_in_file {
        return Err(Error::Safetensors(format!(
            "metadata `hidden` = {hidden} is too large: the file's {} bytes hold weights for hidden ≤ {hidden_in_file}",
            bytes.len()
        )));
    }
    for (key, value, limit) in [
        ("propagation_steps", propagation_steps, MAX_PROPAGATION_STEPS),
        ("pusher_points", graph.pusher.points, MAX_PUSHER_POINTS),
        ("max_neighbors", graph.max_neighbors, MAX_NEIGHBORS),
        ("max_pusher_neighbors", graph.max_pusher_neighbors, MAX_NEIGHBORS),
    ] {
        if value > limit {
            return Err(Error::Safetensors(format!("metadata `{key}` = {value} is too large: the limit is {limit}")));
        }
    }
    let config = NetworkConfig {
        hidden,
        mlp_layers: meta_value(&meta, "mlp_layers")?,
        propagation_steps,
        graph,
        threads: 0,
        head: named_meta(&meta, "head", OutputHead::from_name)?.unwrap_or_default(),
    };
    let mut net = PropNet::zeros(config)?;
    let st = SafeTensors::deserialize(bytes)?;
    let layers: Vec<_> = net.linears().into_iter().cloned().collect();
    for l in layers {
        for (suffix, shape, start, len) in [
            ("weight", vec![l.out_dim, l.in_dim], l.weight, l.out_dim * l.in_dim),
            ("bias", vec![l.out_dim], l.bias, l.out_dim),
        ] {
            let name = format!("{}.{suffix}", l.name);
            let t = st.tensor(&name)?;
            if t.dtype() != Dtype::F32 || t.shape() != shape.as_slice() {
                return Err(Error::Safetensors(format!(
                    "`{name}` has {:?} {:?}, expected F32 {shape:?}",
                    t.dtype(),
                    t.shape()
                )));
            }
            let values = bytes_f32(t.data());
            if let Some(k) = values.iter().position(|v| !v.is_finite()) {
                return Err(Error::Safetensors(format!(
                    "`{name}` element {k} is {}, weights must be finite",
                    values[k]
                )));
            }
            net.params_mut()[start..start + len].copy_from_slice(&values);
        }
    }
    Ok(net)
}

/// Writes the network to `path` (see [`to_safetensors`]).
pub fn save(net: &PropNet, path: &Path) -> Result<()> {
    std::fs::write(path, to_safetensors(net)?).map_err(|e| Error::Io(format!("{}: {e}", path.display())))
}

/// Reads a network from `path` (see [`from_safetensors`]); errors name the path.
pub fn load(path: &Path) -> Result<PropNet> {
    let bytes = std::fs::read(path).map_err(|e| Error::Io(format!("{}: {e}", path.display())))?;
    from_safetensors(&bytes).map_err(|e| match e {
        Error::Safetensors(m) => Error::Safetensors(format!("{}: {m}", path.display())),
        e => e,
    })
}
