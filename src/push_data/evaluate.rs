//! Held-out evaluation: the learned dynamics rolled out sub-step by sub-step
//! against the simulator, next to the no-motion and rigid-touch baselines.

use d3fields_mppi::{BatchDynamics, PropNet, PushAction, PushDynamics, RigidProjection, RolloutParams};
use rayon::prelude::*;
use sim_rapier::Category;

use super::baseline::{rigid_touch, rigid_touch_each};
use super::filter::PlanarFilter;
use super::generate::{PUSHER_Z_M, PushSample, SUBSTEP_M, generate_push};
use super::pusher::PusherKind;
use crate::error::{Error, Result};

/// Length of the held-out evaluation pushes (m).
pub const HELD_OUT_PUSH_M: f64 = 0.10;
/// A keypoint counts as moved when its true travel exceeds this (m).
pub const MOVED_M: f32 = 0.005;

/// Appends the Euclidean distance `‖a_k − b_k‖` (m) of each keypoint pair of
/// `pred` and `truth` (`N × 3` each) to `out`.
pub fn keypoint_errors_m(pred: &[f32], truth: &[f32], out: &mut Vec<f64>) {
    out.extend(
        pred.chunks_exact(3)
            .zip(truth.chunks_exact(3))
            .map(|(a, b)| f64::from((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()),
    );
}

/// [`keypoint_errors_m`] of the keypoints whose true motion from `start` to
/// `truth` exceeds [`MOVED_M`].
pub fn keypoint_errors_where_moved_m(pred: &[f32], start: &[f32], truth: &[f32], out: &mut Vec<f64>) {
    for ((a, b), c) in pred.chunks_exact(3).zip(truth.chunks_exact(3)).zip(start.chunks_exact(3)) {
        let travel = ((b[0] - c[0]).powi(2) + (b[1] - c[1]).powi(2) + (b[2] - c[2]).powi(2)).sqrt();
        if travel > MOVED_M {
            keypoint_errors_m(a, b, out);
        }
    }
}

/// The upper median `v[⌊n/2⌋]` of `v` after sorting it in place; NaN when empty.
pub fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The planar centroid `(x̄, ȳ)` of keypoints `v` (`N × 3`, m); NaN when empty.
pub fn centroid_xy(v: &[f32]) -> [f32; 2] {
    let n = (v.len() / 3) as f32;
    [0, 1].map(|d| v.chunks_exact(3).map(|p| p[d]).sum::<f32>() / n)
}

/// The turn about the table normal that best maps keypoints `from` onto `to`
/// (2D Procrustes about the centroids), degrees: `atan2(Σ a × b, Σ a · b)`
/// over the centred planar pairs `(a, b)`.
pub fn planar_turn_deg(from: &[f32], to: &[f32]) -> f64 {
    let (ca, cb) = (centroid_xy(from), centroid_xy(to));
    let (mut cross, mut dot) = (0.0f64, 0.0f64);
    for (a, b) in from.chunks_exact(3).zip(to.chunks_exact(3)) {
        let (ax, ay, bx, by) = (a[0] - ca[0], a[1] - ca[1], b[0] - cb[0], b[1] - cb[1]);
        cross += f64::from(ax * by - ay * bx);
        dot += f64::from(ax * bx + ay * by);
    }
    cross.atan2(dot).to_degrees()
}

/// Checks that `sample`'s sequence holds at least one frame of
/// `F × N × 3` keypoints and `F × 3` pusher positions.
fn check_sample(sample: &PushSample) -> Result<()> {
    let seq = &sample.sequence;
    let f = seq.num_frames();
    if f == 0 || seq.pusher.len() != 3 * f || seq.keypoints.len() != 3 * f * seq.num_points() {
        return Err(Error::InvalidArgument {
            argument: "tests",
            reason: format!("sequence of seed {} is not F × N × 3 keypoints with F ≥ 1", seq.seed),
        });
    }
    Ok(())
}

/// The push of `sample` in the dynamics model's `f32` form.
pub fn rollout_push(sample: &PushSample) -> PushAction {
    let p = &sample.push;
    PushAction { start: [p.start[0] as f32, p.start[1] as f32], end: [p.end[0] as f32, p.end[1] as f32] }
}

/// The keypoints after `sample`'s push as `net` predicts them, rolled out from
/// the first frame in sub-steps of [`SUBSTEP_M`] with the pusher at
/// [`PUSHER_Z_M`], each sub-step's prediction optionally projected onto a
/// rigid motion per instance (`rigid`).
pub fn predict_final(net: &PropNet, sample: &PushSample, rigid: RigidProjection) -> Result<Vec<f32>> {
    check_sample(sample)?;
    let seq = &sample.sequence;
    let params =
        RolloutParams { step_length: SUBSTEP_M as f32, pusher_height: PUSHER_Z_M, rigid, ..RolloutParams::default() };
    let dynamics = PushDynamics::new(net.clone(), seq.instance_ids.clone(), params)?;
    let mut ws = dynamics.workspace(1);
    let mut x = seq.frame(0).to_vec();
    dynamics.apply(&mut ws, &mut x, &rollout_push(sample))?;
    Ok(x)
}

/// The keypoint errors (m) of one category's held-out pushes after the full
/// push, pooled over the pushes' keypoints in push order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CategoryErrors {
    /// The number of held-out pushes of the category.
    pub pushes: usize,
    /// The learned model ([`RigidProjection::None`]).
    pub learned: Vec<f64>,
    /// The learned model, each sub-step projected on a rigid motion per
    /// instance ([`RigidProjection::PerInstance`]).
    pub learned_rigid: Vec<f64>,
    /// The no-motion baseline: the first frame as the prediction.
    pub no_motion: Vec<f64>,
    /// The rigid-touch baseline ([`rigid_touch`]; for debris
    /// [`rigid_touch_each`]).
    pub rigid_touch: Vec<f64>,
    /// The learned model on the pushes the [`PlanarFilter`] keeps (a tip,
    /// flip or fast spin is a push of a kind the model never trained on).
    pub planar_learned: Vec<f64>,
    /// The number of pushes the filter keeps.
    pub planar_pushes: usize,
    /// Debris only: the learned model's errors of the keypoints that truly
    /// moved more than [`MOVED_M`].
    pub moved_learned: Vec<f64>,
    /// Debris only: the no-motion baseline's, on the same keypoints.
    pub moved_no_motion: Vec<f64>,
    /// Debris only: the rigid-touch baseline's, on the same keypoints.
    pub moved_rigid_touch: Vec<f64>,
    /// The learned model's final keypoints of each push, in order.
    pub predictions: Vec<Vec<f32>>,
}

/// Evaluates `net` on the held-out `tests` of `category`, in their order:
/// each push is rolled out with and without the rigid projection
/// ([`predict_final`]) and compared with the simulator's last frame, as are
/// the no-motion and rigid-touch baselines; `filter` picks the planar pushes.
/// Debris pieces move independently, so for [`Category::Debris`] each
/// keypoint is its own instance in the rigid-touch baseline and the errors of
/// the keypoints that moved are kept as well.
pub fn evaluate_category(
    net: &PropNet,
    tests: &[PushSample],
    category: Category,
    filter: &PlanarFilter,
) -> Result<CategoryErrors> {
    let debris = category == Category::Debris;
    let pusher = PusherKind::for_category(category);
    let mut e = CategoryErrors::default();
    for t in tests.iter().filter(|t| t.category == category) {
        check_sample(t)?;
        e.pushes += 1;
        let seq = &t.sequence;
        let (x0, xf) = (seq.frame(0), seq.frame(seq.num_frames() - 1));
        let learned = predict_final(net, t, RigidProjection::None)?;
        keypoint_errors_m(&learned, xf, &mut e.learned);
        if filter.is_planar(seq) {
            e.planar_pushes += 1;
            keypoint_errors_m(&learned, xf, &mut e.planar_learned);
        }
        if debris {
            keypoint_errors_where_moved_m(&learned, x0, xf, &mut e.moved_learned);
        }
        let learned_rigid = predict_final(net, t, RigidProjection::PerInstance)?;
        keypoint_errors_m(&learned_rigid, xf, &mut e.learned_rigid);
        keypoint_errors_m(x0, xf, &mut e.no_motion);
        let push = rollout_push(t);
        let touched = if debris { rigid_touch_each(x0, &push, pusher) } else { rigid_touch(x0, &push, pusher) };
        keypoint_errors_m(&touched, xf, &mut e.rigid_touch);
        if debris {
            keypoint_errors_where_moved_m(x0, x0, xf, &mut e.moved_no_motion);
            keypoint_errors_where_moved_m(&touched, x0, xf, &mut e.moved_rigid_touch);
        }
        e.predictions.push(learned);
    }
    Ok(e)
}

/// `1000 · Σ v / max(n, 1)`: the mean of errors `v` (m) in mm.
fn mean_mm(v: &[f64]) -> f64 {
    1000.0 * v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// `1000 ·` [`median`] of a copy of `v` (m), in mm.
fn median_mm(v: &[f64]) -> f64 {
    1000.0 * median(&mut v.to_vec())
}

/// The held-out table's row of one category (mm).
#[derive(Clone, Debug, PartialEq)]
pub struct CategorySummary {
    /// The number of held-out pushes.
    pub pushes: usize,
    /// The learned model's median keypoint error.
    pub learned_mm: f64,
    /// With the rigid projection.
    pub learned_rigid_mm: f64,
    /// The no-motion baseline's.
    pub no_motion_mm: f64,
    /// The rigid-touch baseline's.
    pub rigid_touch_mm: f64,
    /// The learned model's on the planar pushes.
    pub planar_learned_mm: f64,
    /// The number of planar pushes.
    pub planar_pushes: usize,
}

/// The debris lines under a category's row (mm).
#[derive(Clone, Debug, PartialEq)]
pub struct DebrisSummary {
    /// The learned model's mean keypoint error.
    pub mean_learned_mm: f64,
    /// The no-motion baseline's mean.
    pub mean_no_motion_mm: f64,
    /// The rigid-touch baseline's mean.
    pub mean_rigid_touch_mm: f64,
    /// The number of keypoints that moved more than [`MOVED_M`].
    pub moved_keypoints: usize,
    /// The learned model's median error on those.
    pub moved_learned_mm: f64,
    /// The no-motion baseline's median error on those.
    pub moved_no_motion_mm: f64,
    /// The rigid-touch baseline's median error on those.
    pub moved_rigid_touch_mm: f64,
}

impl CategoryErrors {
    /// The medians of the pooled errors, in mm.
    pub fn summary(&self) -> CategorySummary {
        CategorySummary {
            pushes: self.pushes,
            learned_mm: median_mm(&self.learned),
            learned_rigid_mm: median_mm(&self.learned_rigid),
            no_motion_mm: median_mm(&self.no_motion),
            rigid_touch_mm: median_mm(&self.rigid_touch),
            planar_learned_mm: median_mm(&self.planar_learned),
            planar_pushes: self.planar_pushes,
        }
    }

    /// The means of the pooled errors and the medians of the moved
    /// keypoints' errors, in mm (meaningful for debris).
    pub fn debris_summary(&self) -> DebrisSummary {
        DebrisSummary {
            mean_learned_mm: mean_mm(&self.learned),
            mean_no_motion_mm: mean_mm(&self.no_motion),
            mean_rigid_touch_mm: mean_mm(&self.rigid_touch),
            moved_keypoints: self.moved_learned.len(),
            moved_learned_mm: median_mm(&self.moved_learned),
            moved_no_motion_mm: median_mm(&self.moved_no_motion),
            moved_rigid_touch_mm: median_mm(&self.moved_rigid_touch),
        }
    }
}

/// The simulator's own sensitivity (m): the median distance between each
/// keypoint after a held-out push of `category` and after the same push
/// moved `shift_m` sideways (both signs), pooled, the pushes simulated in
/// parallel: a floor for any predictor whose push or object pose is known
/// only to within `shift_m`. The pushes are [`HELD_OUT_PUSH_M`] long.
pub fn sensitivity_m(tests: &[PushSample], category: Category, shift_m: f64) -> Result<f64> {
    if !shift_m.is_finite() {
        return Err(Error::InvalidArgument { argument: "shift_m", reason: format!("{shift_m} is not finite") });
    }
    for t in tests.iter().filter(|t| t.category == category) {
        check_sample(t)?;
    }
    let jobs: Vec<(&PushSample, f64)> =
        tests.iter().filter(|t| t.category == category).flat_map(|t| [(t, shift_m), (t, -shift_m)]).collect();
    let finals: Vec<Option<(Vec<f32>, Vec<f32>)>> = jobs
        .par_iter()
        .map(|&(t, d)| -> Result<_> {
            let (dx, dy) = (t.push.end[0] - t.push.start[0], t.push.end[1] - t.push.start[1]);
            let len = dx.hypot(dy).max(1e-9);
            let (px, py) = (-dy / len * d, dx / len * d);
            let shifted = sim_rapier::Push::new(
                [t.push.start[0] + px, t.push.start[1] + py],
                [t.push.end[0] + px, t.push.end[1] + py],
            );
            let seq = &t.sequence;
            let last = seq.frame(seq.num_frames() - 1).to_vec();
            Ok(generate_push(seq.seed, t.category, HELD_OUT_PUSH_M, Some(shifted))?
                .sample
                .map(|o| (o.sequence.frame(o.sequence.num_frames() - 1).to_vec(), last)))
        })
        .collect::<Result<_>>()?;
    let mut e = Vec::new();
    for (a, b) in finals.iter().flatten() {
        keypoint_errors_m(a, b, &mut e);
    }
    Ok(median(&mut e))
}
