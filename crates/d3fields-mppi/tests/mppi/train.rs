//! Training on a toy rigid-push data set, and planning with the learned model.

use d3fields_mppi::{
    AdamParams, Bounds, Covariance, FnCost, GraphParams, Mppi, MppiParams, NetworkConfig, PointLoss, Progress, PropNet,
    PushDynamics, PushSequences, PusherShape, RigidProjection, RolloutParams, RolloutWorkspace, Sequence, TrainParams,
    evaluate, no_motion_loss, rollout_loss, train,
};
use rand::{Rng, SeedableRng};

const PUSHER_RADIUS: f32 = 0.01;
const STEP: f32 = 0.01;

/// A 5 × 5 grid square (1 cm spacing) pushed along +x by a pusher of radius
/// 1 cm moving 1 cm per sub-step: once the pusher's front passes the square's
/// left edge (and the pusher is level with the square), the square translates
/// rigidly by the penetration. Randomised: square centre, pusher start gap and
/// lateral offset (some pushes miss).
fn toy_sequence(seed: u64, frames: usize) -> Sequence {
    let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    let centre = [r.random_range(-0.01..0.01f32), r.random_range(-0.01..0.01f32)];
    let mut pts: Vec<f32> = Vec::new();
    for i in 0..5 {
        for j in 0..5 {
            pts.extend_from_slice(&[centre[0] + 0.01 * (i as f32 - 2.0), centre[1] + 0.01 * (j as f32 - 2.0), 0.0]);
        }
    }
    let y = centre[1] + r.random_range(-0.035..0.035f32);
    let mut px = centre[0] - 0.02 - PUSHER_RADIUS - r.random_range(0.0..0.02f32);
    let mut keypoints = pts.clone();
    let mut pusher = vec![px, y, 0.0];
    for _ in 1..frames {
        px += STEP;
        let left = pts.chunks_exact(3).map(|p| p[0]).fold(f32::INFINITY, f32::min);
        let (lo, hi) = (centre[1] - 0.02 - PUSHER_RADIUS, centre[1] + 0.02 + PUSHER_RADIUS);
        let pen = px + PUSHER_RADIUS - left;
        if pen > 0.0 && y > lo && y < hi {
            for p in pts.chunks_exact_mut(3) {
                p[0] += pen;
            }
        }
        keypoints.extend_from_slice(&pts);
        pusher.extend_from_slice(&[px, y, 0.0]);
    }
    Sequence { instance_ids: vec![0; 25], keypoints, pusher, seed }
}

fn toy_config() -> NetworkConfig {
    NetworkConfig {
        hidden: 32,
        mlp_layers: 2,
        propagation_steps: 3,
        graph: GraphParams {
            radius: 0.025,
            max_neighbors: 10,
            displacement_scale: STEP,
            pusher: PusherShape::rod(PUSHER_RADIUS, 8),
            ..Default::default()
        },
        threads: 1,
        ..Default::default()
    }
}

/// Training on the toy pushes brings the validation rollout loss well below the
/// no-motion baseline.
#[test]
fn training_beats_no_motion_baseline() {
    let data = PushSequences::new((0..48).map(|s| toy_sequence(s, 8)).collect()).expect("data");
    let mut net = PropNet::new(toy_config(), 1).expect("net");
    let params = TrainParams {
        epochs: 40,
        batch_size: 16,
        learning_rate: 3e-3,
        lr_decay: 0.97,
        rollout_steps: 3,
        validation_fraction: 0.25,
        patience: 8,
        seed: 2,
        progress: Progress::Hidden,
        ..Default::default()
    };
    let report = train(&mut net, &data, &params).expect("train");
    eprintln!(
        "epochs {}, best epoch {}, validation {:.4} vs no-motion {:.4}; first/last train {:.4}/{:.4}",
        report.validation_loss.len(),
        report.best_epoch,
        report.best_validation_loss,
        report.baseline_validation_loss,
        report.train_loss[0],
        report.train_loss.last().copied().unwrap_or(f32::NAN)
    );
    assert!(report.best_validation_loss < 0.5 * report.baseline_validation_loss);
    assert!(report.train_loss.last().copied().unwrap_or(f32::INFINITY) < report.train_loss[0]);
}

/// With `validation_steps` longer than the training rollout, the reported
/// baseline and best validation loss are those of that many sub-steps on the
/// validation sequences (recomputed here with `no_motion_loss` and
/// `evaluate` on the kept weights), not of the training loss's length.
#[test]
fn validation_steps_set_the_validation_rollout() {
    let data = PushSequences::new((0..24).map(|s| toy_sequence(s, 8)).collect()).expect("data");
    let mut net = PropNet::new(toy_config(), 1).expect("net");
    let params = TrainParams {
        epochs: 4,
        batch_size: 16,
        learning_rate: 3e-3,
        rollout_steps: 1,
        validation_steps: 4,
        validation_fraction: 0.25,
        seed: 5,
        progress: Progress::Hidden,
        ..Default::default()
    };
    let report = train(&mut net, &data, &params).expect("train");
    let (_, val_seq) = data.split(0.25, 5);
    let scale = net.config().graph.displacement_scale;
    let (w4, w1) = (data.windows(&val_seq, 4), data.windows(&val_seq, 1));
    let base4 = no_motion_loss(&data, &w4, 4, scale, PointLoss::Squared).expect("loss");
    let base1 = no_motion_loss(&data, &w1, 1, scale, PointLoss::Squared).expect("loss");
    assert!(
        (report.baseline_validation_loss - base4).abs() <= 1e-6 * base4,
        "{} vs {base4}",
        report.baseline_validation_loss
    );
    assert!((base4 - base1).abs() > 0.1 * base1, "the two lengths should differ: {base4} vs {base1}");
    let mut ws = RolloutWorkspace::new(&net).expect("ws");
    let kept = evaluate(&net, &data, &w4, 4, PointLoss::Squared, 16, &mut ws).expect("evaluate");
    assert!((report.best_validation_loss - kept).abs() <= 1e-5 * kept, "{} vs {kept}", report.best_validation_loss);
    // No window of the validation length is an error, not an empty mean.
    let long = TrainParams { validation_steps: 8, ..params };
    assert!(train(&mut net, &data, &long).is_err());
}

/// A few epochs on 24 toy sequences, validating on a quarter of them
/// (split seed 7), with early stopping off.
fn short_training(epochs: usize) -> (PushSequences, TrainParams) {
    let data = PushSequences::new((0..24).map(|s| toy_sequence(s, 6)).collect()).expect("data");
    let params = TrainParams {
        epochs,
        batch_size: 4,
        learning_rate: 3e-3,
        rollout_steps: 1,
        validation_fraction: 0.25,
        patience: 100,
        seed: 7,
        progress: Progress::Hidden,
        ..Default::default()
    };
    (data, params)
}

/// A weight average changes what validation sees and keeps, never the
/// training itself: with the same seed the live weights follow the same path
/// (identical training losses), the validation losses differ, and the kept
/// weights are the averaged ones of the best epoch (their loss recomputed
/// with `evaluate`). A decay outside `[0, 1)` is an error.
#[test]
fn weight_average_is_validated_and_kept_without_changing_training() {
    let (data, params) = short_training(4);
    let mut live = PropNet::new(toy_config(), 3).expect("net");
    let plain = train(&mut live, &data, &params).expect("train");
    let mut averaged = PropNet::new(toy_config(), 3).expect("net");
    let with_average = TrainParams { weight_average: 0.9, ..params.clone() };
    let report = train(&mut averaged, &data, &with_average).expect("train");
    assert_eq!(report.train_loss, plain.train_loss);
    assert!(
        report.validation_loss.iter().zip(&plain.validation_loss).all(|(a, b)| a != b),
        "{:?} vs {:?}",
        report.validation_loss,
        plain.validation_loss
    );
    let (_, val_seq) = data.split(0.25, 7);
    let windows = data.windows(&val_seq, 1);
    let mut ws = RolloutWorkspace::new(&averaged).expect("ws");
    let kept = evaluate(&averaged, &data, &windows, 1, PointLoss::Squared, 4, &mut ws).expect("evaluate");
    assert!((report.best_validation_loss - kept).abs() <= 1e-5 * kept, "{} vs {kept}", report.best_validation_loss);
    assert_eq!(report.best_validation_loss, report.validation_loss[report.best_epoch]);
    for decay in [1.0, -0.1, f32::NAN] {
        let bad = TrainParams { weight_average: decay, ..params.clone() };
        assert!(train(&mut PropNet::new(toy_config(), 3).expect("net"), &data, &bad).is_err(), "decay {decay}");
    }
}

/// AdamW's decoupled weight decay reaches training through
/// `TrainParams::adam`: with the same seed, a decay shrinks the trained
/// weights' norm against plain Adam, and a negative, NaN or too large
/// decay (`λ · learning_rate ≥ 1`) is an error.
#[test]
fn weight_decay_shrinks_the_trained_weights() {
    let (data, params) = short_training(3);
    let norm = |net: &PropNet| net.params().iter().map(|x| x * x).sum::<f32>().sqrt();
    let mut plain = PropNet::new(toy_config(), 3).expect("net");
    train(&mut plain, &data, &params).expect("train");
    let mut decayed = PropNet::new(toy_config(), 3).expect("net");
    let with_decay = TrainParams { adam: AdamParams { weight_decay: 20.0, ..AdamParams::default() }, ..params.clone() };
    train(&mut decayed, &data, &with_decay).expect("train");
    assert!(norm(&decayed) < 0.9 * norm(&plain), "{} vs {}", norm(&decayed), norm(&plain));
    for decay in [-0.1, f32::NAN, 1.0 / 3e-3] {
        let bad = TrainParams { adam: AdamParams { weight_decay: decay, ..AdamParams::default() }, ..params.clone() };
        assert!(train(&mut PropNet::new(toy_config(), 3).expect("net"), &data, &bad).is_err(), "decay {decay}");
    }
}

/// The no-motion loss with either penalty equals its formula on keypoints
/// that move a known distance per frame, and a non-positive pseudo-Huber δ
/// is refused by both losses.
#[test]
fn no_motion_loss_follows_the_penalty_formula() {
    // Two keypoints; keypoint i moves (i + 1) · 1 cm along x per frame.
    let frames = 3;
    let keypoints: Vec<f32> =
        (0..frames).flat_map(|f| [0.01 * f as f32, 0.0, 0.0, 0.05 + 0.02 * f as f32, 0.0, 0.0]).collect();
    let pusher: Vec<f32> = (0..frames).flat_map(|f| [-0.05 + 0.01 * f as f32, 0.0, 0.0]).collect();
    let data =
        PushSequences::new(vec![Sequence { instance_ids: vec![0, 0], keypoints, pusher, seed: 0 }]).expect("data");
    let windows = data.windows(&[0], 2);
    assert_eq!(windows.len(), 1);
    let (s, delta) = (0.02f64, 0.1f64);
    // Window from frame 0, steps l = 1, 2: errors l·(i + 1)·1 cm.
    let errors: Vec<f64> = [1.0, 2.0].iter().flat_map(|&l| [0.01 * l, 0.02 * l]).collect();
    let squared = errors.iter().map(|e| (e / s).powi(2)).sum::<f64>() / (2.0 * 6.0);
    let huber =
        errors.iter().map(|e| 3.0 * (((e / s).powi(2) + delta * delta).sqrt() - delta)).sum::<f64>() / (2.0 * 6.0);
    let got_squared = no_motion_loss(&data, &windows, 2, s as f32, PointLoss::Squared).expect("loss");
    let got_huber =
        no_motion_loss(&data, &windows, 2, s as f32, PointLoss::PseudoHuber { delta: delta as f32 }).expect("loss");
    assert!((f64::from(got_squared) - squared).abs() < 1e-5 * squared, "{got_squared} vs {squared}");
    assert!((f64::from(got_huber) - huber).abs() < 1e-5 * huber, "{got_huber} vs {huber}");
    // Beyond δ the penalty grows linearly, so the large errors weigh less.
    assert!(huber < 3.0 * squared);

    let net = PropNet::new(toy_config(), 0).expect("net");
    let mut ws = RolloutWorkspace::new(&net).expect("ws");
    for delta in [0.0, -1.0, f32::NAN, f32::INFINITY] {
        let bad = PointLoss::PseudoHuber { delta };
        assert!(no_motion_loss(&data, &windows, 2, 0.02, bad).is_err(), "delta {delta}");
        assert!(rollout_loss(&net, &data, &windows, 2, bad, &mut ws, None).is_err(), "delta {delta}");
    }
    assert!(rollout_loss(&net, &data, &windows, 2, PointLoss::PseudoHuber { delta: 0.1 }, &mut ws, None).is_ok());
}

/// MPPI plans pushes through the learned dynamics (`BatchDynamics` with the
/// GNN): with an untrained network the plan is arbitrary, but the planner runs,
/// stays in bounds and is deterministic.
#[test]
fn mppi_plans_with_push_dynamics() {
    let net = PropNet::new(NetworkConfig { hidden: 16, ..toy_config() }, 3).expect("net");
    let seq = toy_sequence(5, 2);
    let x0 = seq.frame(0).to_vec();
    let make = || {
        let dynamics = PushDynamics::new(
            net.clone(),
            vec![0; 25],
            RolloutParams { step_length: 0.02, rigid: RigidProjection::PerInstance, ..Default::default() },
        )
        .expect("dynamics");
        // Move the square's centroid to x = 0.05.
        let cost = FnCost::new(75, 4, |x: &[f32], _u: &[f32], _t: usize| {
            let cx = x.chunks_exact(3).map(|p| p[0]).sum::<f32>() / 25.0;
            (cx - 0.05).powi(2) * 1e3
        });
        let params = MppiParams {
            samples: 32,
            horizon: 1,
            lambda: 0.1,
            covariance: Covariance::Isotropic(1e-3),
            bounds: Some(Bounds { lower: vec![-0.1; 4], upper: vec![0.1; 4] }),
            u_init: Some(vec![-0.04, 0.0, 0.04, 0.0]),
            chunk_size: 32,
            seed: 9,
            ..Default::default()
        };
        Mppi::new(dynamics, cost, params).expect("planner")
    };
    let mut a = make();
    let mut b = make();
    let ua = a.command(&x0).expect("command").to_vec();
    let ub = b.command(&x0).expect("command").to_vec();
    assert_eq!(ua, ub);
    assert!(ua.iter().all(|v| v.abs() <= 0.1));
    // Rigid projection keeps the square's shape: pairwise distances unchanged.
    let mut ws = <PushDynamics as d3fields_mppi::BatchDynamics>::workspace(a.dynamics(), 1);
    let mut x = x0.clone();
    a.dynamics()
        .apply(&mut ws, &mut x, &d3fields_mppi::PushAction { start: [-0.04, 0.0], end: [0.04, 0.0] })
        .expect("apply");
    let d = |p: &[f32], i: usize, j: usize| (0..3).map(|k| (p[3 * i + k] - p[3 * j + k]).powi(2)).sum::<f32>().sqrt();
    for (i, j) in [(0, 24), (3, 17), (5, 9)] {
        assert!((d(&x, i, j) - d(&x0, i, j)).abs() < 1e-4);
    }
}

/// A push that never comes within the graph's reach of the keypoints leaves
/// them exactly where they are (the network is skipped), while a push through
/// them runs the network.
#[test]
fn far_pushes_move_nothing() {
    let net = PropNet::new(NetworkConfig { hidden: 16, ..toy_config() }, 4).expect("net");
    let x0 = toy_sequence(6, 2).frame(0).to_vec();
    let dynamics = PushDynamics::new(net, vec![0; 25], RolloutParams::default()).expect("dynamics");
    let mut ws = <PushDynamics as d3fields_mppi::BatchDynamics>::workspace(&dynamics, 1);
    let mut x = x0.clone();
    dynamics.apply(&mut ws, &mut x, &d3fields_mppi::PushAction { start: [0.3, 0.3], end: [0.3, 0.4] }).expect("apply");
    assert_eq!(x, x0);
    dynamics
        .apply(&mut ws, &mut x, &d3fields_mppi::PushAction { start: [-0.04, 0.0], end: [0.04, 0.0] })
        .expect("apply");
    assert_ne!(x, x0);
}
