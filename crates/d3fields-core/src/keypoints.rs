//! Sampling keypoints on an instance's observed surface (the first frame of
//! tracking, paper Sec. 3.3).
//!
//! 1. A coarse grid over the given bounds keeps the nodes that are valid,
//!    within one coarse step of the surface and whose normalised instance
//!    probability `p_m / Σ p` exceeds half the threshold.
//! 2. Each kept node is refined on a fine sub-grid of its cell; points with
//!    `|d| < max_abs_d_m`, valid, and `p_m / Σ p > min_instance_probability`
//!    are candidates. This never brute-forces a fine grid over the workspace.
//! 3. Farthest-point sampling (seeded first point) picks `count` of them, and
//!    their descriptors are read from the field.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::field::{Field, QueryOutputs};
use crate::grid::Grid;
use crate::grid::MAX_DENSE_NODES;

/// Parameters of [`sample_keypoints`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeypointParams {
    /// Number of keypoints n.
    pub count: usize,
    /// Largest |d| of a candidate, metres.
    pub max_abs_d_m: f32,
    /// Smallest normalised instance probability of a candidate.
    pub min_instance_probability: f32,
    /// Coarse grid step, metres.
    pub coarse_step_m: f32,
    /// Fine grid step inside kept coarse cells, metres.
    pub fine_step_m: f32,
    /// Seed of the first farthest-point-sampling pick.
    pub seed: u64,
}

impl Default for KeypointParams {
    fn default() -> Self {
        Self {
            count: 100,
            max_abs_d_m: 0.005,
            min_instance_probability: 0.6,
            coarse_step_m: 0.01,
            fine_step_m: 0.0025,
            seed: 0,
        }
    }
}

impl KeypointParams {
    /// An error naming the parameter unless `count ≥ 1`, `max_abs_d_m` is
    /// positive and finite, `min_instance_probability` is in `[0, 1)`, and
    /// `0 < fine_step_m ≤ coarse_step_m` (both finite).
    pub fn validate(&self) -> Result<()> {
        let invalid = |argument: &'static str, reason: String| {
            Err(Error::InvalidValue { location: String::new(), argument, reason })
        };
        if self.count == 0 {
            return invalid("count", "must be at least 1".into());
        }
        if !(self.max_abs_d_m.is_finite() && self.max_abs_d_m > 0.0) {
            return invalid("max_abs_d_m", format!("must be positive and finite, got {}", self.max_abs_d_m));
        }
        if !(self.min_instance_probability.is_finite() && (0.0..1.0).contains(&self.min_instance_probability)) {
            return invalid(
                "min_instance_probability",
                format!("must be in [0, 1), got {}", self.min_instance_probability),
            );
        }
        if !(self.coarse_step_m.is_finite() && self.coarse_step_m > 0.0) {
            return invalid("coarse_step_m", format!("must be positive and finite, got {}", self.coarse_step_m));
        }
        if !(self.fine_step_m.is_finite() && self.fine_step_m > 0.0 && self.fine_step_m <= self.coarse_step_m) {
            return invalid(
                "fine_step_m",
                format!("must be in (0, coarse_step_m = {}], got {}", self.coarse_step_m, self.fine_step_m),
            );
        }
        Ok(())
    }
}

/// Keypoints of one instance and their descriptors (the tracking sources).
#[derive(Debug, Clone, PartialEq)]
pub struct Keypoints {
    /// Instance channel they were sampled on.
    pub instance: usize,
    /// Positions, world frame, metres.
    pub points_in_world: Vec<[f32; 3]>,
    /// `n × C` descriptors.
    pub descriptors: Vec<f32>,
    /// Descriptor channels C.
    pub channels: usize,
}

impl Keypoints {
    /// An error naming `points` or `descriptors` and the keypoint's index
    /// unless every position and descriptor value is finite, and `descriptors`
    /// holds `n × channels` values.
    pub fn validate(&self) -> Result<()> {
        let n = self.points_in_world.len();
        if self.descriptors.len() != n * self.channels {
            return Err(Error::Shape {
                location: String::new(),
                argument: "descriptors",
                expected: format!("{n} × {} values", self.channels),
                actual: format!("{} values", self.descriptors.len()),
            });
        }
        if let Some(j) = self.points_in_world.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(Error::InvalidValue {
                location: format!("keypoint {j}: "),
                argument: "points",
                reason: format!("{:?} is not finite", self.points_in_world[j]),
            });
        }
        if let Some(k) = self.descriptors.iter().position(|c| !c.is_finite()) {
            let c = self.channels.max(1);
            return Err(Error::InvalidValue {
                location: format!("keypoint {}: ", k / c),
                argument: "descriptors",
                reason: format!("channel {} is {}, not finite", k % c, self.descriptors[k]),
            });
        }
        Ok(())
    }
}

/// Normalised probability of instance `m` in a row of M probabilities.
fn normalised(p: &[f32], m: usize) -> f32 {
    let total: f32 = p.iter().sum();
    if total > 1e-6 { p[m] / total } else { 0.0 }
}

/// Samples keypoints of instance channel `instance` (1.. for objects) inside
/// the axis-aligned `bounds` (min, max corners, world frame, metres).
/// Returns fewer than `count` keypoints when fewer candidates exist, and an
/// error when there are none.
pub fn sample_keypoints(
    field: &Field,
    instance: usize,
    bounds: ([f32; 3], [f32; 3]),
    params: &KeypointParams,
) -> Result<Keypoints> {
    if instance >= field.instances() {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "instance",
            reason: format!("{instance} is not below the field's {} instance channels", field.instances()),
        });
    }
    params.validate()?;
    let m = field.instances();
    let masks_only = QueryOutputs { features: false, masks: true, color: false };

    // 1. Coarse nodes near the instance's surface.
    let coarse = Grid::new(bounds.0, bounds.1, params.coarse_step_m)?;
    let nodes = coarse.points();
    let g = field.geometry(&nodes)?;
    let near: Vec<usize> = (0..nodes.len()).filter(|&i| g.valid[i] && g.d[i].abs() < params.coarse_step_m).collect();
    let s = field.query(&nodes, Some(&near), masks_only)?;
    let p = s.masks.unwrap_or_default();
    let kept: Vec<[f32; 3]> = near
        .iter()
        .enumerate()
        .filter(|(k, _)| normalised(&p[k * m..(k + 1) * m], instance) > 0.5 * params.min_instance_probability)
        .map(|(_, &i)| nodes[i])
        .collect();

    // 2. Fine sub-grid of every kept coarse cell (centred on its node).
    let sub = (params.coarse_step_m / params.fine_step_m).round().max(1.0) as usize;
    let fine_nodes = (sub as u128).pow(3) * kept.len() as u128;
    if fine_nodes > MAX_DENSE_NODES as u128 {
        return Err(Error::TooLarge {
            argument: "fine_step_m",
            reason: format!(
                "{} kept coarse cells × ({sub} sub-cells per axis)³ = {fine_nodes} fine nodes, more than the limit \
                 {MAX_DENSE_NODES} (MAX_DENSE_NODES): use a fine step closer to coarse_step_m = {}",
                kept.len(),
                params.coarse_step_m
            ),
        });
    }
    let h = params.coarse_step_m / sub as f32;
    let offset = |i: usize| (i as f32 + 0.5) * h - params.coarse_step_m / 2.0;
    let mut fine = Vec::with_capacity(kept.len() * sub * sub * sub);
    for c in &kept {
        for iz in 0..sub {
            for iy in 0..sub {
                for ix in 0..sub {
                    fine.push([c[0] + offset(ix), c[1] + offset(iy), c[2] + offset(iz)]);
                }
            }
        }
    }
    let g = field.geometry(&fine)?;
    let close: Vec<usize> = (0..fine.len()).filter(|&i| g.valid[i] && g.d[i].abs() < params.max_abs_d_m).collect();
    let s = field.query(&fine, Some(&close), masks_only)?;
    let p = s.masks.unwrap_or_default();
    let candidates: Vec<[f32; 3]> = close
        .iter()
        .enumerate()
        .filter(|(k, _)| normalised(&p[k * m..(k + 1) * m], instance) > params.min_instance_probability)
        .map(|(_, &i)| fine[i])
        .collect();
    if candidates.is_empty() {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "instance",
            reason: format!("no observed surface points of instance {instance} inside the bounds"),
        });
    }

    // 3. Farthest-point sampling.
    let chosen = farthest_point_sampling(&candidates, params.count, params.seed);
    let points_in_world: Vec<[f32; 3]> = chosen.iter().map(|&i| candidates[i]).collect();
    let s = field.query(&points_in_world, None, QueryOutputs { features: true, masks: false, color: false })?;
    Ok(Keypoints { instance, points_in_world, descriptors: s.features.unwrap_or_default(), channels: field.channels() })
}

/// [`farthest_point_sampling`] after checking that every point is finite
/// (a NaN point makes every distance comparison false and the choice
/// meaningless): an error naming `points` and the first bad index.
pub fn try_farthest_point_sampling(points: &[[f32; 3]], count: usize, seed: u64) -> Result<Vec<usize>> {
    if let Some(k) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Error::InvalidValue {
            location: format!("point {k}: "),
            argument: "points",
            reason: format!("{:?} is not finite", points[k]),
        });
    }
    Ok(farthest_point_sampling(points, count, seed))
}

/// Indices of `count` points (or all, if fewer) chosen by farthest-point
/// sampling from a seeded random first point: each next point maximises the
/// distance to those already chosen.
pub fn farthest_point_sampling(points: &[[f32; 3]], count: usize, seed: u64) -> Vec<usize> {
    if points.is_empty() || count == 0 {
        return Vec::new();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let first = rng.random_range(0..points.len());
    let mut chosen = vec![first];
    // Squared distances; a non-finite point ranks below every finite one
    // (−1), and a chosen one below everything (−∞), so that every index is
    // chosen at most once even when points coincide.
    let dist2 = |a: &[f32; 3], b: &[f32; 3]| {
        let d = (0..3).map(|k| (a[k] - b[k]) * (a[k] - b[k])).sum::<f32>();
        if d.is_nan() { -1.0 } else { d }
    };
    let mut nearest: Vec<f32> = points.iter().map(|p| dist2(p, &points[first])).collect();
    nearest[first] = f32::NEG_INFINITY;
    while chosen.len() < count.min(points.len()) {
        let (next, _) = nearest
            .iter()
            .enumerate()
            .fold((0, f32::NEG_INFINITY), |best, (i, &d)| if d > best.1 { (i, d) } else { best });
        chosen.push(next);
        for (n, p) in nearest.iter_mut().zip(points) {
            *n = n.min(dist2(p, &points[next]));
        }
        nearest[next] = f32::NEG_INFINITY;
    }
    chosen
}
