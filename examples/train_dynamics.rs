//! Generates a push data set from the simulator, trains the propagation-network
//! dynamics on it and reports the error on held-out pushes next to two
//! baselines.
//!
//! 1. **Data.** Scene `i` has one object of category `[box, t_block, shoe,
//!    mug][i % 4]` built with simulator seed `seed_base + i` (instance size,
//!    aspect, placement and yaw all follow from the seed). Its keypoints are
//!    100 farthest-point-sampled surface points of the object's canonical
//!    parts (`CanonicalGeometry::surface_points`), moved by the true pose. A
//!    random feasible push (direction, lateral offset across the object,
//!    starting 0.5–3 cm before first contact, seeded) of `--push-cm` is
//!    executed once, continuously, and the keypoints are recorded each time
//!    the planned tip has travelled another 2 cm sub-step
//!    (`Scene::execute_push_observed`). Unreachable pushes are redrawn.
//! 2. **Training.** Sequences in which the object tipped, flipped, fell or
//!    spun fast (a keypoint moved more than 3 cm, or more than 1 cm in
//!    height, in one sub-step) are dropped; `d3fields_mppi::train` (rollout loss over
//!    `--rollout` sub-steps, through time when more than one) on the rest.
//!    The data set as simulated (safetensors, with the seed manifest) and a
//!    text manifest go to `--data-dir`.
//! 3. **Evaluation.** Held-out 10 cm pushes on scenes with seeds
//!    `test_seed_base + j` (instances never seen in training): median keypoint
//!    error after the full push, for the learned model rolled out sub-step by
//!    sub-step, the no-motion baseline, and the rigid "move what the pusher
//!    touches" baseline.
//!
//! `cargo run --release --example train_dynamics [-- --flag value ...]`; flags
//! (defaults in brackets): `--train N` training scenes [560], `--test N`
//! held-out pushes per category [12], `--epochs N` [100], `--hidden N` [64],
//! `--propagation N` [4], `--radius M` [0.06], `--lr X` [0.002], `--lr-decay X`
//! per epoch [0.97], `--batch N` [8], `--rollout N` rollout steps of the loss
//! [1], `--patience N` [10], `--roots BOOL` instance root nodes [true],
//! `--pusher-neighbors N` pusher senders per keypoint outside the
//! `max_neighbors` cap, 0 = shared cap as in the first model [8], `--limit N`
//! train on at most N sequences (for overfitting checks), `--push-cm X` [10],
//! `--seed-base N` [1000], `--test-seed-base N` [900000], `--model PATH`
//! [crates/d3fields-mppi/assets/push_dynamics.safetensors], `--data-dir PATH`
//! [target/train_dynamics], `--reuse-data` (load `--data-dir`'s data set
//! instead of simulating it again), `--no-train` (evaluate the existing
//! `--model`), `--init PATH` (start training from that model's weights and
//! configuration, e.g. to fine-tune with `--rollout 5`), `--sensitivity-mm X`
//! (add a column: the simulator's own spread when each held-out push is
//! moved X mm sideways, a floor for any predictor that knows the push only
//! that well), `--huber-mm X` (the pseudo-Huber penalty of the loss:
//! quadratic below X mm of keypoint error, linear above; 0 = squared error,
//! as the shipped models were trained) [0], `--head NAME` the output head,
//! `displacement` (one displacement per keypoint) or `planar_rigid` (one
//! planar rigid motion per instance, decoded at its root; `OutputHead`)
//! [planar_rigid; the debris model, without roots, keeps displacement],
//! `--max-step-mm X` the training filter: drop sequences in which a keypoint
//! moves more than X mm in one sub-step [30] (also the held-out table's
//! "planar pushes" column), `--frame NAME` the graph's feature frame,
//! `world` or `push` (each sub-step's features turned so the pusher moves
//! along `+x`, which makes the network exactly equivariant to turns of the
//! scene; `GraphFrame`) [push; the debris model keeps world],
//! `--augment BOOL` a random yaw per training sequence and epoch [true],
//! `--mirror BOOL` also mirror half the training sequences each epoch
//! (`TrainParams::augment_mirror`) [false], `--seed N` the network's
//! initialisation and the training split and shuffles [0],
//! `--validation-steps N` the rollout length of the validation loss that
//! picks the kept epoch, 0 = `--rollout`'s (`TrainParams::validation_steps`) [0],
//! `--weight-average X` validate and keep an exponential moving average of
//! the weights with decay X, 0 = the live weights (`TrainParams::weight_average`) [0],
//! `--weight-decay X` AdamW's decoupled weight decay λ (`AdamParams::weight_decay`) [0].
//! `TRAIN_DYNAMICS_DEBUG=1` prints the loss curves.
//! `--debris` trains the debris task's model instead: 400 scenes of 100–300
//! pieces pushed by the debris task's paddle (`DEBRIS_PUSHER_WIDTH_M` wide,
//! `2 · DEBRIS_PUSHER_RADIUS_M` thick, held across the push) 3 mm above the
//! table (`RearrangeParams::debris_tip_height_m`), no instance roots, world-frame
//! features, at most 40 epochs, written to
//! `crates/d3fields-mppi/assets/debris_dynamics.safetensors`.
//! The model file is what `PushDynamics` loads with `checkpoint::load`; roll it
//! out with `PushParams { pusher_height: PUSHER_Z, .. }` (0 m, the default).

use std::error::Error;
use std::fmt::Write as _;
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::Instant;

use d3fields::rearrange::{DEBRIS_PUSHER_RADIUS_M, DEBRIS_PUSHER_WIDTH_M, RearrangeParams};
use d3fields_mppi::{
    AdamParams, BatchDynamics, Dataset, GraphFrame, GraphParams, NetworkConfig, OutputHead, PointLoss, Progress,
    PropNet, PushDynamics, PushParams as NetPushParams, PusherShape, RigidProjection, Sequence, TrainParams,
    checkpoint,
};
use nalgebra::Point3;
use rayon::prelude::*;
use sim_rapier::{Category, GEN3_PUSHER_RADIUS_M, ObjectSpec, Push, PushParams, Scene, SceneSpec, SimError};

type AnyError = Box<dyn Error + Send + Sync>;

/// The categories of the data set, cycled by scene index.
const CATEGORIES: [Category; 4] = [Category::Box, Category::TBlock, Category::Shoe, Category::Mug];
/// Keypoints per instance.
const KEYPOINTS: usize = 100;
/// Where `--debris` writes its model.
const DEBRIS_MODEL: &str = "crates/d3fields-mppi/assets/debris_dynamics.safetensors";
/// Length of the held-out evaluation pushes (m).
const HELD_OUT_PUSH_M: f64 = 0.10;
/// Pusher travel per recorded sub-step (m).
const SUBSTEP_M: f64 = 0.02;
/// The height the pusher nodes are given in the graph (m); `PushParams::default().pusher_height`.
const PUSHER_Z: f32 = 0.0;
/// The pusher rod's radius (m): the simulator URDF's for objects, the
/// debris task's paddle's half thickness for debris.
fn pusher_radius_m(debris: bool) -> f64 {
    if debris { DEBRIS_PUSHER_RADIUS_M } else { GEN3_PUSHER_RADIUS_M }
}

/// The paddle's width (m), 0 for the objects' round rod.
fn pusher_width_m(debris: bool) -> f64 {
    if debris { DEBRIS_PUSHER_WIDTH_M } else { 0.0 }
}

/// Half the length of the paddle's centre line (m), 0 for the rod
/// (`PusherShape::paddle_half_width` in f64: the pushes of both shipped
/// models were drawn with these f64 dimensions).
fn pusher_half_width_m(debris: bool) -> f64 {
    (0.5 * pusher_width_m(debris) - pusher_radius_m(debris)).max(0.0)
}

/// The pusher's shape in the graph: the rod's circle (8 nodes, 0.8 cm
/// apart), or the paddle's outline (20 nodes, about 1.3 cm apart).
fn pusher_shape(debris: bool) -> PusherShape {
    if debris {
        PusherShape::paddle(DEBRIS_PUSHER_RADIUS_M as f32, DEBRIS_PUSHER_WIDTH_M as f32, 20)
    } else {
        PusherShape::rod(GEN3_PUSHER_RADIUS_M as f32, 8)
    }
}

/// How far ahead of the pusher's centre its front reaches at lateral offset
/// `lat` from the push line (m), for a rod of radius `r` round a segment of
/// half-length `h` across the push (`h = 0`: a round rod); `None` when
/// `lat` passes beside it.
fn front_reach_m(lat: f64, r: f64, h: f64) -> Option<f64> {
    let e = (lat.abs() - h).max(0.0);
    (e < r).then(|| (r * r - e * e).sqrt())
}

/// A training sequence is kept only if no keypoint moves more than this in a
/// sub-step (m), by default (`--max-step-mm`).
const MAX_STEP_MOTION_M: f32 = 0.03;
/// ... nor changes height by more than this in a sub-step (m).
const MAX_STEP_DZ_M: f32 = 0.01;

/// Whether `q` is a planar push: no keypoint moves more than
/// `max_step_m` ([`MAX_STEP_MOTION_M`] by default), or more than
/// [`MAX_STEP_DZ_M`] in height, in any sub-step.
fn is_planar_push(q: &Sequence, max_step_m: f32) -> bool {
    (1..q.num_frames()).all(|f| {
        q.frame(f).chunks_exact(3).zip(q.frame(f - 1).chunks_exact(3)).all(|(a, b)| {
            let d2 = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2);
            d2 <= max_step_m * max_step_m && (a[2] - b[2]).abs() <= MAX_STEP_DZ_M
        })
    })
}

/// Settings of one run.
#[derive(Clone, Debug)]
struct Settings {
    train: usize,
    test: usize,
    epochs: usize,
    hidden: usize,
    propagation: usize,
    radius: f32,
    lr: f32,
    batch: usize,
    rollout: usize,
    patience: usize,
    push_m: f64,
    seed_base: u64,
    test_seed_base: u64,
    model: PathBuf,
    data_dir: PathBuf,
    no_train: bool,
    reuse_data: bool,
    roots: bool,
    pusher_neighbors: usize,
    limit: usize,
    lr_decay: f32,
    augment: bool,
    debris: bool,
    init: Option<PathBuf>,
    sensitivity_mm: f64,
    huber_mm: f32,
    head: OutputHead,
    max_step_m: f32,
    frame: GraphFrame,
    mirror: bool,
    seed: u64,
    validation_steps: usize,
    weight_average: f32,
    weight_decay: f32,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            train: 560,
            test: 12,
            epochs: 100,
            hidden: 64,
            propagation: 4,
            radius: 0.06,
            lr: 2e-3,
            batch: 8,
            rollout: 1,
            patience: 10,
            push_m: 0.10,
            seed_base: 1000,
            test_seed_base: 900_000,
            model: PathBuf::from("crates/d3fields-mppi/assets/push_dynamics.safetensors"),
            data_dir: PathBuf::from("target/train_dynamics"),
            no_train: false,
            reuse_data: false,
            roots: true,
            pusher_neighbors: 8,
            limit: usize::MAX,
            lr_decay: 0.97,
            augment: true,
            debris: false,
            init: None,
            sensitivity_mm: 0.0,
            huber_mm: 0.0,
            head: OutputHead::PlanarRigid,
            max_step_m: MAX_STEP_MOTION_M,
            frame: GraphFrame::Push,
            mirror: false,
            seed: 0,
            validation_steps: 0,
            weight_average: 0.0,
            weight_decay: 0.0,
        }
    }
}

impl Settings {
    /// The categories of the data set, cycled by scene index.
    fn categories(&self) -> &'static [Category] {
        if self.debris { &[Category::Debris] } else { &CATEGORIES }
    }

    fn from_args() -> Result<Self, AnyError> {
        let mut s = Self::default();
        let mut args = std::env::args().skip(1);
        while let Some(flag) = args.next() {
            if flag == "--no-train" {
                s.no_train = true;
                continue;
            }
            if flag == "--reuse-data" {
                s.reuse_data = true;
                continue;
            }
            if flag == "--debris" {
                s.debris = true;
                s.model = PathBuf::from(DEBRIS_MODEL);
                s.data_dir = PathBuf::from("target/train_debris");
                s.train = 400;
                s.test = 12;
                s.epochs = 40;
                s.roots = false;
                s.head = OutputHead::Displacement;
                s.frame = GraphFrame::World;
                continue;
            }
            let value = args.next().ok_or_else(|| format!("{flag} needs a value"))?;
            match flag.as_str() {
                "--train" => s.train = value.parse()?,
                "--test" => s.test = value.parse()?,
                "--epochs" => s.epochs = value.parse()?,
                "--hidden" => s.hidden = value.parse()?,
                "--propagation" => s.propagation = value.parse()?,
                "--radius" => s.radius = value.parse()?,
                "--lr" => s.lr = value.parse()?,
                "--batch" => s.batch = value.parse()?,
                "--rollout" => s.rollout = value.parse()?,
                "--patience" => s.patience = value.parse()?,
                "--roots" => s.roots = value.parse()?,
                "--limit" => s.limit = value.parse()?,
                "--lr-decay" => s.lr_decay = value.parse()?,
                "--augment" => s.augment = value.parse()?,
                "--pusher-neighbors" => s.pusher_neighbors = value.parse()?,
                "--push-cm" => s.push_m = value.parse::<f64>()? / 100.0,
                "--seed-base" => s.seed_base = value.parse()?,
                "--test-seed-base" => s.test_seed_base = value.parse()?,
                "--model" => s.model = PathBuf::from(value),
                "--data-dir" => s.data_dir = PathBuf::from(value),
                "--init" => s.init = Some(PathBuf::from(value)),
                "--sensitivity-mm" => s.sensitivity_mm = value.parse()?,
                "--huber-mm" => s.huber_mm = value.parse()?,
                "--max-step-mm" => s.max_step_m = value.parse::<f32>()? / 1000.0,
                "--mirror" => s.mirror = value.parse()?,
                "--seed" => s.seed = value.parse()?,
                "--validation-steps" => s.validation_steps = value.parse()?,
                "--weight-average" => s.weight_average = value.parse()?,
                "--weight-decay" => s.weight_decay = value.parse()?,
                "--frame" => {
                    s.frame = GraphFrame::from_name(&value)
                        .ok_or_else(|| format!("--frame takes world or push, got {value}"))?
                }
                "--head" => {
                    s.head = OutputHead::from_name(&value)
                        .ok_or_else(|| format!("--head takes displacement or planar_rigid, got {value}"))?
                }
                other => return Err(format!("unknown flag {other}").into()),
            }
        }
        Ok(s)
    }
}

/// SplitMix64: a small seeded generator for the push choices.
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[lo, hi)`.
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// One recorded push.
struct Sample {
    category: Category,
    push: Push,
    sequence: Sequence,
}

/// Chooses a push that meets the object: a random direction, a lateral offset
/// across the object's extent perpendicular to it, and a start 0.5–3 cm before
/// the first point of the (densely sampled) surface the pusher disk would touch.
fn choose_push(dense_xy: &[[f64; 2]], length: f64, radius_m: f64, half_width_m: f64, rng: &mut SplitMix) -> Push {
    let theta = rng.uniform(-std::f64::consts::PI, std::f64::consts::PI);
    let (dir, perp) = ([theta.cos(), theta.sin()], [-theta.sin(), theta.cos()]);
    let lateral = |p: &[f64; 2]| p[0] * perp[0] + p[1] * perp[1];
    let along = |p: &[f64; 2]| p[0] * dir[0] + p[1] * dir[1];
    let (lo, hi) = dense_xy
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(lateral(p)), hi.max(lateral(p))));
    let mid = (lo + hi) / 2.0;
    let b = mid + rng.uniform(-0.5, 0.5) * (hi - lo) * 0.9;
    let contact = dense_xy
        .iter()
        .filter_map(|p| front_reach_m(lateral(p) - b, radius_m, half_width_m).map(|f| along(p) - f))
        .fold(f64::INFINITY, f64::min);
    let contact = if contact.is_finite() { contact } else { dense_xy.iter().map(along).fold(f64::INFINITY, f64::min) };
    let s0 = contact - rng.uniform(0.005, 0.03);
    let start = [dir[0] * s0 + perp[0] * b, dir[1] * s0 + perp[1] * b];
    Push::new(start, [start[0] + dir[0] * length, start[1] + dir[1] * length])
}

/// Builds scene `seed` with one `category` object and records one push
/// (`fixed`, or drawn from the seed). `Ok(None)` when no reachable push was
/// found in a few tries (or `fixed` is unreachable).
fn generate(seed: u64, category: Category, length: f64, fixed: Option<Push>) -> Result<Option<Sample>, AnyError> {
    let mut spec = SceneSpec::with_objects(seed, vec![ObjectSpec::new(category)]);
    let mut rng = SplitMix(seed ^ 0xD3F1_E1D5);
    let debris = category == Category::Debris;
    if debris {
        spec.debris_count = Some(100 + (rng.next_u64() % 201) as usize);
    }
    spec.pusher_radius_m = pusher_radius_m(debris);
    spec.pusher_width_m = pusher_width_m(debris);
    let base = Scene::new(&spec)?;
    let geometry = base.objects()[0].bodies[0].geometry.clone();
    let keypoints_in_object = geometry.surface_points(KEYPOINTS, seed);
    // Debris: the keypoints are the centres of 100 seeded pieces (every
    // `count / 100`-th), the push aims at all pieces.
    let pieces = base.body_poses_in_world(1)?;
    let chosen: Vec<usize> =
        (0..KEYPOINTS.min(pieces.len())).map(|k| k * pieces.len() / KEYPOINTS.min(pieces.len())).collect();
    let dense_xy: Vec<[f64; 2]> = if debris {
        pieces.iter().map(|p| [p.translation.x, p.translation.y]).collect()
    } else {
        base.keypoints_in_world(1, &geometry.surface_points(400, seed ^ 1))?.iter().map(|p| [p.x, p.y]).collect()
    };
    let observe_keypoints = |scene: &Scene| -> sim_rapier::Result<Vec<Point3<f64>>> {
        if debris {
            let poses = scene.body_poses_in_world(1)?;
            Ok(chosen.iter().map(|&i| Point3::from(poses[i].translation.vector)).collect())
        } else {
            scene.keypoints_in_world(1, &keypoints_in_object)
        }
    };
    let tip_height_m =
        if debris { RearrangeParams::default().debris_tip_height_m } else { PushParams::default().tip_height_m };
    let params = PushParams { vertical_speed_m_s: 0.3, return_to: None, tip_height_m, ..PushParams::default() };
    let substeps = (length / SUBSTEP_M).ceil().max(1.0) as usize;
    for _attempt in 0..if fixed.is_some() { 1 } else { 6 } {
        let push = match &fixed {
            Some(p) => *p,
            None => choose_push(&dense_xy, length, spec.pusher_radius_m, pusher_half_width_m(debris), &mut rng),
        };
        let mut scene = Scene::new(&spec)?;
        let mut frames: Vec<Vec<Point3<f64>>> = Vec::with_capacity(substeps + 1);
        let mut failure = None;
        let result = scene.execute_push_observed(&push, &params, |scene, step| {
            let Some(progress) = step.push_progress_m else { return ControlFlow::Continue(()) };
            let next = frames.len();
            // Half a physics step of travel (0.4 mm at 0.1 m/s) of tolerance: the
            // last planned waypoint falls between steps.
            if progress + 5e-4 >= next as f64 * length / substeps as f64 {
                match observe_keypoints(scene) {
                    Ok(k) => frames.push(k),
                    Err(e) => {
                        failure = Some(e);
                        return ControlFlow::Break(());
                    }
                }
                if frames.len() > substeps {
                    return ControlFlow::Break(());
                }
            }
            ControlFlow::Continue(())
        });
        match result {
            Err(e @ SimError::Unreachable { .. }) => {
                if std::env::var_os("TRAIN_DYNAMICS_DEBUG").is_some() {
                    eprintln!("seed {seed}: {e}");
                }
                continue;
            }
            Err(e) => return Err(e.into()),
            Ok(_) => {}
        }
        if let Some(e) = failure {
            return Err(e.into());
        }
        if frames.len() != substeps + 1 {
            if std::env::var_os("TRAIN_DYNAMICS_DEBUG").is_some() {
                eprintln!("seed {seed}: {} frames", frames.len());
            }
            continue;
        }
        let mut keypoints = Vec::with_capacity(frames.len() * KEYPOINTS * 3);
        let mut pusher = Vec::with_capacity(frames.len() * 3);
        for (k, frame) in frames.iter().enumerate() {
            keypoints.extend(frame.iter().flat_map(|p| [p.x as f32, p.y as f32, p.z as f32]));
            let s = k as f64 / substeps as f64;
            let at =
                [push.start[0] + (push.end[0] - push.start[0]) * s, push.start[1] + (push.end[1] - push.start[1]) * s];
            pusher.extend([at[0] as f32, at[1] as f32, PUSHER_Z]);
        }
        let sequence = Sequence { instance_ids: vec![0; frames[0].len()], keypoints, pusher, seed };
        return Ok(Some(Sample { category, push, sequence }));
    }
    Ok(None)
}

/// Generates scenes `base + i` for `i < count` in parallel.
fn generate_many(base: u64, count: usize, length: f64, categories: &[Category]) -> Result<Vec<Sample>, AnyError> {
    let results: Vec<Result<Option<Sample>, AnyError>> = (0..count)
        .into_par_iter()
        .map(|i| generate(base + i as u64, categories[i % categories.len()], length, None))
        .collect();
    let mut samples = Vec::with_capacity(count);
    for r in results {
        if let Some(s) = r? {
            samples.push(s);
        }
    }
    Ok(samples)
}

/// The simulator's own sensitivity: the median distance between each
/// keypoint after a held-out push of `category` and after the same push
/// moved `shift_m` sideways (both signs), pooled — a floor for any predictor
/// whose push or object pose is known only to within `shift_m`.
fn sensitivity(tests: &[Sample], category: Category, shift_m: f64) -> Result<f64, AnyError> {
    let jobs: Vec<(&Sample, f64)> =
        tests.iter().filter(|t| t.category == category).flat_map(|t| [(t, shift_m), (t, -shift_m)]).collect();
    let finals: Vec<Option<(Vec<f32>, Vec<f32>)>> = jobs
        .par_iter()
        .map(|&(t, d)| -> Result<_, AnyError> {
            let (dx, dy) = (t.push.end[0] - t.push.start[0], t.push.end[1] - t.push.start[1]);
            let len = dx.hypot(dy).max(1e-9);
            let (px, py) = (-dy / len * d, dx / len * d);
            let shifted =
                Push::new([t.push.start[0] + px, t.push.start[1] + py], [t.push.end[0] + px, t.push.end[1] + py]);
            let seq = &t.sequence;
            let last = seq.frame(seq.num_frames() - 1).to_vec();
            Ok(generate(seq.seed, t.category, HELD_OUT_PUSH_M, Some(shifted))?
                .map(|o| (o.sequence.frame(o.sequence.num_frames() - 1).to_vec(), last)))
        })
        .collect::<Result<_, _>>()?;
    let mut e = Vec::new();
    for (a, b) in finals.iter().flatten() {
        errors(a, b, &mut e);
    }
    Ok(median(&mut e))
}

/// The rigid "move what the pusher touches" baseline: the first sub-step
/// fraction at which the pusher (its radius + 5 mm for the keypoints'
/// spacing) reaches a keypoint decides contact; from then on every keypoint
/// of the instance moves with the pusher along the push.
fn rigid_touch(keypoints: &[f32], start: [f32; 2], end: [f32; 2], radius_m: f64, half_width_m: f64) -> Vec<f32> {
    let (dx, dy) = (end[0] - start[0], end[1] - start[1]);
    let length = dx.hypot(dy).max(1e-9);
    let (dir, perp) = ([dx / length, dy / length], [-dy / length, dx / length]);
    let r = radius_m + 0.005;
    let contact = keypoints
        .chunks_exact(3)
        .filter_map(|p| {
            let q = [p[0] - start[0], p[1] - start[1]];
            let lat = q[0] * perp[0] + q[1] * perp[1];
            let along = q[0] * dir[0] + q[1] * dir[1];
            front_reach_m(f64::from(lat), r, half_width_m).map(|f| along - f as f32)
        })
        .filter(|&s| s >= -r as f32)
        .fold(f32::INFINITY, f32::min);
    let travel = if contact < length { length - contact.max(0.0) } else { 0.0 };
    let mut out = keypoints.to_vec();
    for p in out.chunks_exact_mut(3) {
        p[0] += dir[0] * travel;
        p[1] += dir[1] * travel;
    }
    out
}

fn errors(pred: &[f32], truth: &[f32], out: &mut Vec<f64>) {
    out.extend(
        pred.chunks_exact(3)
            .zip(truth.chunks_exact(3))
            .map(|(a, b)| f64::from((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()),
    );
}

/// [`errors`] of the keypoints whose true motion from `start` to `truth` exceeds 5 mm.
fn errors_where_moved(pred: &[f32], start: &[f32], truth: &[f32], out: &mut Vec<f64>) {
    for ((a, b), c) in pred.chunks_exact(3).zip(truth.chunks_exact(3)).zip(start.chunks_exact(3)) {
        let travel = ((b[0] - c[0]).powi(2) + (b[1] - c[1]).powi(2) + (b[2] - c[2]).powi(2)).sqrt();
        if travel > 0.005 {
            errors(a, b, out);
        }
    }
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), AnyError> {
    let s = Settings::from_args()?;
    let t_all = Instant::now();
    std::fs::create_dir_all(&s.data_dir)?;
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    println!("CPU: {cpu}, {} rayon threads; settings {s:?}", rayon::current_num_threads());

    let net = if s.no_train {
        checkpoint::load(&s.model)?
    } else {
        let t_gen = Instant::now();
        let data_path = s.data_dir.join("dataset.safetensors");
        let data = if s.reuse_data && data_path.exists() {
            Dataset::load(&data_path)?
        } else {
            let samples = generate_many(s.seed_base, s.train, s.push_m, s.categories())?;
            let mut manifest = String::from("# seed category start_x start_y end_x end_y (m)\n");
            for x in &samples {
                let _ = writeln!(
                    manifest,
                    "{} {} {:.4} {:.4} {:.4} {:.4}",
                    x.sequence.seed,
                    x.category.name(),
                    x.push.start[0],
                    x.push.start[1],
                    x.push.end[0],
                    x.push.end[1]
                );
            }
            let data = Dataset::new(samples.into_iter().map(|x| x.sequence).collect())?;
            data.save(&data_path)?;
            std::fs::write(s.data_dir.join("manifest.txt"), manifest)?;
            data
        };
        let gen_s = t_gen.elapsed().as_secs_f64();
        // Sequences where the object tips, flips, falls off the table or
        // spins fast (most of the t_block's) are dropped: a few keypoints moving 5–25× a sub-step dominate a squared
        // loss (measured: with them the training loss stayed 3× the
        // validation loss and the model plateaued at 2–3 cm).
        let total = data.sequences().len();
        let data = Dataset::new(
            data.sequences().iter().filter(|q| is_planar_push(q, s.max_step_m)).take(s.limit).cloned().collect(),
        )?;
        println!(
            "kept {} of {total} sequences (the rest tipped, flipped, fell or spun fast: a keypoint moved > {} m or > {MAX_STEP_DZ_M} m in z in one sub-step)",
            data.sequences().len(),
            s.max_step_m
        );
        let frames: usize = data.sequences().iter().map(Sequence::num_frames).sum();
        println!(
            "data: {} sequences ({} requested), {frames} frames, {} bytes -> {}; generated in {gen_s:.1} s",
            data.sequences().len(),
            s.train,
            std::fs::metadata(&data_path)?.len(),
            data_path.display()
        );
        let config = NetworkConfig {
            hidden: s.hidden,
            mlp_layers: 2,
            propagation_steps: s.propagation,
            graph: GraphParams {
                radius: s.radius,
                max_neighbors: 10,
                displacement_scale: 0.02,
                pusher: pusher_shape(s.debris),
                max_pusher_neighbors: s.pusher_neighbors,
                instance_roots: s.roots,
                frame: s.frame,
            },
            threads: 0,
            head: s.head,
        };
        let mut net = match &s.init {
            Some(path) => checkpoint::load(path)?,
            None => PropNet::new(config, s.seed)?,
        };
        let params = TrainParams {
            epochs: s.epochs,
            batch_size: s.batch,
            learning_rate: s.lr,
            lr_decay: s.lr_decay,
            patience: s.patience,
            rollout_steps: s.rollout,
            progress: Progress::Bar,
            augment_yaw: s.augment,
            augment_mirror: s.mirror,
            seed: s.seed,
            validation_steps: s.validation_steps,
            weight_average: s.weight_average,
            adam: AdamParams { weight_decay: s.weight_decay, ..AdamParams::default() },
            loss: if s.huber_mm > 0.0 {
                PointLoss::PseudoHuber { delta: s.huber_mm / (1000.0 * net.config().graph.displacement_scale) }
            } else {
                PointLoss::Squared
            },
            ..TrainParams::default()
        };
        let t_train = Instant::now();
        let report = d3fields_mppi::train(&mut net, &data, &params)?;
        let train_s = t_train.elapsed().as_secs_f64();
        if std::env::var_os("TRAIN_DYNAMICS_DEBUG").is_some() {
            eprintln!(
                "train loss per epoch {:?}\nvalidation loss per epoch {:?}",
                report.train_loss, report.validation_loss
            );
        }
        println!(
            "training: {} epochs in {train_s:.1} s ({:.2} s/epoch); best epoch {} validation loss {:.4} (no motion {:.4}); last train loss {:.4}",
            report.train_loss.len(),
            train_s / report.train_loss.len().max(1) as f64,
            report.best_epoch + 1,
            report.best_validation_loss,
            report.baseline_validation_loss,
            report.train_loss.last().copied().unwrap_or(f32::NAN)
        );
        if let Some(dir) = s.model.parent() {
            std::fs::create_dir_all(dir)?;
        }
        checkpoint::save(&net, &s.model)?;
        println!(
            "model: {} ({} parameters, {} bytes)",
            s.model.display(),
            net.num_params(),
            std::fs::metadata(&s.model)?.len()
        );
        net
    };

    // Held-out pushes on unseen instances.
    let t_eval = Instant::now();
    let tests = generate_many(s.test_seed_base, s.test * s.categories().len(), HELD_OUT_PUSH_M, s.categories())?;
    println!(
        "held-out: {} pushes of 10 cm (seeds from {}), generated in {:.1} s",
        tests.len(),
        s.test_seed_base,
        t_eval.elapsed().as_secs_f64()
    );
    println!();
    println!("median keypoint error after the full 10 cm push (mm), pooled over the held-out pushes' keypoints:");
    let floor_head = if s.sensitivity_mm > 0.0 {
        format!(" simulator, push {} mm sideways |", s.sensitivity_mm)
    } else {
        String::new()
    };
    println!(
        "| category | pushes | learned | learned + rigid projection | no motion | rigid touch | learned, planar pushes (count) |{floor_head}"
    );
    println!("|---|---|---|---|---|---|---|{}", if s.sensitivity_mm > 0.0 { "---|" } else { "" });
    for &category in s.categories() {
        let mut e = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
        // The learned errors of the pushes that pass the training filter
        // (`is_planar_push`): a tip, flip or fast spin is a push of a kind
        // the model never trained on.
        let (mut planar, mut planar_count) = (Vec::new(), 0);
        // Debris: the errors of the keypoints that truly moved more than 5 mm
        // (learned, no motion, each touched piece moves).
        let mut moved = [Vec::new(), Vec::new(), Vec::new()];
        let mut count = 0;
        for t in tests.iter().filter(|t| t.category == category) {
            count += 1;
            let seq = &t.sequence;
            let (x0, xf) = (seq.frame(0), seq.frame(seq.num_frames() - 1));
            let push = d3fields_mppi::Push {
                start: [t.push.start[0] as f32, t.push.start[1] as f32],
                end: [t.push.end[0] as f32, t.push.end[1] as f32],
            };
            for (slot, rigid) in [(0, RigidProjection::None), (1, RigidProjection::PerInstance)] {
                let params = NetPushParams {
                    step_length: SUBSTEP_M as f32,
                    pusher_height: PUSHER_Z,
                    rigid,
                    ..NetPushParams::default()
                };
                let dynamics = PushDynamics::new(net.clone(), seq.instance_ids.clone(), params)?;
                let mut ws = dynamics.workspace(1);
                let mut x = x0.to_vec();
                dynamics.apply(&mut ws, &mut x, &push)?;
                errors(&x, xf, &mut e[slot]);
                if slot == 0 && is_planar_push(seq, s.max_step_m) {
                    planar_count += 1;
                    errors(&x, xf, &mut planar);
                }
                if slot == 0 && s.debris {
                    errors_where_moved(&x, x0, xf, &mut moved[0]);
                }
                if slot == 0 && std::env::var_os("TRAIN_DYNAMICS_DEBUG").is_some() {
                    // Centroid travel: predicted, true, rigid touch (mm), and the
                    // frame-by-frame centroid error of the learned rollout.
                    let c = |v: &[f32]| {
                        let n = (v.len() / 3) as f32;
                        [0, 1].map(|d| v.chunks_exact(3).map(|p| p[d]).sum::<f32>() / n)
                    };
                    let (c0, cp, cf, cr) = (
                        c(x0),
                        c(&x),
                        c(xf),
                        c(&rigid_touch(
                            x0,
                            push.start,
                            push.end,
                            pusher_radius_m(s.debris),
                            pusher_half_width_m(s.debris),
                        )),
                    );
                    let len = |a: [f32; 2]| 1000.0 * (a[0] - c0[0]).hypot(a[1] - c0[1]);
                    // The turn about the table normal that best maps x0 onto v
                    // (2D Procrustes about the centroids), degrees.
                    let turn = |v: &[f32]| {
                        let (ca, cb) = (c(x0), c(v));
                        let (mut cross, mut dot) = (0.0f64, 0.0f64);
                        for (a, b) in x0.chunks_exact(3).zip(v.chunks_exact(3)) {
                            let (ax, ay, bx, by) = (a[0] - ca[0], a[1] - ca[1], b[0] - cb[0], b[1] - cb[1]);
                            cross += f64::from(ax * by - ay * bx);
                            dot += f64::from(ax * bx + ay * by);
                        }
                        cross.atan2(dot).to_degrees()
                    };
                    eprintln!(
                        "{} seed {}: centroid travel learned {:.1} true {:.1} rigid touch {:.1}; learned centroid error {:.1} mm; turn learned {:.1} true {:.1} deg",
                        category.name(),
                        seq.seed,
                        len(cp),
                        len(cf),
                        len(cr),
                        1000.0 * (cp[0] - cf[0]).hypot(cp[1] - cf[1]),
                        turn(&x),
                        turn(xf)
                    );
                }
            }
            errors(x0, xf, &mut e[2]);
            // Debris pieces move independently: each keypoint is its own "object".
            let touched: Vec<f32> = if s.debris {
                x0.chunks_exact(3)
                    .flat_map(|p| {
                        rigid_touch(p, push.start, push.end, pusher_radius_m(s.debris), pusher_half_width_m(s.debris))
                    })
                    .collect()
            } else {
                rigid_touch(x0, push.start, push.end, pusher_radius_m(s.debris), pusher_half_width_m(s.debris))
            };
            errors(&touched, xf, &mut e[3]);
            if s.debris {
                errors_where_moved(x0, x0, xf, &mut moved[1]);
                errors_where_moved(&touched, x0, xf, &mut moved[2]);
            }
        }
        if s.debris {
            let mean: Vec<f64> = e.iter().map(|v| 1000.0 * v.iter().sum::<f64>() / v.len().max(1) as f64).collect();
            println!(
                "(debris, mean instead of median: learned {:.1}, no motion {:.1}, each touched piece moves {:.1} mm)",
                mean[0], mean[2], mean[3]
            );
            let m: Vec<f64> = moved.iter_mut().map(|v| 1000.0 * median(v)).collect();
            println!(
                "(debris, the {} keypoints that moved > 5 mm, median: learned {:.1}, no motion {:.1}, each touched piece moves {:.1} mm)",
                moved[0].len(),
                m[0],
                m[1],
                m[2]
            );
        }
        let m: Vec<f64> = e.iter_mut().map(|v| 1000.0 * median(v)).collect();
        let floor = if s.sensitivity_mm > 0.0 {
            format!(" {:.1} |", 1000.0 * sensitivity(&tests, category, s.sensitivity_mm / 1000.0)?)
        } else {
            String::new()
        };
        println!(
            "| {} | {count} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} ({planar_count}) |{floor}",
            category.name(),
            m[0],
            m[1],
            m[2],
            m[3],
            1000.0 * median(&mut planar)
        );
    }
    println!();
    println!("evaluation {:.1} s; total {:.1} s", t_eval.elapsed().as_secs_f64(), t_all.elapsed().as_secs_f64());
    Ok(())
}
