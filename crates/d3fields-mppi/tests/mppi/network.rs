//! Tests of graph building, the network's forward/backward, rigid fitting,
//! checkpoints and data sets.

use d3fields_mppi::{
    Activations, GraphBatch, GraphBuilder, GraphFrame, GraphInput, GraphParams, NetworkConfig, OutputHead, PointLoss,
    PropNet, PushSequences, PusherShape, Record, RolloutWorkspace, Sequence, SimdLevel, TURN_ARM_M, checkpoint,
    project_rigid, rigid_fit, rollout_loss,
};
use rand::{Rng, SeedableRng};

fn rng(seed: u64) -> rand_pcg::Pcg64Mcg {
    rand_pcg::Pcg64Mcg::seed_from_u64(seed)
}

fn random_points(r: &mut rand_pcg::Pcg64Mcg, n: usize, half: f32) -> Vec<f32> {
    (0..n * 3).map(|i| if i % 3 == 2 { r.random_range(0.0..0.01) } else { r.random_range(-half..half) }).collect()
}

/// First-model rules: edges are exactly the ≤ k nearest within the radius
/// (brute force, pusher and object senders together), object receivers only,
/// with the documented features.
#[test]
fn edges_match_brute_force() {
    let params = GraphParams::legacy(0.03, 6, 0.02, PusherShape::rod(0.01, 4));
    let mut builder = GraphBuilder::new(params.clone()).expect("builder");
    let mut r = rng(1);
    let n = 120;
    let objects = random_points(&mut r, n, 0.08);
    let ids: Vec<u32> = (0..n).map(|i| (i % 3) as u32).collect();
    let scene = GraphInput {
        objects: &objects,
        instance_ids: &ids,
        pusher: [0.0, 0.0, 0.005],
        pusher_displacement: [0.01, 0.0, 0.0],
    };
    let mut batch = GraphBatch::default();
    // Two copies: the second scene's edges are the first's shifted by its node offset.
    builder.build(&[scene, scene], &mut batch).expect("build");
    let per_scene = n + 4;
    assert_eq!(batch.num_nodes(), 2 * per_scene);
    let pos = &batch.positions;
    let d2 = |i: usize, j: usize| (0..3).map(|d| (pos[3 * i + d] - pos[3 * j + d]).powi(2)).sum::<f32>();
    for i in 0..per_scene {
        let mut expected: Vec<(f32, usize)> = if i < n {
            (0..per_scene).filter(|&j| j != i && d2(i, j) < 0.03 * 0.03).map(|j| (d2(i, j), j)).collect()
        } else {
            Vec::new()
        };
        expected.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        expected.truncate(6);
        let mut expected: Vec<usize> = expected.into_iter().map(|e| e.1).collect();
        expected.sort_unstable();
        for copy in 0..2 {
            let gi = i + copy * per_scene;
            let (e0, e1) = (batch.recv_start[gi] as usize, batch.recv_start[gi + 1] as usize);
            let got: Vec<usize> = batch.senders[e0..e1].iter().map(|&s| s as usize - copy * per_scene).collect();
            assert_eq!(got, expected, "receiver {i} copy {copy}");
            for e in e0..e1 {
                assert_eq!(batch.receivers[e] as usize, gi);
                let s = batch.senders[e] as usize;
                let f = &batch.edge_features[e * 8..e * 8 + 8];
                for d in 0..3 {
                    assert!((f[d] - (pos[3 * gi + d] - pos[3 * s + d]) / 0.03).abs() < 1e-5);
                }
                assert_eq!(f[3], f32::from(u8::from(batch.instance[gi] == batch.instance[s])));
                assert_eq!(&f[4..6], &[1.0, 0.0]);
                assert_eq!(f[6] + f[7], 1.0);
            }
        }
    }
    // Pusher nodes carry the prescribed displacement / scale.
    let k = n;
    assert_eq!(&batch.node_features[k * 5..k * 5 + 5], &[0.0, 1.0, 0.5, 0.0, 0.0]);
}

/// Default rules: ≤ k nearest object senders plus ≤ k_p nearest pusher
/// senders within the radius, plus the instance's root; roots sit at their
/// instance's centroid and receive from all its keypoints.
#[test]
fn edges_with_roots_match_brute_force() {
    let params = GraphParams {
        radius: 0.03,
        max_neighbors: 6,
        max_pusher_neighbors: 3,
        pusher: PusherShape::rod(0.01, 4),
        ..Default::default()
    };
    assert!(params.instance_roots);
    let mut builder = GraphBuilder::new(params).expect("builder");
    let mut r = rng(11);
    let n = 90;
    let objects = random_points(&mut r, n, 0.05);
    let ids: Vec<u32> = (0..n).map(|i| [7u32, 2, 5][i % 3]).collect();
    let scene = GraphInput {
        objects: &objects,
        instance_ids: &ids,
        pusher: [0.0, 0.0, 0.005],
        pusher_displacement: [0.01, 0.0, 0.0],
    };
    let mut batch = GraphBatch::default();
    builder.build(&[scene, scene], &mut batch).expect("build");
    let per_scene = n + 4 + 3;
    assert_eq!(batch.num_nodes(), 2 * per_scene);
    assert_eq!(batch.roots.len(), 6);
    let pos = &batch.positions;
    let d2 = |i: usize, j: usize| (0..3).map(|d| (pos[3 * i + d] - pos[3 * j + d]).powi(2)).sum::<f32>();
    let nearest = |i: usize, range: std::ops::Range<usize>, k: usize| {
        let mut c: Vec<(f32, usize)> =
            range.filter(|&j| j != i && d2(i, j) < 0.03 * 0.03).map(|j| (d2(i, j), j)).collect();
        c.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        c.truncate(k);
        c.into_iter().map(|e| e.1).collect::<Vec<_>>()
    };
    let mut pusher_edges = 0;
    for copy in 0..2 {
        let off = copy * per_scene;
        for k in 0..3 {
            let root = off + n + 4 + k;
            assert_eq!(batch.roots[copy * 3 + k] as usize, root);
            let members: Vec<usize> = (0..n).filter(|&i| ids[i] == [7, 2, 5][k]).collect();
            for d in 0..3 {
                let c = members.iter().map(|&i| objects[3 * i + d]).sum::<f32>() / members.len() as f32;
                assert!((pos[3 * root + d] - c).abs() < 1e-6);
            }
            let (e0, e1) = (batch.recv_start[root] as usize, batch.recv_start[root + 1] as usize);
            let got: Vec<usize> = batch.senders[e0..e1].iter().map(|&s| s as usize - off).collect();
            assert_eq!(got, members, "root {k}");
            assert_eq!(&batch.edge_features[e0 * 8 + 3..e0 * 8 + 8], &[1.0, 0.0, 0.0, 1.0, 0.0]);
            let m = &batch.root_members
                [batch.root_start[copy * 3 + k] as usize..batch.root_start[copy * 3 + k + 1] as usize];
            assert_eq!(m.iter().map(|&s| s as usize - off).collect::<Vec<_>>(), members);
        }
        for i in 0..n + 4 {
            let gi = off + i;
            let mut expected = Vec::new();
            if i < n {
                expected = nearest(gi, off..off + n, 6);
                let p = nearest(gi, off + n..off + n + 4, 3);
                pusher_edges += p.len();
                expected.extend(p);
                expected.sort_unstable();
                expected.push(off + n + 4 + (i % 3));
            }
            let (e0, e1) = (batch.recv_start[gi] as usize, batch.recv_start[gi + 1] as usize);
            assert_eq!(
                batch.senders[e0..e1].iter().map(|&s| s as usize).collect::<Vec<_>>(),
                expected,
                "receiver {i} copy {copy}"
            );
            if i < n {
                // The root edge: same instance, receiver object, sender neither type.
                let f = &batch.edge_features[(e1 - 1) * 8..e1 * 8];
                assert_eq!(&f[3..8], &[1.0, 1.0, 0.0, 0.0, 0.0]);
            }
        }
    }
    assert!(pusher_edges > 0, "the test should exercise pusher edges");
    // Roots' node inputs are all zero.
    let root = n + 4;
    assert_eq!(&batch.node_features[root * 5..root * 5 + 5], &[0.0; 5]);
}

fn small_config() -> NetworkConfig {
    NetworkConfig {
        hidden: 6,
        mlp_layers: 3,
        propagation_steps: 2,
        graph: GraphParams {
            radius: 0.2,
            max_neighbors: 64,
            displacement_scale: 0.02,
            pusher: PusherShape::rod(0.01, 3),
            ..Default::default()
        },
        threads: 1,
        head: OutputHead::Displacement,
    }
}

/// A tiny data set: one sequence of random keypoint targets, the pusher
/// moving 1 cm along `+x` per frame.
fn tiny_dataset(r: &mut rand_pcg::Pcg64Mcg, frames: usize) -> PushSequences {
    tiny_dataset_pushed(r, frames, [0.01, 0.0])
}

/// [`tiny_dataset`] with the pusher moving by `step` per frame.
fn tiny_dataset_pushed(r: &mut rand_pcg::Pcg64Mcg, frames: usize, step: [f32; 2]) -> PushSequences {
    let n = 7;
    let mut keypoints = Vec::new();
    let base = random_points(r, n, 0.03);
    for f in 0..frames {
        keypoints.extend(base.iter().map(|&x| x + 0.004 * f as f32 + r.random_range(-0.003..0.003)));
    }
    let pusher: Vec<f32> =
        (0..frames).flat_map(|f| [-0.04 + step[0] * f as f32, 0.002 + step[1] * f as f32, 0.005]).collect();
    PushSequences::new(vec![Sequence { instance_ids: vec![0, 0, 0, 1, 1, 1, 1], keypoints, pusher, seed: 0 }])
        .expect("data")
}

/// The hand-written backward pass matches central finite differences of the
/// multi-step rollout loss (which goes through predicted positions), for
/// both per-keypoint penalties, both output heads and both feature frames
/// (the push-frame cases push diagonally, so the frame is not the world's).
#[test]
fn backward_matches_finite_differences() {
    // δ = 0.1 (2 mm at s = 2 cm): the tiny data set's errors lie on both
    // sides of it, so both branches of the pseudo-Huber penalty are checked.
    for penalty in [PointLoss::Squared, PointLoss::PseudoHuber { delta: 0.1 }] {
        backward_matches_finite_differences_for(penalty, OutputHead::Displacement, GraphFrame::World);
    }
    backward_matches_finite_differences_for(PointLoss::Squared, OutputHead::PlanarRigid, GraphFrame::World);
    backward_matches_finite_differences_for(PointLoss::Squared, OutputHead::Displacement, GraphFrame::Push);
    backward_matches_finite_differences_for(PointLoss::Squared, OutputHead::PlanarRigid, GraphFrame::Push);
}

fn backward_matches_finite_differences_for(penalty: PointLoss, head: OutputHead, frame: GraphFrame) {
    let mut r = rng(2);
    let step = if frame == GraphFrame::Push { [0.006, 0.008] } else { [0.01, 0.0] };
    let data = tiny_dataset_pushed(&mut r, 4, step);
    let windows = data.windows(&[0], 3);
    // Seed 4: with seed 3 and instance roots one decoder unit sits within the
    // step (1e-3) of its ReLU kink, which central differences cannot resolve
    // (seeds 4–7 all pass).
    let mut config = NetworkConfig { head, ..small_config() };
    config.graph.frame = frame;
    let mut net = PropNet::new(config, 4).expect("net");
    // Larger weights than the default initialisation so every path matters.
    // Not for the rigid head: doubled weights decode turns of radians per
    // step, and over 3 steps central differences of the f32 loss lose
    // their accuracy (relative error 1.2e-2 at ×2, 1.4e-3 at ×1.5, 1.1e-4
    // at ×1, while one step agrees to 2.0e-4 at ×2). Nor in the push frame,
    // whose diagonal pushes at ×2 drive the rollout to losses with
    // gradients in the hundreds (relative error 3.3e-3 at ε = 1e-3 but
    // 0.4 at ε = 3e-3: curvature, not a wrong gradient).
    let scale = if head == OutputHead::PlanarRigid || frame == GraphFrame::Push { 1.0 } else { 2.0 };
    for v in net.params_mut() {
        *v *= scale;
    }
    let mut ws = RolloutWorkspace::new(&net).expect("ws");
    let mut grads = vec![0.0f32; net.num_params()];
    let loss = rollout_loss(&net, &data, &windows, 3, penalty, &mut ws, Some(&mut grads)).expect("loss");
    assert!(loss > 0.0);
    let eps: f32 = std::env::var("FD_EPS").ok().and_then(|v| v.parse().ok()).unwrap_or(1e-3);
    let (mut num2, mut diff2) = (0.0f64, 0.0f64);
    let mut bad = 0;
    for (i, &g) in grads.iter().enumerate() {
        let orig = net.params()[i];
        net.params_mut()[i] = orig + eps;
        let lp = rollout_loss(&net, &data, &windows, 3, penalty, &mut ws, None).expect("loss");
        net.params_mut()[i] = orig - eps;
        let lm = rollout_loss(&net, &data, &windows, 3, penalty, &mut ws, None).expect("loss");
        net.params_mut()[i] = orig;
        let numeric = f64::from(lp - lm) / (2.0 * f64::from(eps));
        let analytic = f64::from(g);
        num2 += numeric * numeric;
        diff2 += (numeric - analytic).powi(2);
        if (numeric - analytic).abs() > 2e-2 * numeric.abs().max(analytic.abs()) + 2e-3 {
            bad += 1;
            if std::env::var("GRAD_DEBUG").is_ok() {
                let l = net
                    .linears()
                    .into_iter()
                    .find(|l| i >= l.weight && i < l.bias + l.out_dim)
                    .map(|l| (l.name.clone(), i >= l.bias));
                eprintln!("{i} {l:?}: numeric {numeric:.5} analytic {analytic:.5}");
            }
        }
    }
    let rel = (diff2 / num2).sqrt();
    eprintln!(
        "{penalty:?} {head:?} {frame:?}: {} parameters, relative gradient error {rel:.2e}, {bad} outliers",
        net.num_params()
    );
    assert!(rel < 1e-2, "relative error {rel}");
    assert!(bad * 50 <= net.num_params(), "{bad} of {} parameters disagree", net.num_params());
}

/// `d_positions` from the backward pass matches finite differences with respect
/// to object positions (the graph is rebuilt for each perturbation), for
/// both heads and both feature frames.
#[test]
fn position_gradient_matches_finite_differences() {
    for head in [OutputHead::Displacement, OutputHead::PlanarRigid] {
        for frame in [GraphFrame::World, GraphFrame::Push] {
            position_gradient_matches_finite_differences_for(head, frame);
        }
    }
}

fn position_gradient_matches_finite_differences_for(head: OutputHead, frame: GraphFrame) {
    let mut r = rng(4);
    let mut config = NetworkConfig { head, ..small_config() };
    config.graph.frame = frame;
    let mut net = PropNet::new(config, 5).expect("net");
    // Larger weights, so the gradient through the edges' relative positions
    // is well above the f32 noise of the differences.
    for v in net.params_mut() {
        *v *= 2.0;
    }
    // A diagonal push, so the push frame is turned from the world's.
    let push = if frame == GraphFrame::Push { [0.006, 0.008, 0.0] } else { [0.01, 0.0, 0.0] };
    let n = 6;
    let objects = random_points(&mut r, n, 0.03);
    let ids = [0u32, 0, 0, 1, 1, 1];
    let weights: Vec<f32> = (0..(n + 3) * 3).map(|_| r.random_range(-1.0..1.0)).collect();
    let mut builder = GraphBuilder::new(net.config().graph.clone()).expect("builder");
    let mut batch = GraphBatch::default();
    let mut acts = Activations::new(Record::Training);
    let mut eval = |objs: &[f32], acts: &mut Activations, batch: &mut GraphBatch| -> f64 {
        let scene =
            GraphInput { objects: objs, instance_ids: &ids, pusher: [-0.02, 0.0, 0.005], pusher_displacement: push };
        builder.build(&[scene], batch).expect("build");
        let out = net.forward(batch, acts).expect("forward");
        out[..n * 3].iter().zip(&weights).map(|(o, w)| f64::from(o * w)).sum::<f64>() / 0.02
    };
    eval(&objects, &mut acts, &mut batch);
    // Only the keypoints' outputs enter; pusher and root outputs get zero.
    let mut d_out: Vec<f32> = weights.iter().map(|w| w / 0.02).collect();
    d_out[n * 3..].fill(0.0);
    d_out.resize(batch.num_nodes() * 3, 0.0);
    assert_eq!(batch.roots.len(), 2, "the test should exercise instance roots");
    let mut grads = vec![0.0; net.num_params()];
    let mut d_pos = vec![0.0; batch.num_nodes() * 3];
    net.backward(&batch, &mut acts, &d_out, &mut grads, &mut d_pos).expect("backward");
    let eps = 1e-3f32;
    let (mut num2, mut diff2) = (0.0f64, 0.0f64);
    for i in 0..n * 3 {
        let mut p = objects.clone();
        p[i] += eps;
        let lp = eval(&p, &mut acts, &mut batch);
        p[i] -= 2.0 * eps;
        let lm = eval(&p, &mut acts, &mut batch);
        let numeric = (lp - lm) / (2.0 * f64::from(eps));
        let analytic = f64::from(d_pos[i]);
        num2 += numeric * numeric;
        diff2 += (numeric - analytic).powi(2);
        assert!(
            (numeric - analytic).abs() < 2e-2 * numeric.abs().max(1.0),
            "{head:?} {frame:?} position {i}: {numeric} vs {analytic}"
        );
    }
    let rel = (diff2 / num2).sqrt();
    eprintln!("{head:?} {frame:?}: position gradient norm {:.3e}, relative error {rel:.2e}", num2.sqrt());
    assert!(rel < 2e-2, "{head:?} {frame:?}: relative error {rel}");
}

/// One batched forward over several scenes equals separate forwards.
#[test]
fn batched_forward_equals_separate_forwards() {
    let mut r = rng(6);
    let net = PropNet::new(NetworkConfig { hidden: 16, ..Default::default() }, 7).expect("net");
    let mut builder = GraphBuilder::new(net.config().graph.clone()).expect("builder");
    let objs: Vec<Vec<f32>> = (0..5).map(|_| random_points(&mut r, 40, 0.05)).collect();
    let ids: Vec<u32> = (0..40).map(|i| (i / 20) as u32).collect();
    let scenes: Vec<GraphInput> = objs
        .iter()
        .enumerate()
        .map(|(k, o)| GraphInput {
            objects: o,
            instance_ids: &ids,
            pusher: [0.01 * k as f32, 0.0, 0.0],
            pusher_displacement: [0.02, 0.0, 0.0],
        })
        .collect();
    let mut batch = GraphBatch::default();
    builder.build(&scenes, &mut batch).expect("build");
    let mut acts = Activations::new(Record::Inference);
    let all = net.forward(&batch, &mut acts).expect("forward").to_vec();
    for (k, s) in scenes.iter().enumerate() {
        let mut one = GraphBatch::default();
        builder.build(std::slice::from_ref(s), &mut one).expect("build");
        let mut a = Activations::new(Record::Training);
        let out = net.forward(&one, &mut a).expect("forward");
        let first = batch.scene_start[k] * 3;
        for (x, y) in out.iter().zip(&all[first..first + out.len()]) {
            assert!((x - y).abs() < 1e-5 * (1.0 + x.abs()), "{x} vs {y}");
        }
    }
}

/// Kabsch recovers a known rigid motion, and projection turns a noisy
/// displacement field into a rigid one.
#[test]
fn rigid_fit_recovers_motion() {
    let mut r = rng(8);
    let pts = random_points(&mut r, 30, 0.05);
    let (c, s) = (0.3f32.cos(), 0.3f32.sin());
    let rot = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
    let t = [0.01, -0.02, 0.003];
    let idx: Vec<usize> = (0..30).collect();
    let mut disp = vec![0.0; 90];
    for i in 0..30 {
        for d in 0..3 {
            let moved: f32 = (0..3).map(|k| rot[d][k] * pts[3 * i + k]).sum::<f32>() + t[d];
            disp[3 * i + d] = moved - pts[3 * i + d];
        }
    }
    let (rf, tf) = rigid_fit(&pts, &disp, &idx);
    for d in 0..3 {
        assert!((tf[d] - t[d]).abs() < 1e-5);
        for k in 0..3 {
            assert!((rf[d][k] - rot[d][k]).abs() < 1e-5);
        }
    }
    let clean = disp.clone();
    for v in &mut disp {
        *v += r.random_range(-1e-3..1e-3);
    }
    project_rigid(&pts, &mut disp, &idx);
    let err = disp.iter().zip(&clean).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(err < 1e-3, "{err}");
}

/// Weights survive a safetensors round trip (bytes and file) with the
/// documented names and shapes; bad files are errors.
#[test]
fn checkpoint_round_trip() {
    let net = PropNet::new(NetworkConfig { hidden: 12, mlp_layers: 3, ..Default::default() }, 9).expect("net");
    let bytes = checkpoint::to_safetensors(&net).expect("save");
    let back = checkpoint::from_safetensors(&bytes).expect("load");
    assert_eq!(back.params(), net.params());
    // The same network gives the same bytes (the metadata is a HashMap,
    // whose order changes from one map to the next), and so does its copy.
    for _ in 0..4 {
        assert_eq!(checkpoint::to_safetensors(&net).expect("save"), bytes);
    }
    assert_eq!(checkpoint::to_safetensors(&back).expect("save"), bytes);
    assert_eq!(back.config(), net.config());
    let st = safetensors::SafeTensors::deserialize(&bytes).expect("parse");
    assert_eq!(st.tensor("relation_propagator.weight").expect("tensor").shape(), &[12, 36]);
    assert_eq!(st.tensor("node_encoder.0.weight").expect("tensor").shape(), &[12, 5]);
    assert_eq!(st.tensor("edge_encoder.4.weight").expect("tensor").shape(), &[12, 12]);
    assert_eq!(st.tensor("decoder.4.weight").expect("tensor").shape(), &[3, 12]);
    let dir = std::env::temp_dir().join(format!("d3fields-mppi-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("net.safetensors");
    checkpoint::save(&net, &path).expect("save");
    assert_eq!(checkpoint::load(&path).expect("load").params(), net.params());
    std::fs::remove_dir_all(&dir).ok();
    assert!(checkpoint::from_safetensors(&bytes[..bytes.len() / 2]).is_err());
    assert!(checkpoint::from_safetensors(b"garbage").is_err());
    // A version-1 file (no graph-rule keys) loads with the legacy rules.
    let mut meta = st_metadata(&bytes);
    meta.insert("format".into(), "d3fields-propnet-v1".into());
    meta.remove("instance_roots");
    meta.remove("max_pusher_neighbors");
    let v1 = checkpoint::from_safetensors(&with_metadata(&bytes, meta)).expect("v1");
    let g = &net.config().graph;
    assert_eq!(
        v1.config().graph,
        GraphParams::legacy(g.radius, g.max_neighbors, g.displacement_scale, g.pusher.clone())
    );
    assert_eq!(v1.params(), net.params());
    // A version-2 file must carry them.
    let mut meta = st_metadata(&bytes);
    meta.remove("instance_roots");
    assert!(checkpoint::from_safetensors(&with_metadata(&bytes, meta)).is_err());
    // A paddle's half width survives; a file without the key has a rod.
    let mut config = net.config().clone();
    config.graph.pusher = PusherShape::paddle(0.01, 0.12, 16);
    let paddle = PropNet::new(config, 9).expect("net");
    let back = checkpoint::from_safetensors(&checkpoint::to_safetensors(&paddle).expect("save")).expect("load");
    assert_eq!(back.config().graph.pusher, PusherShape::paddle(0.01, 0.12, 16));
    let mut meta = st_metadata(&checkpoint::to_safetensors(&paddle).expect("save"));
    meta.remove("pusher_half_width");
    let old = checkpoint::from_safetensors(&with_metadata(&bytes, meta)).expect("without half width");
    assert_eq!(old.config().graph.pusher.half_width, 0.0);
    // The planar rigid head is stored by name; the displacement head writes
    // no key (so files from before heads keep their bytes), and an unknown
    // name is an error.
    assert!(!st_metadata(&bytes).contains_key("head"));
    let rigid = PropNet::new(NetworkConfig { head: OutputHead::PlanarRigid, ..net.config().clone() }, 9).expect("net");
    let rigid_bytes = checkpoint::to_safetensors(&rigid).expect("save");
    assert_eq!(checkpoint::from_safetensors(&rigid_bytes).expect("load").config().head, OutputHead::PlanarRigid);
    let mut meta = st_metadata(&rigid_bytes);
    meta.insert("head".into(), "wobbly".into());
    assert!(checkpoint::from_safetensors(&with_metadata(&rigid_bytes, meta)).is_err());
    // Likewise the feature frame: only the push frame writes a key.
    assert!(!st_metadata(&bytes).contains_key("frame"));
    let mut config = net.config().clone();
    config.graph.frame = GraphFrame::Push;
    let push_bytes = checkpoint::to_safetensors(&PropNet::new(config, 9).expect("net")).expect("save");
    assert_eq!(checkpoint::from_safetensors(&push_bytes).expect("load").config().graph.frame, GraphFrame::Push);
    let mut meta = st_metadata(&push_bytes);
    meta.insert("frame".into(), "camera".into());
    assert!(checkpoint::from_safetensors(&with_metadata(&push_bytes, meta)).is_err());
}

/// Checkpoint metadata that claims a huge network or an endless forward
/// pass is an error at load naming the field and its limit (before anything
/// is allocated: `hidden = 1e9` was a "capacity overflow" panic,
/// `propagation_steps = 1e8` an endless predict); non-finite weights are
/// rejected; a missing file's error names its path.
#[test]
fn checkpoint_limits_and_finite_weights() {
    let net = PropNet::new(NetworkConfig { hidden: 8, ..Default::default() }, 3).expect("net");
    let bytes = checkpoint::to_safetensors(&net).expect("save");
    for (key, value, expect) in [
        ("hidden", "1000000000", "metadata `hidden` = 1000000000 is too large: the limit is 4096"),
        ("hidden", "4000", "hold weights for hidden ≤"),
        ("propagation_steps", "100000000", "`propagation_steps` = 100000000 is too large: the limit is 64"),
        ("pusher_points", "1000000000000", "`pusher_points` = 1000000000000 is too large: the limit is 1024"),
        ("max_neighbors", "99999999", "`max_neighbors` = 99999999 is too large"),
        ("max_pusher_neighbors", "99999999", "`max_pusher_neighbors` = 99999999 is too large"),
    ] {
        let mut meta = st_metadata(&bytes);
        meta.insert(key.into(), value.into());
        let err = checkpoint::from_safetensors(&with_metadata(&bytes, meta)).expect_err(key).to_string();
        assert!(err.contains(expect), "{key} = {value}: {err}");
    }
    // At the limits' edge the original still loads.
    let mut meta = st_metadata(&bytes);
    meta.insert("propagation_steps".into(), "64".into());
    assert_eq!(
        checkpoint::from_safetensors(&with_metadata(&bytes, meta)).expect("64 steps").config().propagation_steps,
        64
    );
    // One NaN (then one inf) weight.
    for bad in [f32::NAN, f32::INFINITY] {
        let st = safetensors::SafeTensors::deserialize(&bytes).expect("parse");
        let mut data = st.tensor("decoder.0.bias").expect("tensor").data().to_vec();
        data[4..8].copy_from_slice(&bad.to_le_bytes());
        let mut views: Vec<(String, safetensors::tensor::TensorView<'_>)> =
            st.tensors().into_iter().filter(|(n, _)| n != "decoder.0.bias").collect();
        views.push((
            "decoder.0.bias".into(),
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![8], &data).expect("view"),
        ));
        let file = safetensors::serialize(views, Some(st_metadata(&bytes))).expect("serialize");
        let err = checkpoint::from_safetensors(&file).expect_err("non-finite weight").to_string();
        assert!(err.contains("`decoder.0.bias` element 1") && err.contains("must be finite"), "{err}");
    }
    let missing = std::env::temp_dir().join("d3fields-no-such-dir").join("net.safetensors");
    let err = checkpoint::load(&missing).expect_err("missing").to_string();
    assert!(err.contains(&missing.display().to_string()), "{err}");
}

/// Turns `p`'s planar part by `psi` about the origin.
fn turned(p: [f32; 3], psi: f32) -> [f32; 3] {
    let (s, c) = psi.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]]
}

/// With push-frame features the network is equivariant to rigid planar
/// motions of the whole scene, whatever its weights: turning keypoints and
/// push by ψ about `z` and shifting them turns the prediction by ψ (both
/// heads, several headings). World-frame features are not, so the check can
/// fail. The push frame's pusher input is `(|Δp_xy|, 0, Δp_z) / s`.
#[test]
fn push_frame_makes_predictions_turn_with_the_scene() {
    let mut r = rng(31);
    let n = 40;
    let objects = random_points(&mut r, n, 0.04);
    let ids: Vec<u32> = (0..n).map(|i| (i % 2) as u32).collect();
    let (pusher, push) = ([-0.05, 0.01, 0.0], [0.016, 0.012, 0.0]);
    for head in [OutputHead::Displacement, OutputHead::PlanarRigid] {
        let mut worst = [0.0f32; 2];
        for (fi, frame) in [GraphFrame::World, GraphFrame::Push].into_iter().enumerate() {
            let mut config = NetworkConfig { head, hidden: 16, ..Default::default() };
            config.graph.frame = frame;
            config.graph.radius = 0.06;
            let mut net = PropNet::new(config, 32).expect("net");
            for v in net.params_mut() {
                *v *= 2.0;
            }
            let mut builder = GraphBuilder::new(net.config().graph.clone()).expect("builder");
            let mut predict = |psi: f32, shift: [f32; 2]| -> (Vec<f32>, GraphBatch) {
                let objs: Vec<f32> = objects
                    .chunks_exact(3)
                    .flat_map(|p| {
                        let t = turned([p[0], p[1], p[2]], psi);
                        [t[0] + shift[0], t[1] + shift[1], t[2]]
                    })
                    .collect();
                let start = turned(pusher, psi);
                let scene = GraphInput {
                    objects: &objs,
                    instance_ids: &ids,
                    pusher: [start[0] + shift[0], start[1] + shift[1], start[2]],
                    pusher_displacement: turned(push, psi),
                };
                let mut batch = GraphBatch::default();
                builder.build(&[scene], &mut batch).expect("build");
                (
                    net.forward(&batch, &mut Activations::new(Record::Training)).expect("forward")[..n * 3].to_vec(),
                    batch,
                )
            };
            let (base, batch) = predict(0.0, [0.0; 2]);
            let scale = base.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            assert!(scale > 1e-3, "{head:?} {frame:?}: predictions {scale} should not vanish");
            if frame == GraphFrame::Push {
                let p = batch.scene_objects[0] * 5;
                let inv_s = 1.0 / net.config().graph.displacement_scale;
                let want = [0.0, 1.0, 0.02 * inv_s, 0.0, 0.0];
                for (a, b) in batch.node_features[p..p + 5].iter().zip(want) {
                    assert!((a - b).abs() < 1e-5, "pusher input {:?}", &batch.node_features[p..p + 5]);
                }
            }
            for (psi, shift) in [(0.7f32, [0.0, 0.0]), (-2.3, [0.03, -0.02]), (std::f32::consts::PI, [0.1, 0.05])] {
                let (out, _) = predict(psi, shift);
                for i in 0..n {
                    let want = turned([base[i * 3], base[i * 3 + 1], base[i * 3 + 2]], psi);
                    for d in 0..3 {
                        worst[fi] = worst[fi].max((out[i * 3 + d] - want[d]).abs() / scale);
                    }
                }
            }
        }
        eprintln!(
            "{head:?}: largest relative deviation from a turned prediction, world frame {:.2e}, push frame {:.2e}",
            worst[0], worst[1]
        );
        assert!(worst[1] < 1e-4, "{head:?}: the push frame's predictions should turn with the scene ({})", worst[1]);
        assert!(worst[0] > 1e-2, "{head:?}: the world frame's should not ({})", worst[0]);
    }
}

/// A batch whose headings do not match its scenes is an error, not a panic.
#[test]
fn malformed_headings_are_errors() {
    let mut r = rng(33);
    let objects = random_points(&mut r, 8, 0.03);
    let ids = [0u32, 0, 0, 0, 1, 1, 1, 1];
    let mut config = NetworkConfig { head: OutputHead::PlanarRigid, ..small_config() };
    config.graph.frame = GraphFrame::Push;
    let net = PropNet::new(config, 1).expect("net");
    let mut builder = GraphBuilder::new(net.config().graph.clone()).expect("builder");
    let mut good = GraphBatch::default();
    let scene =
        GraphInput { objects: &objects, instance_ids: &ids, pusher: [0.0; 3], pusher_displacement: [0.01, 0.01, 0.0] };
    builder.build(&[scene, scene], &mut good).expect("build");
    assert_eq!(good.scene_heading.len(), 2);
    let mut acts = Activations::new(Record::Training);
    net.forward(&good, &mut acts).expect("a built batch is fine");
    let corruptions: [&dyn Fn(&mut GraphBatch); 3] = [
        &|b| {
            b.scene_heading.pop();
        },
        &|b| b.scene_heading[1] = [f32::NAN, 0.0],
        &|b| b.scene_start[1] = b.num_nodes() + 3,
    ];
    assert_corruptions_are_errors(&net, &good, &mut acts, &corruptions);
}

/// Each corruption of the `good` batch makes the forward and the backward
/// pass (with `acts` from a training forward of `good`) an error.
fn assert_corruptions_are_errors(
    net: &PropNet,
    good: &GraphBatch,
    acts: &mut Activations,
    corruptions: &[&dyn Fn(&mut GraphBatch)],
) {
    for (i, corrupt) in corruptions.iter().enumerate() {
        let mut bad = good.clone();
        corrupt(&mut bad);
        assert!(net.forward(&bad, &mut Activations::new(Record::Training)).is_err(), "corruption {i} in forward");
        let (mut grads, mut d_pos) = (vec![0.0; net.num_params()], vec![0.0; good.num_nodes() * 3]);
        let d_out = vec![0.0; good.num_nodes() * 3];
        assert!(net.backward(&bad, acts, &d_out, &mut grads, &mut d_pos).is_err(), "corruption {i} in backward");
    }
}

/// With the planar rigid head every instance's keypoints move by one planar
/// rigid motion, the one its root's decoded row gives (checked with a
/// rotation matrix in f64), and vertically by their own rows; the head
/// refuses a graph without roots.
#[test]
fn planar_rigid_head_moves_each_instance_rigidly() {
    let mut r = rng(21);
    let n = 30;
    let objects = random_points(&mut r, n, 0.05);
    let ids: Vec<u32> = (0..n).map(|i| (i % 2) as u32).collect();
    let mut net = PropNet::new(NetworkConfig { head: OutputHead::PlanarRigid, ..Default::default() }, 22).expect("net");
    // Scale the weights up so the decoded turns are far from zero.
    for v in net.params_mut() {
        *v *= 3.0;
    }
    // The same weights with the displacement head: its rows are the decoded ones.
    let mut raw_net =
        PropNet::new(NetworkConfig { head: OutputHead::Displacement, ..net.config().clone() }, 0).expect("net");
    raw_net.params_mut().copy_from_slice(net.params());
    let mut builder = GraphBuilder::new(net.config().graph.clone()).expect("builder");
    let mut batch = GraphBatch::default();
    let scene = GraphInput {
        objects: &objects,
        instance_ids: &ids,
        pusher: [-0.06, 0.0, 0.0],
        pusher_displacement: [0.02, 0.005, 0.0],
    };
    builder.build(&[scene], &mut batch).expect("build");
    let out = net.forward(&batch, &mut Activations::new(Record::Inference)).expect("forward").to_vec();
    let raw = raw_net.forward(&batch, &mut Activations::new(Record::Training)).expect("forward").to_vec();
    assert_eq!(batch.roots.len(), 2);
    let mut turns = Vec::new();
    for &root in &batch.roots {
        let root = root as usize;
        let theta = f64::from(raw[root * 3 + 2]) / f64::from(TURN_ARM_M);
        turns.push(theta);
        let rot = [[theta.cos(), -theta.sin()], [theta.sin(), theta.cos()]];
        let c = [0, 1].map(|d| f64::from(batch.positions[root * 3 + d]));
        for i in (0..n).filter(|&i| batch.instance[i] == batch.instance[root]) {
            let x = [0, 1].map(|d| f64::from(objects[i * 3 + d]) - c[d]);
            for d in 0..2 {
                let want = rot[d][0] * x[0] + rot[d][1] * x[1] - x[d] + f64::from(raw[root * 3 + d]);
                assert!(
                    (f64::from(out[i * 3 + d]) - want).abs() < 1e-6,
                    "keypoint {i} axis {d}: {} vs {want}",
                    out[i * 3 + d]
                );
            }
            assert_eq!(out[i * 3 + 2], raw[i * 3 + 2], "the vertical row is the node's own");
        }
        // The root's own row passes through.
        assert_eq!(&out[root * 3..root * 3 + 3], &raw[root * 3..root * 3 + 3]);
    }
    assert!(turns.iter().all(|t| t.abs() > 1e-3), "turns {turns:?} should be non-trivial");
    let no_roots = NetworkConfig {
        head: OutputHead::PlanarRigid,
        graph: GraphParams { instance_roots: false, ..Default::default() },
        ..Default::default()
    };
    assert!(PropNet::new(no_roots, 0).is_err());
}

/// A batch whose root arrays do not index within it is an error, not a
/// panic, in the forward and the backward pass.
#[test]
fn malformed_roots_are_errors() {
    let mut r = rng(23);
    let objects = random_points(&mut r, 8, 0.03);
    let ids = [0u32, 0, 0, 0, 1, 1, 1, 1];
    let net = PropNet::new(NetworkConfig { head: OutputHead::PlanarRigid, ..small_config() }, 1).expect("net");
    let mut builder = GraphBuilder::new(net.config().graph.clone()).expect("builder");
    let mut good = GraphBatch::default();
    let scene =
        GraphInput { objects: &objects, instance_ids: &ids, pusher: [0.0; 3], pusher_displacement: [0.01, 0.0, 0.0] };
    builder.build(&[scene], &mut good).expect("build");
    let mut acts = Activations::new(Record::Training);
    net.forward(&good, &mut acts).expect("a built batch is fine");
    let n = good.num_nodes() as u32;
    let corruptions: [&dyn Fn(&mut GraphBatch); 4] = [
        &|b| {
            b.root_start.pop();
        },
        &|b| b.root_members[0] = n,
        &|b| b.roots[1] = n + 5,
        &|b| b.root_start.swap(1, 2),
    ];
    assert_corruptions_are_errors(&net, &good, &mut acts, &corruptions);
}

/// A paddle's nodes lie on its stadium outline (distance `r` from the
/// segment across the motion), evenly spaced along it, and the outline
/// turns with the motion; a rod's lie on its circle.
#[test]
fn paddle_nodes_lie_on_the_outline_across_the_motion() {
    let (r, width, n) = (0.01_f32, 0.12_f32, 24);
    let paddle = PusherShape::paddle(r, width, n);
    let h = paddle.half_width;
    for angle in [0.0_f32, 0.7, 2.0, -2.5] {
        let d = [angle.cos(), angle.sin()];
        let across = [-d[1], d[0]];
        let offsets = paddle.node_offsets([3.0 * d[0], 3.0 * d[1]]);
        assert_eq!(offsets.len(), n);
        let mut extent_across: f32 = 0.0;
        for o in &offsets {
            let (u, v) = (o[0] * d[0] + o[1] * d[1], o[0] * across[0] + o[1] * across[1]);
            // Distance to the segment {(0, t) : |t| ≤ h} in the (u, v) frame.
            let dist = u.hypot((v.abs() - h).max(0.0));
            assert!((dist - r).abs() < 1e-5, "angle {angle}: node {o:?} at {dist} from the segment");
            extent_across = extent_across.max(v.abs());
        }
        assert!(
            (extent_across - (h + r)).abs() < 0.004,
            "angle {angle}: reaches {extent_across} across, width/2 = {}",
            width / 2.0
        );
        // Evenly spaced: consecutive chords equal to within the arcs' sag.
        let chord = |a: &[f32; 2], b: &[f32; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        let spacing = (4.0 * h + 2.0 * std::f32::consts::PI * r) / n as f32;
        for k in 0..n {
            let c = chord(&offsets[k], &offsets[(k + 1) % n]);
            assert!(c <= spacing + 1e-5 && c >= 0.8 * spacing, "angle {angle}: chord {k} is {c}, spacing {spacing}");
        }
        // The first node is the front face's centre.
        assert!((offsets[0][0] - r * d[0]).abs() < 1e-6 && (offsets[0][1] - r * d[1]).abs() < 1e-6);
    }
    let rod = PusherShape::rod(0.02, 8);
    for o in rod.node_offsets([0.0, 1.0]) {
        assert!((o[0].hypot(o[1]) - 0.02).abs() < 1e-6);
    }
    assert_eq!(rod.node_offsets([0.0, 1.0]), rod.node_offsets([1.0, 0.0]), "a rod does not turn");
}

fn st_metadata(bytes: &[u8]) -> std::collections::HashMap<String, String> {
    let (_, meta) = safetensors::SafeTensors::read_metadata(bytes).expect("metadata");
    meta.metadata().clone().expect("some metadata")
}

/// The same tensors with other metadata.
fn with_metadata(bytes: &[u8], meta: std::collections::HashMap<String, String>) -> Vec<u8> {
    let st = safetensors::SafeTensors::deserialize(bytes).expect("parse");
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = st.tensors();
    safetensors::serialize(views, Some(meta)).expect("serialize")
}

/// Data sets survive a safetensors round trip with their seed manifest.
#[test]
fn dataset_round_trip() {
    let mut r = rng(10);
    let mut seqs = Vec::new();
    for k in 0..3u64 {
        let d = tiny_dataset(&mut r, 5);
        let mut s = d.sequences()[0].clone();
        s.seed = 100 + k;
        seqs.push(s);
    }
    let data = PushSequences::new(seqs).expect("data");
    let bytes = data.to_bytes().expect("bytes");
    let back = PushSequences::from_bytes(&bytes).expect("parse");
    assert_eq!(back, data);
    for _ in 0..4 {
        assert_eq!(data.to_bytes().expect("bytes"), bytes, "the same data set gives the same bytes");
    }
    assert_eq!(back.seeds(), vec![100, 101, 102]);
    let (train, val) = data.split(0.34, 1);
    assert_eq!(train.len() + val.len(), 3);
    assert_eq!(val.len(), 1);
    let bad = Sequence { instance_ids: vec![0], keypoints: vec![0.0; 5], pusher: vec![0.0; 6], seed: 0 };
    assert!(PushSequences::new(vec![bad]).is_err());
}

/// The inference forward (fused edge pipeline on CPUs with FMA, blocked edge
/// messages) gives the training forward's outputs (faer products over all
/// edges, the plain message loop) bit for bit, sequential and parallel.
#[test]
fn inference_forward_equals_training_forward_bitwise() {
    let mut r = rng(9);
    let objs: Vec<Vec<f32>> = (0..3).map(|_| random_points(&mut r, 45, 0.04)).collect();
    let ids: Vec<u32> = (0..45).map(|i| (i / 15) as u32).collect();
    let scenes: Vec<GraphInput> = objs
        .iter()
        .enumerate()
        .map(|(k, o)| GraphInput {
            objects: o,
            instance_ids: &ids,
            pusher: [0.01 * k as f32 - 0.05, 0.0, 0.0],
            pusher_displacement: [0.03, 0.01, 0.0],
        })
        .collect();
    for (hidden, mlp_layers, threads) in [(64, 2, 1), (64, 2, 0), (64, 3, 1), (16, 2, 1), (32, 3, 0)] {
        let mut net = PropNet::new(NetworkConfig { hidden, mlp_layers, ..Default::default() }, 11).expect("net");
        net.set_threads(threads);
        let mut builder = GraphBuilder::new(net.config().graph.clone()).expect("builder");
        let mut batch = GraphBatch::default();
        builder.build(&scenes, &mut batch).expect("build");
        assert!(batch.num_edges() % 4 != 0 || batch.num_edges() > 4);
        let mut inf = Activations::new(Record::Inference);
        let mut tr = Activations::new(Record::Training);
        let a: Vec<u32> = net.forward(&batch, &mut inf).expect("forward").iter().map(|x| x.to_bits()).collect();
        let b: Vec<u32> = net.forward(&batch, &mut tr).expect("forward").iter().map(|x| x.to_bits()).collect();
        assert_eq!(a, b, "hidden {hidden}, layers {mlp_layers}, threads {threads}");
    }
}

/// The chunked inference forward (chunks of whole scenes through the whole
/// network, in parallel or in turn) gives the training forward's outputs
/// (every step over the whole batch) bit for bit: 1, 3 and 128 scenes of
/// varied sizes (empty, single keypoints, up to 70), with and without
/// instance roots, sequential and parallel, for the fused width 64 and the
/// portable path (24), and again on a second call reusing the scratch.
#[test]
fn chunked_inference_equals_whole_batch_forward_bitwise() {
    let mut r = rng(12);
    let sizes: Vec<usize> = (0..128)
        .map(|k| match k % 9 {
            0 => 1,
            4 => 0,
            _ => r.random_range(2..70),
        })
        .collect();
    let objs: Vec<Vec<f32>> = sizes.iter().map(|&n| random_points(&mut r, n, 0.04)).collect();
    let ids: Vec<Vec<u32>> = sizes.iter().map(|&n| (0..n).map(|i| (i % 3) as u32).collect()).collect();
    let scenes: Vec<GraphInput> = (0..128)
        .map(|k| GraphInput {
            objects: &objs[k],
            instance_ids: &ids[k],
            pusher: [0.02 * (k % 5) as f32 - 0.04, 0.01 * (k % 3) as f32, 0.0],
            pusher_displacement: [0.03, -0.01 * (k % 2) as f32, 0.0],
        })
        .collect();
    for roots in [true, false] {
        let graph = GraphParams { instance_roots: roots, ..Default::default() };
        let mut builder = GraphBuilder::new(graph.clone()).expect("builder");
        for count in [1usize, 3, 128] {
            let mut batch = GraphBatch::default();
            // Scene 0 has a single keypoint; start the small batches at a larger one.
            builder.build(&scenes[128 - count..], &mut batch).expect("build");
            for (hidden, threads) in [(64, 1), (64, 0), (24, 1), (24, 0)] {
                let config = NetworkConfig { hidden, graph: graph.clone(), threads, ..Default::default() };
                let net = PropNet::new(config, 13).expect("net");
                let mut tr = Activations::new(Record::Training);
                let want: Vec<u32> =
                    net.forward(&batch, &mut tr).expect("forward").iter().map(|x| x.to_bits()).collect();
                let mut inf = Activations::new(Record::Inference);
                for call in 0..2 {
                    let got: Vec<u32> =
                        net.forward(&batch, &mut inf).expect("forward").iter().map(|x| x.to_bits()).collect();
                    assert_eq!(
                        got, want,
                        "roots {roots}, {count} scenes, hidden {hidden}, threads {threads}, call {call}"
                    );
                }
            }
        }
    }
}

/// Every SIMD level (clamped to what this CPU runs, so the test runs
/// anywhere) gives the scalar level's forward outputs, inference and
/// training, and backward gradients, bit for bit: the element-wise kernels are
/// the same code compiled for more instructions (Rust never contracts
/// `a·b + c` into an FMA), and the fused edge pipeline (levels above scalar,
/// `H = 64`) computes faer's in-order FMA chains, which the scalar level runs
/// through faer instead. (faer chooses its own instruction set for its
/// products at every level.)
#[test]
fn every_simd_level_matches_scalar_bitwise() {
    let mut r = rng(41);
    let objs: Vec<Vec<f32>> = (0..5).map(|_| random_points(&mut r, 40, 0.04)).collect();
    let ids: Vec<u32> = (0..40).map(|i| (i / 20) as u32).collect();
    let scenes: Vec<GraphInput> = objs
        .iter()
        .enumerate()
        .map(|(k, o)| GraphInput {
            objects: o,
            instance_ids: &ids,
            pusher: [0.01 * k as f32 - 0.03, 0.005 * k as f32, 0.0],
            pusher_displacement: [0.02, 0.01 - 0.005 * k as f32, 0.0],
        })
        .collect();
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let run = |net: &PropNet, batch: &GraphBatch| {
        let inference = bits(net.forward(batch, &mut Activations::new(Record::Inference)).expect("forward"));
        let mut acts = Activations::new(Record::Training);
        let training = bits(net.forward(batch, &mut acts).expect("forward"));
        let d_out: Vec<f32> = (0..training.len()).map(|i| ((i * 37 % 11) as f32 - 5.0) * 0.1).collect();
        let mut grads = vec![0.0; net.num_params()];
        let mut d_pos = vec![0.0; training.len()];
        net.backward(batch, &mut acts, &d_out, &mut grads, &mut d_pos).expect("backward");
        (inference, training, bits(&grads), bits(&d_pos))
    };
    for (hidden, mlp_layers, threads, head, frame) in [
        (64, 2, 1, OutputHead::Displacement, GraphFrame::World),
        (64, 3, 0, OutputHead::PlanarRigid, GraphFrame::Push),
        (24, 2, 0, OutputHead::Displacement, GraphFrame::Push),
    ] {
        let graph = GraphParams { frame, ..Default::default() };
        let config = NetworkConfig { hidden, mlp_layers, graph: graph.clone(), threads, head, ..Default::default() };
        let scalar = PropNet::new(config, 17).expect("net").with_simd(SimdLevel::Scalar);
        assert_eq!(scalar.simd(), SimdLevel::Scalar);
        let mut batch = GraphBatch::default();
        GraphBuilder::new(graph).expect("builder").build(&scenes, &mut batch).expect("build");
        let want = run(&scalar, &batch);
        assert!(want.0.iter().any(|&b| b != 0), "the outputs are not all zero");
        for level in [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512] {
            let net = scalar.clone().with_simd(level);
            assert_eq!(net.simd(), SimdLevel::at_most(level));
            assert_eq!(run(&net, &batch), want, "{level:?}, hidden {hidden}, threads {threads}");
        }
        // The default is the detected level.
        assert_eq!(PropNet::new(NetworkConfig::default(), 0).expect("net").simd(), SimdLevel::detect());
    }
}
