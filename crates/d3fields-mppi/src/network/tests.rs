//! The network's inference paths against each other and the chunk planner
//! against its budget.

use super::chunks::{CHUNK_BYTES, CHUNK_NODE_ARRAYS, plan_chunks};
use super::config::NetworkConfig;
use super::prop_net::PropNet;
use super::record::Record;
use super::scratch::Activations;
use crate::graph::{GraphBatch, GraphBuilder, GraphInput, GraphParams, PusherShape};

fn batch(sizes: &[usize], params: GraphParams) -> GraphBatch {
    let objs: Vec<Vec<f32>> =
        sizes.iter().map(|&n| (0..n * 3).map(|i| 0.004 * (i % 7) as f32 + 0.001 * (i / 3) as f32).collect()).collect();
    let ids: Vec<Vec<u32>> = sizes.iter().map(|&n| vec![0; n]).collect();
    let scenes: Vec<GraphInput> = (0..sizes.len())
        .map(|k| GraphInput {
            objects: &objs[k],
            instance_ids: &ids[k],
            pusher: [0.0; 3],
            pusher_displacement: [0.01, 0.0, 0.0],
        })
        .collect();
    let mut b = GraphBatch::default();
    GraphBuilder::new(params).expect("builder").build(&scenes, &mut b).expect("build");
    b
}

/// Chunks are consecutive whole scenes covering the batch, near the byte
/// budget, never of one node or one edge; a batch whose edges cross
/// scenes, or that has no scenes, is not chunked.
#[test]
fn chunks_are_whole_scenes_within_budget() {
    let b = batch(&[60; 40], GraphParams::default());
    let mut chunks = Vec::new();
    assert!(plan_chunks(&b, 64, &mut chunks));
    assert!(chunks.len() > 4, "{chunks:?}");
    assert_eq!(chunks.first().map(|c| c.0), Some(0));
    assert_eq!(chunks.last().map(|c| c.1), Some(b.num_nodes()));
    let rs = &b.recv_start;
    for (w, &(n0, n1)) in chunks.windows(2).zip(&chunks) {
        assert_eq!(w[0].1, w[1].0);
        assert!(b.scene_start.contains(&n0) && b.scene_start.contains(&n1));
        let bytes = 4 * 64 * ((rs[n1] - rs[n0]) as usize + CHUNK_NODE_ARRAYS * (n1 - n0));
        assert!(bytes <= CHUNK_BYTES || b.scene_start.iter().filter(|&&s| n0 < s && s < n1).count() == 0, "{bytes}");
    }
    // One-node scenes (no pusher nodes, no roots): chunks of at least two.
    let tiny = GraphParams { pusher: PusherShape::rod(0.0, 0), instance_roots: false, ..Default::default() };
    let b = batch(&[1; 5], tiny);
    assert!(plan_chunks(&b, 1 << 16, &mut chunks));
    assert!(chunks.iter().all(|&(n0, n1)| n1 - n0 >= 2), "{chunks:?}");
    // One-edge scenes (an object and one pusher node in reach): no one-edge chunk.
    let one = GraphParams { pusher: PusherShape::rod(0.0, 1), instance_roots: false, ..Default::default() };
    let b = batch(&[1; 5], one);
    assert_eq!(b.num_edges(), 5);
    assert!(plan_chunks(&b, 1 << 16, &mut chunks));
    assert!(chunks.len() > 1 && chunks.iter().all(|&(n0, n1)| b.recv_start[n1] - b.recv_start[n0] != 1), "{chunks:?}");
    // Edges across scenes, or no scenes: the whole-batch path.
    let mut b = batch(&[20, 20], GraphParams::default());
    b.senders[0] = (b.num_nodes() - 1) as u32;
    assert!(!plan_chunks(&b, 64, &mut chunks));
    b.scene_start.clear();
    assert!(!plan_chunks(&b, 64, &mut chunks));
}

/// The chunked forward, the whole-batch inference forward (which runs
/// for batches without scenes) and the training forward agree bit for
/// bit, on a batch of one-edge scenes.
#[test]
fn whole_batch_inference_path_still_matches() {
    let one = GraphParams { pusher: PusherShape::rod(0.0, 1), instance_roots: false, ..Default::default() };
    let mut b = batch(&[1, 1, 3, 1, 1], one.clone());
    for hidden in [64, 24] {
        let net = PropNet::new(NetworkConfig { hidden, graph: one.clone(), threads: 1, ..Default::default() }, 3)
            .expect("net");
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let want = bits(net.forward(&b, &mut Activations::new(Record::Training)).expect("forward"));
        let chunked = bits(net.forward(&b, &mut Activations::new(Record::Inference)).expect("forward"));
        let saved = std::mem::take(&mut b.scene_start);
        let whole = bits(net.forward(&b, &mut Activations::new(Record::Inference)).expect("forward"));
        b.scene_start = saved;
        assert_eq!(chunked, want, "hidden {hidden}");
        assert_eq!(whole, want, "hidden {hidden}");
    }
}
