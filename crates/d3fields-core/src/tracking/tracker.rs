//! Tracking keypoints frame to frame by optimising a rigid increment per
//! instance (paper Sec. 3.3), or per-point offsets for granular/deformable
//! material.
//!
//! # Rigid mode
//! For keypoints `x_j` (previous frame) with centroid `c`, the increment
//! `(t, ω)` moves them to `x'_j = exp(ω)(x_j − c) + c + t` — a rotation about
//! the keypoints' centroid (the reference implementation rotates about the
//! world origin, which couples rotation with translation). It minimises
//!
//! ```text
//! L = w_f · mean_j ‖f(x'_j) − f_src,j‖₂ + w_d · mean_j |d(x'_j)| + w_r · (‖t‖ + ‖ω‖)
//! ```
//!
//! over the points the field sees (valid), with Adam on the analytic gradients
//! of [`Field::backward`] chained through the SO(3) exponential map
//! ([`crate::so3`]): `∂L/∂t = Σ_j g_j`, `∂L/∂ω = J_r(ω)ᵀ Σ_j [x_j − c]× Rᵀ g_j`.
//! The descriptor term pulls keypoints to the matching parts, the distance
//! term keeps them on the observed surface (both sides; the reference only
//! penalises free space).
//!
//! # Non-rigid mode
//! First the rigid increment as above (the bulk motion), then each keypoint
//! gets its own offset `δ_j`, `x'_j = x_j + δ_j`, optimised for the same data
//! terms plus a rigidity term `w_rigid · mean_(a,b) (‖x'_a − x'_b‖ − ℓ_ab)²`
//! over each point's k nearest neighbours (`ℓ_ab` their distance when the
//! track started), which preserves local distances, and the regulariser
//! `w_r · mean_j ‖δ_j‖`. Without the rigid stage, per-point Adam steps let
//! weakly constrained points wander along the surface.

use rayon::prelude::*;

use super::gram::{GramLoss, PointTerms};
use crate::adam::{Adam, AdamParams};
use crate::error::{Error, Result};
use crate::field::accumulate::Element;
use crate::field::{Field, Storage};
use crate::interrupt;
use crate::keypoints::Keypoints;
use crate::so3;

/// How keypoints may move between frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrackingMode {
    /// One rigid increment per instance.
    Rigid,
    /// Per-point offsets with a distance-preservation term.
    NonRigid {
        /// `w_rigid`.
        rigidity_weight: f32,
        /// Neighbours per point in the rigidity term.
        neighbours: usize,
        /// Initial learning rate of the per-point offsets, metres (decays
        /// like `lr`). Adam moves every coordinate by about this much per
        /// step whatever its gradient's size, so it bounds how far weakly
        /// constrained points wander; keep it well below `lr`.
        offset_lr: f32,
    },
}

/// Parameters of the tracker (defaults from the paper's reference code where
/// it has them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerParams {
    /// Adam's initial learning rate.
    pub lr: f32,
    /// Learning rate at the last iteration (exponential decay from `lr`;
    /// equal to `lr` for a constant rate).
    pub lr_final: f32,
    /// Adam iterations per frame.
    pub iterations: usize,
    /// `w_f`.
    pub descriptor_weight: f32,
    /// `w_d`.
    pub distance_weight: f32,
    /// `w_r`.
    pub regularizer_weight: f32,
    /// Rigid or non-rigid.
    pub mode: TrackingMode,
}

impl Default for TrackerParams {
    fn default() -> Self {
        Self {
            lr: 0.01,
            lr_final: 0.001,
            iterations: 100,
            descriptor_weight: 1.0,
            distance_weight: 100.0,
            regularizer_weight: 1.0,
            mode: TrackingMode::Rigid,
        }
    }
}

impl TrackerParams {
    /// An error naming the parameter unless the learning rates are positive
    /// and finite (`lr_final` may be 0: a constant rate), the weights finite
    /// and non-negative, and, in non-rigid mode, `rigidity_weight` finite and
    /// non-negative and `offset_lr` positive and finite.
    pub fn validate(&self) -> Result<()> {
        let invalid = |argument: &'static str, reason: String| {
            Err(Error::InvalidValue { location: String::new(), argument, reason })
        };
        let positive = |argument: &'static str, v: f32| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                invalid(argument, format!("must be positive and finite, got {v}"))
            }
        };
        let non_negative = |argument: &'static str, v: f32| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                invalid(argument, format!("must be finite and ≥ 0, got {v}"))
            }
        };
        positive("lr", self.lr)?;
        non_negative("lr_final", self.lr_final)?;
        non_negative("descriptor_weight", self.descriptor_weight)?;
        non_negative("distance_weight", self.distance_weight)?;
        non_negative("regularizer_weight", self.regularizer_weight)?;
        if let TrackingMode::NonRigid { rigidity_weight, offset_lr, .. } = self.mode {
            non_negative("rigidity_weight", rigidity_weight)?;
            positive("offset_lr", offset_lr)?;
        }
        Ok(())
    }
}

/// One tracked instance.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Instance channel.
    pub instance: usize,
    /// Current keypoints, world frame, metres.
    pub points_in_world: Vec<[f32; 3]>,
    /// The first frame's descriptors, `n × C`.
    pub source_descriptors: Vec<f32>,
    /// Rest lengths of neighbour pairs `(a, b, ‖x_a − x_b‖)` (non-rigid mode).
    edges: Vec<(usize, usize, f32)>,
}

/// What one frame of tracking did for one track.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackStep {
    /// Loss at the start and at the end of the frame's optimisation.
    pub loss_before: f32,
    /// Final loss.
    pub loss_after: f32,
    /// Fraction of keypoints the field saw at the end.
    pub valid_fraction: f32,
    /// The rigid increment `(t, ω)` applied (zero in non-rigid mode).
    pub translation_m: [f32; 3],
    /// Rotation vector of the increment, radians.
    pub rotation_rad: [f32; 3],
}

/// Tracks the keypoints of several instances through frames.
#[derive(Debug, Clone)]
pub struct Tracker {
    params: TrackerParams,
    tracks: Vec<Track>,
}

/// Buffers reused across iterations of one track's optimisation.
struct Workspace {
    moved: Vec<[f32; 3]>,
    point: Vec<PointTerms>,
    grad_x: Vec<[f32; 3]>,
}

impl Workspace {
    fn new(n: usize) -> Self {
        Self { moved: vec![[0.0; 3]; n], point: vec![PointTerms::default(); n], grad_x: vec![[0.0; 3]; n] }
    }
}

impl Tracker {
    /// An empty tracker.
    ///
    /// ```
    /// use d3fields_core::tracking::{Tracker, TrackerParams};
    /// let tracker = Tracker::new(TrackerParams::default());
    /// assert!(tracker.tracks().is_empty());
    /// ```
    pub fn new(params: TrackerParams) -> Self {
        Self { params, tracks: Vec::new() }
    }

    /// Starts tracking `keypoints` (their descriptors become the sources).
    /// Returns the track's index.
    pub fn add(&mut self, keypoints: Keypoints) -> Result<usize> {
        let n = keypoints.points_in_world.len();
        if n > 0 && keypoints.descriptors.len() == n * keypoints.channels {
            // One non-finite keypoint would make its whole track's loss NaN.
            keypoints.validate().map_err(|e| match e {
                Error::InvalidValue { location, argument, reason } => {
                    Error::InvalidValue { location, argument: "keypoints", reason: format!("{argument}: {reason}") }
                }
                e => e,
            })?;
        }
        if n == 0 || keypoints.descriptors.len() != n * keypoints.channels {
            return Err(Error::Shape {
                location: String::new(),
                argument: "keypoints",
                expected: format!("≥ 1 points with {n} × C descriptors"),
                actual: format!("{n} points, {} descriptor values", keypoints.descriptors.len()),
            });
        }
        let edges = match self.params.mode {
            TrackingMode::Rigid => Vec::new(),
            TrackingMode::NonRigid { neighbours, .. } => neighbour_edges(&keypoints.points_in_world, neighbours),
        };
        self.tracks.push(Track {
            instance: keypoints.instance,
            points_in_world: keypoints.points_in_world,
            source_descriptors: keypoints.descriptors,
            edges,
        });
        Ok(self.tracks.len() - 1)
    }

    /// The tracks.
    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    /// The parameters.
    pub fn params(&self) -> &TrackerParams {
        &self.params
    }

    /// Tracks every instance into the frame observed by `field`, updating
    /// the keypoints. Instances are optimised in parallel. The caller's
    /// interrupt flag ([`crate::interrupt`]) stops it between two Adam
    /// iterations with [`Error::Interrupted`]: tracks that had finished keep
    /// their new points, the others their old ones.
    pub fn step(&mut self, field: &Field) -> Result<Vec<TrackStep>> {
        self.params.validate()?;
        if let Some((i, t)) = self
            .tracks
            .iter()
            .enumerate()
            .find(|(_, t)| t.source_descriptors.len() != t.points_in_world.len() * field.channels())
        {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "field",
                reason: format!(
                    "has {} descriptor channels, but track {i}'s keypoints have {}",
                    field.channels(),
                    t.source_descriptors.len() / t.points_in_world.len().max(1)
                ),
            });
        }
        let params = self.params;
        let token = interrupt::token();
        self.tracks
            .par_iter_mut()
            .map(|t| interrupt::with_token(token.clone(), || track_one(field, &params, t)))
            .collect()
    }
}

/// Each point's `k` nearest neighbours as `(a, b, rest length)`, `a < b`, deduplicated.
fn neighbour_edges(points: &[[f32; 3]], k: usize) -> Vec<(usize, usize, f32)> {
    let dist = |a: &[f32; 3], b: &[f32; 3]| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f32>().sqrt();
    let mut edges = Vec::new();
    for (a, pa) in points.iter().enumerate() {
        let mut others: Vec<(f32, usize)> =
            points.iter().enumerate().filter(|(b, _)| *b != a).map(|(b, pb)| (dist(pa, pb), b)).collect();
        others.sort_by(|x, y| x.0.total_cmp(&y.0));
        for &(l, b) in others.iter().take(k) {
            edges.push((a.min(b), a.max(b), l));
        }
    }
    edges.sort_by_key(|e| (e.0, e.1));
    edges.dedup_by(|x, y| x.0 == y.0 && x.1 == y.1);
    edges
}

/// Which points the data terms average over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Average {
    /// The valid points only (the rigid loss, as in the paper).
    Valid,
    /// All points, an unobserved one costing what a point at the truncation
    /// distance with a zero descriptor costs (`w_f ‖f_src‖ + w_d μ`), so that
    /// per-point offsets cannot lower the loss by hiding points behind the
    /// surface.
    All,
}

/// Data terms `w_f · mean ‖f − f_src‖ + w_d · mean |d|` at `ws.moved`
/// (through the Gram form of [`super::gram`]), filling `ws.grad_x`.
/// Returns (loss, number of valid points).
fn data_terms<T: Element>(
    loss: &mut GramLoss<'_, T>,
    params: &TrackerParams,
    mu: f32,
    average: Average,
    ws: &mut Workspace,
) -> (f32, usize) {
    let n = ws.moved.len();
    let mut total_desc = 0.0f32;
    let mut total_d = 0.0f32;
    let mut n_valid = 0;
    for (j, (x, p)) in ws.moved.iter().zip(ws.point.iter_mut()).enumerate() {
        *p = loss.evaluate(j, *x);
        if p.valid {
            n_valid += 1;
            total_desc += p.descriptor_error;
            total_d += p.d.abs();
        } else if average == Average::All {
            total_desc += loss.source_norm(j);
            total_d += mu;
        }
    }
    let count = match average {
        Average::Valid => n_valid,
        Average::All => n,
    };
    if n_valid == 0 || count == 0 {
        ws.grad_x.fill([0.0; 3]);
        return (0.0, 0);
    }
    let (wf, wd) = (params.descriptor_weight / count as f32, params.distance_weight / count as f32);
    for (g, p) in ws.grad_x.iter_mut().zip(&ws.point) {
        *g = std::array::from_fn(|a| if p.valid { wf * p.grad_descriptor[a] + wd * p.grad_abs_d[a] } else { 0.0 });
    }
    (wf * total_desc + wd * total_d, n_valid)
}

fn norm3(v: [f32; 3]) -> f32 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// `w · v/‖v‖` (zero at zero): the gradient of `w‖v‖`.
fn norm_grad(v: [f32; 3], w: f32) -> [f32; 3] {
    let n = norm3(v);
    if n > 1e-12 { v.map(|x| w * x / n) } else { [0.0; 3] }
}

fn learning_rate(params: &TrackerParams, i: usize) -> f32 {
    if params.iterations <= 1 || params.lr_final <= 0.0 {
        return params.lr;
    }
    params.lr * (params.lr_final / params.lr).powf(i as f32 / (params.iterations - 1) as f32)
}

fn track_one(field: &Field, params: &TrackerParams, track: &mut Track) -> Result<TrackStep> {
    // The Gram cache reads the descriptor rows in their storage type.
    let source = track.source_descriptors.clone();
    match field.storage() {
        Storage::F32(data) => {
            track_with(&mut GramLoss::new(field, data, &source), field.params().mu as f32, params, track)
        }
        Storage::F16(data) => {
            track_with(&mut GramLoss::new(field, data, &source), field.params().mu as f32, params, track)
        }
    }
}

fn track_with<T: Element>(
    loss: &mut GramLoss<'_, T>,
    mu: f32,
    params: &TrackerParams,
    track: &mut Track,
) -> Result<TrackStep> {
    let mut ws = Workspace::new(track.points_in_world.len());
    match params.mode {
        TrackingMode::Rigid => track_rigid(loss, mu, params, track, &mut ws),
        TrackingMode::NonRigid { rigidity_weight, offset_lr, .. } => {
            let rigid = track_rigid(loss, mu, params, track, &mut ws)?;
            let offsets = TrackerParams { lr: offset_lr, lr_final: params.lr_final * offset_lr / params.lr, ..*params };
            let refined = track_non_rigid(loss, mu, &offsets, rigidity_weight, track, &mut ws)?;
            Ok(TrackStep {
                loss_before: rigid.loss_before,
                translation_m: rigid.translation_m,
                rotation_rad: rigid.rotation_rad,
                ..refined
            })
        }
    }
}

/// The rigid loss and its gradient in `(t, ω)` at `theta`; leaves the moved points in `ws.moved`.
fn rigid_loss<T: Element>(
    loss: &mut GramLoss<'_, T>,
    mu: f32,
    params: &TrackerParams,
    track: &Track,
    centroid: [f32; 3],
    theta: &[f32; 6],
    ws: &mut Workspace,
) -> (f32, usize, [f32; 6]) {
    let t = [theta[0], theta[1], theta[2]];
    let omega = [theta[3], theta[4], theta[5]];
    let r = so3::exp(omega);
    for (m, x) in ws.moved.iter_mut().zip(&track.points_in_world) {
        let y = [x[0] - centroid[0], x[1] - centroid[1], x[2] - centroid[2]];
        let ry = so3::apply(&r, y);
        *m = [ry[0] + centroid[0] + t[0], ry[1] + centroid[1] + t[1], ry[2] + centroid[2] + t[2]];
    }
    let (data, n_valid) = data_terms(loss, params, mu, Average::Valid, ws);
    let total = data + params.regularizer_weight * (norm3(t) + norm3(omega));
    let mut g_t = norm_grad(t, params.regularizer_weight);
    let mut sum_rot = [0.0f32; 3];
    for (g, x) in ws.grad_x.iter().zip(&track.points_in_world) {
        let y = [x[0] - centroid[0], x[1] - centroid[1], x[2] - centroid[2]];
        let rt_g = so3::apply_transpose(&r, *g);
        let yx = so3::apply(&so3::skew(y), rt_g);
        for k in 0..3 {
            g_t[k] += g[k];
            sum_rot[k] += yx[k];
        }
    }
    let g_w = so3::apply_transpose(&so3::right_jacobian(omega), sum_rot);
    let g_reg = norm_grad(omega, params.regularizer_weight);
    (total, n_valid, [g_t[0], g_t[1], g_t[2], g_w[0] + g_reg[0], g_w[1] + g_reg[1], g_w[2] + g_reg[2]])
}

fn track_rigid<T: Element>(
    gram: &mut GramLoss<'_, T>,
    mu: f32,
    params: &TrackerParams,
    track: &mut Track,
    ws: &mut Workspace,
) -> Result<TrackStep> {
    let n = track.points_in_world.len() as f32;
    let centroid: [f32; 3] = std::array::from_fn(|k| track.points_in_world.iter().map(|p| p[k]).sum::<f32>() / n);
    let mut theta = [0.0f32; 6];
    let mut adam = Adam::new(6, AdamParams::default());
    let mut best = (f32::INFINITY, theta, 0usize);
    let mut first = None;
    for i in 0..params.iterations.max(1) {
        interrupt::check()?;
        let (loss, n_valid, grad) = rigid_loss(gram, mu, params, track, centroid, &theta, ws);
        first.get_or_insert(loss);
        if n_valid > 0 && loss < best.0 {
            best = (loss, theta, n_valid);
        }
        adam.step(&mut theta, &grad, learning_rate(params, i))?;
    }
    // Keep the best increment seen (the last Adam step is not evaluated).
    let (loss, theta, n_valid) = best;
    if !loss.is_finite() {
        return Ok(TrackStep { valid_fraction: 0.0, ..TrackStep::default() });
    }
    let r = so3::exp([theta[3], theta[4], theta[5]]);
    for x in &mut track.points_in_world {
        let y = [x[0] - centroid[0], x[1] - centroid[1], x[2] - centroid[2]];
        let ry = so3::apply(&r, y);
        *x = std::array::from_fn(|k| ry[k] + centroid[k] + theta[k]);
    }
    Ok(TrackStep {
        loss_before: first.unwrap_or(loss),
        loss_after: loss,
        valid_fraction: n_valid as f32 / n,
        translation_m: [theta[0], theta[1], theta[2]],
        rotation_rad: [theta[3], theta[4], theta[5]],
    })
}

fn track_non_rigid<T: Element>(
    gram: &mut GramLoss<'_, T>,
    mu: f32,
    params: &TrackerParams,
    rigidity: f32,
    track: &mut Track,
    ws: &mut Workspace,
) -> Result<TrackStep> {
    let n = track.points_in_world.len();
    let mut delta = vec![0.0f32; 3 * n];
    let mut grad = vec![0.0f32; 3 * n];
    let mut adam = Adam::new(3 * n, AdamParams::default());
    let mut best = (f32::INFINITY, delta.clone(), 0usize);
    let mut first = None;
    let inv_e = 1.0 / track.edges.len().max(1) as f32;
    let inv_n = 1.0 / n as f32;
    for i in 0..params.iterations.max(1) {
        interrupt::check()?;
        for (j, (m, x)) in ws.moved.iter_mut().zip(&track.points_in_world).enumerate() {
            *m = std::array::from_fn(|k| x[k] + delta[3 * j + k]);
        }
        let (data, n_valid) = data_terms(gram, params, mu, Average::All, ws);
        let mut loss = data;
        for (j, g) in ws.grad_x.iter().enumerate() {
            let dj = [delta[3 * j], delta[3 * j + 1], delta[3 * j + 2]];
            loss += params.regularizer_weight * inv_n * norm3(dj);
            let gr = norm_grad(dj, params.regularizer_weight * inv_n);
            for k in 0..3 {
                grad[3 * j + k] = g[k] + gr[k];
            }
        }
        for &(a, b, rest) in &track.edges {
            let diff: [f32; 3] = std::array::from_fn(|k| ws.moved[a][k] - ws.moved[b][k]);
            let len = norm3(diff).max(1e-9);
            let e = len - rest;
            loss += rigidity * inv_e * e * e;
            let coef = 2.0 * rigidity * inv_e * e / len;
            for k in 0..3 {
                grad[3 * a + k] += coef * diff[k];
                grad[3 * b + k] -= coef * diff[k];
            }
        }
        first.get_or_insert(loss);
        if n_valid > 0 && loss < best.0 {
            best = (loss, delta.clone(), n_valid);
        }
        adam.step(&mut delta, &grad, learning_rate(params, i))?;
    }
    let (loss, delta, n_valid) = best;
    if !loss.is_finite() {
        return Ok(TrackStep::default());
    }
    for (j, x) in track.points_in_world.iter_mut().enumerate() {
        for k in 0..3 {
            x[k] += delta[3 * j + k];
        }
    }
    Ok(TrackStep {
        loss_before: first.unwrap_or(loss),
        loss_after: loss,
        valid_fraction: n_valid as f32 / n as f32,
        ..TrackStep::default()
    })
}
