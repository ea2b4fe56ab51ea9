//! Training the propagation network on push data: multi-step rollout loss with
//! backpropagation through time, minibatches, Adam with learning-rate decay, a
//! train/validation split by sequence, early stopping and a progress bar.
//!
//! **Loss.** For a window starting at frame `f`, the network is rolled out
//! `L` sub-steps from the recorded keypoints `x^0 = X_f`, feeding back its own
//! predictions (`x^{l+1} = x^l + Δx(x^l, pusher_{f+l} → pusher_{f+l+1})`), and
//!
//! `loss = 1/(L·3N) Σ_{l=1..L} Σ_i |x_i^l − X_{f+l,i}|² / s²`
//!
//! (`s` the displacement scale, so the loss is in units of one sub-step's
//! travel squared), averaged over the windows of a minibatch. With
//! [`PointLoss::PseudoHuber`] each keypoint's term is instead
//! `3 (√(|e|²/s² + δ²) − δ)` for its error `e`: quadratic below `δ·s`,
//! linear above, so the fit follows the typical outcome of a push rather
//! than the mean of its possible outcomes (the median keypoint error is
//! what the held-out evaluation reports). Gradients flow
//! through the predicted positions into later steps' edge inputs. The
//! *no-motion baseline* is the same loss for `x^l = X_f` (nothing moves).

use crate::error::{Error, Result};
use crate::frame::turn;
use crate::graph::{GraphBatch, GraphBuilder, GraphInput};
use crate::network::{Activations, PropNet, Record};
use crate::push_sequences::{PushSequences, Window};
use crate::weight_average::WeightAverage;
use d3fields_core::adam::{Adam, AdamParams};
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand::seq::SliceRandom;

/// Whether training shows a progress bar.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Progress {
    /// An indicatif bar with the epoch's losses.
    #[default]
    Bar,
    /// Nothing.
    Hidden,
}

/// The per-keypoint penalty of the rollout loss (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum PointLoss {
    /// `|e|² / s²`, the mean squared error.
    #[default]
    Squared,
    /// `3 (√(|e|²/s² + δ²) − δ)`: about `|e|²/(2δs²)·3` for `|e| ≪ δs`
    /// and `3|e|/s` for `|e| ≫ δs`; `delta` is δ in units of `s`.
    PseudoHuber {
        /// The error (in units of the displacement scale) where the
        /// penalty turns from quadratic to linear.
        delta: f32,
    },
}

impl PointLoss {
    /// Adds one keypoint's penalty for its error `e_m` (metres) to `sum`, in
    /// units of metres² (the caller divides by `s²` once); `s` is the
    /// displacement scale. The squared penalty adds coordinate by coordinate,
    /// as the first trainer did, so its sums are bit for bit the same.
    fn accumulate(self, e_m: [f64; 3], s: f64, sum: &mut f64) {
        match self {
            PointLoss::Squared => {
                for v in e_m {
                    *sum += v.powi(2);
                }
            }
            PointLoss::PseudoHuber { delta } => {
                // 3 s² (√(|e|²/s² + δ²) − δ).
                let d = f64::from(delta);
                *sum += 3.0 * s * s * (Self::huber_root(e_m, s, d) - d);
            }
        }
    }

    /// The gradient of [`Self::accumulate`]'s term with respect to `e_m`, in
    /// the same units.
    fn gradient(self, e_m: [f64; 3], s: f64) -> [f64; 3] {
        match self {
            PointLoss::Squared => e_m.map(|v| 2.0 * v),
            // 3 e / √(|e|²/s² + δ²).
            PointLoss::PseudoHuber { delta } => {
                let r = Self::huber_root(e_m, s, f64::from(delta));
                e_m.map(|v| 3.0 * v / r)
            }
        }
    }

    /// `√(|e|²/s² + δ²)`.
    fn huber_root(e_m: [f64; 3], s: f64, delta: f64) -> f64 {
        ((e_m[0] * e_m[0] + e_m[1] * e_m[1] + e_m[2] * e_m[2]) / (s * s) + delta * delta).sqrt()
    }

    fn check(self) -> Result<()> {
        match self {
            PointLoss::PseudoHuber { delta } if !(delta > 0.0 && delta.is_finite()) => Err(Error::InvalidParameter {
                name: "loss",
                reason: format!("PseudoHuber delta must be positive and finite, got {delta}"),
            }),
            _ => Ok(()),
        }
    }
}

/// Training parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainParams {
    /// Maximum epochs, default 100.
    pub epochs: usize,
    /// Windows per minibatch, default 16.
    pub batch_size: usize,
    /// Initial learning rate, default 1e-3.
    pub learning_rate: f32,
    /// Learning-rate factor per epoch, default 0.98.
    pub lr_decay: f32,
    /// Rollout length `L` of the loss, default 5 sub-steps.
    pub rollout_steps: usize,
    /// Rollout length of the validation loss, which picks the kept epoch
    /// and stops early; 0 (the default) = `rollout_steps`. A longer one
    /// than the training loss's selects on the error after several
    /// sub-steps, which a one-step loss tracks only loosely.
    pub validation_steps: usize,
    /// Fraction of sequences held out for validation, default 0.2.
    pub validation_fraction: f32,
    /// Stop after this many epochs without a better validation loss, default 10.
    pub patience: usize,
    /// Clip the gradient to this global norm (0 = no clipping), default 10.
    pub max_grad_norm: f32,
    /// Adam's other hyper-parameters.
    pub adam: AdamParams,
    /// Seed of the split and the shuffles.
    pub seed: u64,
    /// Progress display.
    pub progress: Progress,
    /// Rotate every training sequence by a fresh random yaw (about the world
    /// `z` axis) each epoch, default false. Pushes on a level table are
    /// invariant to it and the graph inputs to translation, so this multiplies
    /// the data. Validation uses the sequences as recorded.
    pub augment_yaw: bool,
    /// Mirror every training sequence, with probability ½ each epoch, in
    /// the vertical plane `x = 0` (keypoints and pusher `x ↦ −x`), default
    /// false. Coulomb friction on a level table is symmetric under a
    /// reflection, so a mirrored push of an object is the push of its
    /// mirror image (a left shoe becomes a right one). Validation uses the
    /// sequences as recorded.
    pub augment_mirror: bool,
    /// The per-keypoint penalty, default [`PointLoss::Squared`]; early
    /// stopping and the no-motion baseline use the same one.
    pub loss: PointLoss,
    /// Decay `β` of an exponential moving average of the weights
    /// ([`WeightAverage`]), updated after every step; validation evaluates
    /// and keeps the average instead of the live weights. 0 (the default)
    /// = no average.
    pub weight_average: f32,
}

impl Default for TrainParams {
    fn default() -> Self {
        Self {
            epochs: 100,
            batch_size: 16,
            learning_rate: 1e-3,
            lr_decay: 0.98,
            rollout_steps: 5,
            validation_steps: 0,
            validation_fraction: 0.2,
            patience: 10,
            max_grad_norm: 10.0,
            adam: AdamParams::default(),
            seed: 0,
            progress: Progress::Bar,
            augment_yaw: false,
            augment_mirror: false,
            loss: PointLoss::Squared,
            weight_average: 0.0,
        }
    }
}

/// What training did.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainReport {
    /// Mean training loss per epoch.
    pub train_loss: Vec<f32>,
    /// Validation loss per epoch.
    pub validation_loss: Vec<f32>,
    /// The epoch whose weights were kept (best validation loss).
    pub best_epoch: usize,
    /// Its validation loss.
    pub best_validation_loss: f32,
    /// The no-motion baseline on the validation windows.
    pub baseline_validation_loss: f32,
}

/// Buffers for [`rollout_loss`], reused between minibatches.
#[derive(Debug)]
pub struct RolloutWorkspace {
    builder: GraphBuilder,
    batches: Vec<GraphBatch>,
    acts: Vec<Activations>,
    states: Vec<Vec<f32>>,
    offsets: Vec<usize>,
    gx: Vec<f32>,
    d_out: Vec<f32>,
    d_pos: Vec<f32>,
}

impl RolloutWorkspace {
    /// Buffers for `net`.
    ///
    /// ```
    /// use d3fields_mppi::{NetworkConfig, PropNet, RolloutWorkspace};
    /// let net = PropNet::new(NetworkConfig::default(), 0)?;
    /// let _ws = RolloutWorkspace::new(&net)?;
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn new(net: &PropNet) -> Result<Self> {
        Ok(Self {
            builder: GraphBuilder::new(net.config().graph.clone())?,
            batches: Vec::new(),
            acts: Vec::new(),
            states: Vec::new(),
            offsets: Vec::new(),
            gx: Vec::new(),
            d_out: Vec::new(),
            d_pos: Vec::new(),
        })
    }
}

fn check_windows(data: &PushSequences, windows: &[Window], steps: usize) -> Result<()> {
    if steps == 0 {
        return Err(Error::InvalidParameter { name: "rollout_steps", reason: "must be at least 1".into() });
    }
    for w in windows {
        let ok = data.sequences().get(w.sequence).is_some_and(|s| w.frame + steps < s.num_frames());
        if !ok {
            return Err(Error::Dataset(format!("window {w:?} does not fit {steps} steps")));
        }
    }
    Ok(())
}

/// The multi-step rollout loss of the module docs over `windows` with the
/// per-keypoint penalty `loss`; when `grads` is given, adds `∂loss/∂θ` to it
/// (backpropagation through time).
pub fn rollout_loss(
    net: &PropNet,
    data: &PushSequences,
    windows: &[Window],
    steps: usize,
    loss: PointLoss,
    ws: &mut RolloutWorkspace,
    grads: Option<&mut [f32]>,
) -> Result<f32> {
    check_windows(data, windows, steps)?;
    loss.check()?;
    if windows.is_empty() {
        return Ok(0.0);
    }
    let seqs = data.sequences();
    ws.offsets.clear();
    let mut total = 0;
    for w in windows {
        ws.offsets.push(total);
        total += seqs[w.sequence].num_points() * 3;
    }
    ws.states.resize_with(steps + 1, Vec::new);
    ws.batches.resize_with(steps, GraphBatch::default);
    ws.acts.resize_with(steps, || Activations::new(Record::Training));
    ws.states[0].clear();
    for w in windows {
        ws.states[0].extend_from_slice(seqs[w.sequence].frame(w.frame));
    }
    let s = net.config().graph.displacement_scale;
    let norm = 1.0 / ((steps * total) as f64 * f64::from(s * s));
    let mut sum = 0.0f64;
    for l in 0..steps {
        let (done, rest) = ws.states.split_at_mut(l + 1);
        let (x, next) = (&done[l], &mut rest[0]);
        let batch = &mut ws.batches[l];
        GraphBuilder::clear(batch);
        for (wi, w) in windows.iter().enumerate() {
            let seq = &seqs[w.sequence];
            let (p0, p1) = (seq.pusher_at(w.frame + l), seq.pusher_at(w.frame + l + 1));
            let n3 = seq.num_points() * 3;
            let scene = GraphInput {
                objects: &x[ws.offsets[wi]..ws.offsets[wi] + n3],
                instance_ids: &seq.instance_ids,
                pusher: p0,
                pusher_displacement: [p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]],
            };
            ws.builder.push_scene(&scene, batch)?;
        }
        GraphBuilder::finish(batch);
        let out = net.forward(batch, &mut ws.acts[l])?;
        next.clear();
        next.extend_from_slice(x);
        for (wi, w) in windows.iter().enumerate() {
            let seq = &seqs[w.sequence];
            let n3 = seq.num_points() * 3;
            let first = batch.scene_start[wi] * 3;
            let off = ws.offsets[wi];
            let gt = seq.frame(w.frame + l + 1);
            for j in 0..n3 {
                next[off + j] += out[first + j];
            }
            for (p, g) in next[off..off + n3].chunks_exact(3).zip(gt.chunks_exact(3)) {
                loss.accumulate([0, 1, 2].map(|c| f64::from(p[c] - g[c])), f64::from(s), &mut sum);
            }
        }
    }
    let Some(grads) = grads else {
        return Ok((sum * norm) as f32);
    };
    ws.gx.clear();
    ws.gx.resize(total, 0.0);
    for l in (0..steps).rev() {
        let batch = &ws.batches[l];
        let n_nodes = batch.num_nodes();
        ws.d_out.clear();
        ws.d_out.resize(n_nodes * 3, 0.0);
        for (wi, w) in windows.iter().enumerate() {
            let seq = &seqs[w.sequence];
            let n3 = seq.num_points() * 3;
            let (off, first) = (ws.offsets[wi], batch.scene_start[wi] * 3);
            let gt = seq.frame(w.frame + l + 1);
            for j in (0..n3).step_by(3) {
                let e_m = [0, 1, 2].map(|c| f64::from(ws.states[l + 1][off + j + c] - gt[j + c]));
                let de = loss.gradient(e_m, f64::from(s));
                for c in 0..3 {
                    ws.gx[off + j + c] += (de[c] * norm) as f32;
                    ws.d_out[first + j + c] = ws.gx[off + j + c];
                }
            }
        }
        ws.d_pos.clear();
        ws.d_pos.resize(n_nodes * 3, 0.0);
        net.backward(batch, &mut ws.acts[l], &ws.d_out, grads, &mut ws.d_pos)?;
        for (wi, w) in windows.iter().enumerate() {
            let n3 = seqs[w.sequence].num_points() * 3;
            let (off, first) = (ws.offsets[wi], batch.scene_start[wi] * 3);
            for j in 0..n3 {
                ws.gx[off + j] += ws.d_pos[first + j];
            }
        }
    }
    Ok((sum * norm) as f32)
}

/// The no-motion baseline: the loss (with penalty `loss`) of predicting
/// that nothing moves.
pub fn no_motion_loss(
    data: &PushSequences,
    windows: &[Window],
    steps: usize,
    displacement_scale: f32,
    loss: PointLoss,
) -> Result<f32> {
    check_windows(data, windows, steps)?;
    loss.check()?;
    let s = f64::from(displacement_scale);
    let mut sum = 0.0f64;
    let mut count = 0usize;
    for w in windows {
        let seq = &data.sequences()[w.sequence];
        let x0 = seq.frame(w.frame);
        for l in 1..=steps {
            let mut window = 0.0f64;
            for (a, b) in seq.frame(w.frame + l).chunks_exact(3).zip(x0.chunks_exact(3)) {
                loss.accumulate([0, 1, 2].map(|c| f64::from(a[c] - b[c])), s, &mut window);
            }
            sum += window;
        }
        count += steps * x0.len();
    }
    Ok((sum / (count.max(1) as f64 * s.powi(2))) as f32)
}

/// The mean loss over `windows` in minibatches of `batch_size` (no gradients).
pub fn evaluate(
    net: &PropNet,
    data: &PushSequences,
    windows: &[Window],
    steps: usize,
    loss: PointLoss,
    batch_size: usize,
    ws: &mut RolloutWorkspace,
) -> Result<f32> {
    let mut sum = 0.0f64;
    for chunk in windows.chunks(batch_size.max(1)) {
        sum += f64::from(rollout_loss(net, data, chunk, steps, loss, ws, None)?) * chunk.len() as f64;
    }
    Ok((sum / windows.len().max(1) as f64) as f32)
}

/// Every sequence rotated by its own random yaw about the world `z` axis
/// (with `yaw`), then mirrored `x ↦ −x` with probability ½ (with
/// `mirror`); the draws are made only for the augmentations asked for, so
/// yaw alone draws what it always did.
fn augment(data: &PushSequences, yaw: bool, mirror: bool, rng: &mut rand_pcg::Pcg64Mcg) -> Result<PushSequences> {
    use rand::Rng;
    let rot = |v: &mut [f32], c: f32, s: f32| {
        for p in v.chunks_exact_mut(3) {
            [p[0], p[1]] = turn([p[0], p[1]], [c, s]);
        }
    };
    let flip = |v: &mut [f32]| v.iter_mut().step_by(3).for_each(|x| *x = -*x);
    let mut seqs = data.sequences().to_vec();
    for q in &mut seqs {
        if yaw {
            let a: f32 = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
            let (s, c) = a.sin_cos();
            rot(&mut q.keypoints, c, s);
            rot(&mut q.pusher, c, s);
        }
        if mirror && rng.random_bool(0.5) {
            flip(&mut q.keypoints);
            flip(&mut q.pusher);
        }
    }
    PushSequences::new(seqs)
}

/// Trains `net` on `data`; keeps the weights of the best validation epoch
/// (their moving average with [`TrainParams::weight_average`]).
pub fn train(net: &mut PropNet, data: &PushSequences, params: &TrainParams) -> Result<TrainReport> {
    let steps = params.rollout_steps;
    let (train_seq, val_seq) = data.split(params.validation_fraction, params.seed);
    let val_steps = if params.validation_steps == 0 { steps } else { params.validation_steps };
    let mut train_w = data.windows(&train_seq, steps);
    let mut val_w = data.windows(&val_seq, val_steps);
    if train_w.is_empty() {
        return Err(Error::Dataset(format!("no training window of {steps} steps")));
    }
    if val_w.is_empty() {
        val_w = data.windows(&train_seq, val_steps);
    }
    if val_w.is_empty() {
        return Err(Error::Dataset(format!("no validation window of {val_steps} steps")));
    }
    if params.batch_size == 0 || params.epochs == 0 {
        return Err(Error::InvalidParameter {
            name: "batch_size",
            reason: "batch_size and epochs must be at least 1".into(),
        });
    }
    if !(params.learning_rate > 0.0) || !params.learning_rate.is_finite() {
        return Err(Error::InvalidParameter { name: "learning_rate", reason: "must be positive".into() });
    }
    let decay = params.adam.weight_decay;
    if !(decay >= 0.0 && decay * params.learning_rate < 1.0) {
        return Err(Error::InvalidParameter {
            name: "adam.weight_decay",
            reason: format!("must be at least 0 with weight_decay · learning_rate below 1, got {decay}"),
        });
    }
    let scale = net.config().graph.displacement_scale;
    let baseline = no_motion_loss(data, &val_w, val_steps, scale, params.loss)?;
    let mut ws = RolloutWorkspace::new(net)?;
    let mut adam = Adam::new(net.num_params(), params.adam);
    let mut grads = vec![0.0f32; net.num_params()];
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(params.seed ^ 0x5eed);
    let bar = match params.progress {
        Progress::Bar => ProgressBar::new(params.epochs as u64),
        Progress::Hidden => ProgressBar::hidden(),
    };
    if let Ok(style) = ProgressStyle::with_template("{bar:30} {pos}/{len} epochs {msg}") {
        bar.set_style(style);
    }
    let mut report = TrainReport {
        train_loss: Vec::new(),
        validation_loss: Vec::new(),
        best_epoch: 0,
        best_validation_loss: f32::INFINITY,
        baseline_validation_loss: baseline,
    };
    let mut best = net.params().to_vec();
    // The average, and the live weights kept aside while validation runs on it.
    let mut average = if params.weight_average != 0.0 {
        Some((WeightAverage::new(net.params(), params.weight_average)?, net.params().to_vec()))
    } else {
        None
    };
    let mut since_best = 0;
    for epoch in 0..params.epochs {
        train_w.shuffle(&mut rng);
        let rotated;
        let train_data = if params.augment_yaw || params.augment_mirror {
            rotated = augment(data, params.augment_yaw, params.augment_mirror, &mut rng)?;
            &rotated
        } else {
            data
        };
        let lr = params.learning_rate * params.lr_decay.powi(epoch as i32);
        let mut sum = 0.0f64;
        for chunk in train_w.chunks(params.batch_size) {
            grads.fill(0.0);
            sum += f64::from(rollout_loss(net, train_data, chunk, steps, params.loss, &mut ws, Some(&mut grads))?)
                * chunk.len() as f64;
            if params.max_grad_norm > 0.0 {
                let norm = grads.iter().map(|g| f64::from(*g).powi(2)).sum::<f64>().sqrt() as f32;
                if norm > params.max_grad_norm {
                    let k = params.max_grad_norm / norm;
                    grads.iter_mut().for_each(|g| *g *= k);
                }
            }
            adam.step(net.params_mut(), &grads, lr)?;
            if let Some((avg, _)) = average.as_mut() {
                avg.update(net.params())?;
            }
        }
        let train_loss = (sum / train_w.len() as f64) as f32;
        if let Some((avg, live)) = average.as_mut() {
            live.copy_from_slice(net.params());
            net.params_mut().copy_from_slice(avg.average());
        }
        let val = evaluate(net, data, &val_w, val_steps, params.loss, params.batch_size, &mut ws)?;
        report.train_loss.push(train_loss);
        report.validation_loss.push(val);
        bar.set_message(format!("train {train_loss:.4} val {val:.4} (no motion {baseline:.4})"));
        bar.inc(1);
        if val < report.best_validation_loss {
            report.best_validation_loss = val;
            report.best_epoch = epoch;
            best.copy_from_slice(net.params());
            since_best = 0;
        } else {
            since_best += 1;
        }
        if let Some((_, live)) = &average {
            net.params_mut().copy_from_slice(live);
        }
        if since_best >= params.patience.max(1) {
            break;
        }
        if !val.is_finite() {
            break;
        }
    }
    bar.finish_and_clear();
    net.params_mut().copy_from_slice(&best);
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::push_sequences::Sequence;
    use rand::SeedableRng;

    fn data() -> PushSequences {
        let seqs = (0..64)
            .map(|k| {
                let x = k as f32 * 0.01;
                Sequence {
                    instance_ids: vec![0, 0],
                    keypoints: vec![x, 0.1, 0.2, x + 0.3, 0.4, 0.5, x, 0.1, 0.2, x + 0.3, 0.4, 0.5],
                    pusher: vec![0.6, 0.7, 0.0, 0.65, 0.7, 0.0],
                    seed: k,
                }
            })
            .collect();
        PushSequences::new(seqs).expect("data")
    }

    /// Mirroring negates `x` (keypoints and pusher) of about half the
    /// sequences and keeps every other coordinate; with both
    /// augmentations, every sequence is a turned copy of the recorded one
    /// or of its mirror image (distances and heights kept).
    #[test]
    fn augmentations_mirror_about_half_and_keep_shapes() {
        let data = data();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let mirrored = augment(&data, false, true, &mut rng).expect("augment");
        let mut flipped = 0;
        for (a, b) in data.sequences().iter().zip(mirrored.sequences()) {
            let all: Vec<f32> = a.keypoints.iter().chain(&a.pusher).copied().collect();
            let got: Vec<f32> = b.keypoints.iter().chain(&b.pusher).copied().collect();
            let is_flipped = got[3] == -all[3];
            flipped += usize::from(is_flipped);
            for (i, (x, y)) in all.iter().zip(&got).enumerate() {
                let want = if i % 3 == 0 && is_flipped { -x } else { *x };
                assert_eq!(*y, want, "coordinate {i}");
            }
        }
        assert!((20..=44).contains(&flipped), "{flipped} of 64 mirrored");
        let both = augment(&data, true, true, &mut rng).expect("augment");
        for (a, b) in data.sequences().iter().zip(both.sequences()) {
            let pa: Vec<&[f32]> = a.keypoints.chunks_exact(3).chain(a.pusher.chunks_exact(3)).collect();
            let pb: Vec<&[f32]> = b.keypoints.chunks_exact(3).chain(b.pusher.chunks_exact(3)).collect();
            for i in 0..pa.len() {
                assert!((pa[i][2] - pb[i][2]).abs() < 1e-6, "height");
                for j in 0..i {
                    let d = |p: &[&[f32]]| ((p[i][0] - p[j][0]).powi(2) + (p[i][1] - p[j][1]).powi(2)).sqrt();
                    assert!((d(&pa) - d(&pb)).abs() < 1e-5, "planar distance {i}-{j}");
                }
            }
        }
    }
}
