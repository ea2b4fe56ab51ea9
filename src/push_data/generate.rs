//! Simulated push sequences: one object (or one debris pile) per scene, one
//! seeded push, keypoints recorded every pusher sub-step.

use std::fmt;
use std::ops::ControlFlow;

use d3fields_mppi::Sequence;
use nalgebra::Point3;
use rayon::prelude::*;
use sim_rapier::{Category, ObjectSpec, Push, PushParams, Scene, SceneSpec, SimError};

use super::pusher::{PusherKind, front_reach_m};
use super::seeded::SplitMix;
use crate::error::{Error, Result};
use crate::rearrange::DebrisParams;

/// The object categories of the objects' data set, cycled by scene index.
pub const OBJECT_CATEGORIES: [Category; 4] = [Category::Box, Category::TBlock, Category::Shoe, Category::Mug];
/// Keypoints per instance.
pub const KEYPOINTS: usize = 100;
/// Pusher travel per recorded sub-step (m).
pub const SUBSTEP_M: f64 = 0.02;
/// The height the pusher nodes are given in the graph (m);
/// `d3fields_mppi::RolloutParams::default().pusher_height`.
pub const PUSHER_Z_M: f32 = 0.0;
/// The seed of scene 0 when none is given (`train_dynamics`' `--seed-base`).
pub const SEED_BASE: u64 = 1000;
/// The push length when none is given, metres (`train_dynamics`' `--push-cm`).
pub const PUSH_LENGTH_M: f64 = 0.10;
/// Scenes per shard when none is given ([`GenerateParams::shards`]).
pub const SHARD_SCENES: usize = 16;
/// Tries at drawing a reachable push before a scene is given up.
const ATTEMPTS: usize = 6;

/// One recorded push.
#[derive(Clone, Debug, PartialEq)]
pub struct PushSample {
    /// The scene's category ([`Category::Debris`] for a debris pile).
    pub category: Category,
    /// The push as executed (world `(x, y)`, m).
    pub push: Push,
    /// The keypoints at the start and after each sub-step, with the pusher's
    /// planned centre at the same moments and the scene's seed.
    pub sequence: Sequence,
}

/// A push that was drawn but not recorded, and drawn again.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Redraw {
    /// The arm could not reach the push.
    Unreachable {
        /// The scene's seed.
        seed: u64,
        /// The simulator's message.
        message: String,
    },
    /// The push ended before every sub-step was recorded.
    MissingFrames {
        /// The scene's seed.
        seed: u64,
        /// The frames recorded (the sub-steps + 1 were wanted).
        frames: usize,
    },
}

impl fmt::Display for Redraw {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Unreachable { seed, message } => write!(f, "seed {seed}: {message}"),
            Self::MissingFrames { seed, frames } => write!(f, "seed {seed}: {frames} frames"),
        }
    }
}

/// The outcome of one scene: its sample, if a push was recorded, and the
/// pushes drawn again before it.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenePush {
    /// The recorded push; `None` when none of the tries was reachable (or the
    /// fixed push was not).
    pub sample: Option<PushSample>,
    /// The pushes that were drawn and rejected, in order.
    pub redraws: Vec<Redraw>,
}

/// Which scenes to simulate: scene `i < count` has simulator seed
/// `seed_base + i` and category `categories[i % categories.len()]`, and is
/// pushed `push_length_m` once.
#[derive(Clone, Debug, PartialEq)]
pub struct GenerateParams {
    /// The seed of scene 0.
    pub seed_base: u64,
    /// The number of scenes (a scene without a reachable push gives no sample).
    pub count: usize,
    /// The length of every push (m).
    pub push_length_m: f64,
    /// The categories, cycled by scene index.
    pub categories: Vec<Category>,
}

impl GenerateParams {
    /// `count` object scenes from `seed_base`, cycling [`OBJECT_CATEGORIES`].
    ///
    /// ```
    /// use d3fields::push_data::{GenerateParams, OBJECT_CATEGORIES};
    /// let p = GenerateParams::objects(1000, 8, 0.10);
    /// assert_eq!(p.categories, OBJECT_CATEGORIES.to_vec());
    /// assert_eq!((p.seed_base, p.count, p.push_length_m), (1000, 8, 0.10));
    /// ```
    pub fn objects(seed_base: u64, count: usize, push_length_m: f64) -> Self {
        Self { seed_base, count, push_length_m, categories: OBJECT_CATEGORIES.to_vec() }
    }

    /// `count` debris scenes from `seed_base`, each a pile of 100–300 pieces
    /// (drawn from the seed) pushed by [`PusherKind::Paddle`].
    ///
    /// ```
    /// use d3fields::push_data::GenerateParams;
    /// use d3fields::sim::Category;
    /// let p = GenerateParams::debris(7, 2, 0.10);
    /// assert_eq!(p.categories, vec![Category::Debris]);
    /// ```
    pub fn debris(seed_base: u64, count: usize, push_length_m: f64) -> Self {
        Self { seed_base, count, push_length_m, categories: vec![Category::Debris] }
    }

    /// The same scenes cut into shards of `scenes_per_shard` consecutive
    /// scenes (the last may be shorter): shard `k` starts at scene
    /// `i0 = k · scenes_per_shard`, with seed `seed_base + i0` and the
    /// categories turned so that its scene 0 has category
    /// `categories[i0 % len]`. The shards' samples, concatenated in order,
    /// are the samples of `self`.
    ///
    /// ```
    /// use d3fields::push_data::GenerateParams;
    /// use d3fields::sim::Category;
    /// let shards = GenerateParams::objects(1000, 10, 0.1).shards(4)?;
    /// assert_eq!(shards.iter().map(|s| (s.seed_base, s.count)).collect::<Vec<_>>(), [(1000, 4), (1004, 4), (1008, 2)]);
    /// assert_eq!(shards[1].categories[0], Category::Box);
    /// assert_eq!(shards[2].categories[0], Category::Box);
    /// # Ok::<(), d3fields::Error>(())
    /// ```
    pub fn shards(&self, scenes_per_shard: usize) -> Result<Vec<GenerateParams>> {
        self.validate()?;
        if scenes_per_shard == 0 {
            return Err(Error::InvalidArgument { argument: "shard_size", reason: "must be at least 1".into() });
        }
        let len = self.categories.len();
        Ok((0..self.count)
            .step_by(scenes_per_shard)
            .map(|i0| GenerateParams {
                seed_base: self.seed_base + i0 as u64,
                count: scenes_per_shard.min(self.count - i0),
                push_length_m: self.push_length_m,
                categories: (0..len).map(|k| self.categories[(i0 + k) % len]).collect(),
            })
            .collect())
    }

    fn validate(&self) -> Result<()> {
        if self.categories.is_empty() {
            return Err(Error::InvalidArgument { argument: "categories", reason: "is empty".into() });
        }
        check_push_length(self.push_length_m)?;
        if self.count > MAX_SCENES {
            return Err(Error::InvalidArgument {
                argument: "count",
                reason: format!("{} scenes is more than the limit {MAX_SCENES} (MAX_SCENES)", self.count),
            });
        }
        if self.seed_base.checked_add(self.count as u64).is_none() {
            return Err(Error::InvalidArgument {
                argument: "count",
                reason: format!("seed {} + {} overflows u64", self.seed_base, self.count),
            });
        }
        Ok(())
    }
}

/// The most scenes one push-data request may ask for (2²⁰: the shipped
/// models were trained on a few thousand); more is refused before any list
/// of shards or scenes is made.
pub const MAX_SCENES: usize = 1 << 20;

fn check_push_length(push_length_m: f64) -> Result<()> {
    if push_length_m.is_finite() && push_length_m > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidArgument { argument: "push_length_m", reason: format!("{push_length_m} is not > 0") })
    }
}

/// Chooses a push that meets the object: a random direction `θ`, a lateral
/// offset `b` across the object's extent perpendicular to it (within 45 % of
/// the extent either side of its middle), and a start 0.5–3 cm before the
/// first point of the (densely sampled) surface the pusher would touch.
fn choose_push(dense_xy: &[[f64; 2]], length: f64, pusher: PusherKind, rng: &mut SplitMix) -> Push {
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
        .filter_map(|p| front_reach_m(lateral(p) - b, pusher.radius_m(), pusher.half_width_m()).map(|f| along(p) - f))
        .fold(f64::INFINITY, f64::min);
    let contact = if contact.is_finite() { contact } else { dense_xy.iter().map(along).fold(f64::INFINITY, f64::min) };
    let s0 = contact - rng.uniform(0.005, 0.03);
    let start = [dir[0] * s0 + perp[0] * b, dir[1] * s0 + perp[1] * b];
    Push::new(start, [start[0] + dir[0] * length, start[1] + dir[1] * length])
}

/// Builds scene `seed` with one `category` object (or debris pile) and
/// records one push of `push_length_m`: `fixed`, or drawn from the seed (up
/// to six tries while the drawn push is unreachable).
///
/// The push is executed once, continuously (`Scene::execute_push_observed`),
/// and the keypoints are recorded at the start and each time the planned tip
/// has travelled another `L / n` with `n = max(⌈L / `[`SUBSTEP_M`]`⌉, 1)`
/// sub-steps. The keypoints of an object are [`KEYPOINTS`] farthest-point
/// sampled surface points of its canonical parts moved by the true pose; of a
/// debris pile, the centres of [`KEYPOINTS`] evenly chosen pieces.
pub fn generate_push(seed: u64, category: Category, push_length_m: f64, fixed: Option<Push>) -> Result<ScenePush> {
    check_push_length(push_length_m)?;
    let length = push_length_m;
    let mut spec = SceneSpec::with_objects(seed, vec![ObjectSpec::new(category)]);
    let mut rng = SplitMix(seed ^ 0xD3F1_E1D5);
    let pusher = PusherKind::for_category(category);
    let debris = category == Category::Debris;
    if debris {
        spec.debris_count = Some(100 + (rng.next_u64() % 201) as usize);
    }
    spec.pusher_radius_m = pusher.radius_m();
    spec.pusher_width_m = pusher.width_m();
    let base = Scene::new(&spec)?;
    let geometry = base
        .objects()
        .first()
        .and_then(|o| o.bodies.first())
        .map(|b| b.geometry.clone())
        .ok_or_else(|| Error::InvalidArgument { argument: "category", reason: "the scene has no object".into() })?;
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
    let tip_height_m = if debris { DebrisParams::default().tip_height_m } else { PushParams::default().tip_height_m };
    let params = PushParams { vertical_speed_m_s: 0.3, return_to: None, tip_height_m, ..PushParams::default() };
    let substeps = (length / SUBSTEP_M).ceil().max(1.0) as usize;
    let mut redraws = Vec::new();
    for _attempt in 0..if fixed.is_some() { 1 } else { ATTEMPTS } {
        let push = match &fixed {
            Some(p) => *p,
            None => choose_push(&dense_xy, length, pusher, &mut rng),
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
                redraws.push(Redraw::Unreachable { seed, message: e.to_string() });
                continue;
            }
            Err(e) => return Err(e.into()),
            Ok(_) => {}
        }
        if let Some(e) = failure {
            return Err(e.into());
        }
        if frames.len() != substeps + 1 {
            redraws.push(Redraw::MissingFrames { seed, frames: frames.len() });
            continue;
        }
        let mut keypoints = Vec::with_capacity(frames.len() * KEYPOINTS * 3);
        let mut pusher_xyz = Vec::with_capacity(frames.len() * 3);
        for (k, frame) in frames.iter().enumerate() {
            keypoints.extend(frame.iter().flat_map(|p| [p.x as f32, p.y as f32, p.z as f32]));
            let s = k as f64 / substeps as f64;
            let at =
                [push.start[0] + (push.end[0] - push.start[0]) * s, push.start[1] + (push.end[1] - push.start[1]) * s];
            pusher_xyz.extend([at[0] as f32, at[1] as f32, PUSHER_Z_M]);
        }
        let sequence = Sequence { instance_ids: vec![0; frames[0].len()], keypoints, pusher: pusher_xyz, seed };
        return Ok(ScenePush { sample: Some(PushSample { category, push, sequence }), redraws });
    }
    Ok(ScenePush { sample: None, redraws })
}

/// All scenes of a [`GenerateParams`], simulated in parallel (the result does
/// not depend on the number of threads).
#[derive(Clone, Debug, PartialEq)]
pub struct GeneratedPushes {
    /// The recorded pushes in scene order (scenes without one are missing).
    pub samples: Vec<PushSample>,
    /// The rejected draws, in scene order.
    pub redraws: Vec<Redraw>,
}

/// Simulates the scenes of `params` in parallel ([`generate_push`] on each
/// with a drawn push).
pub fn generate_pushes(params: &GenerateParams) -> Result<GeneratedPushes> {
    params.validate()?;
    let categories = &params.categories;
    let results: Vec<Result<ScenePush>> = (0..params.count)
        .into_par_iter()
        .map(|i| {
            generate_push(params.seed_base + i as u64, categories[i % categories.len()], params.push_length_m, None)
        })
        .collect();
    let mut out = GeneratedPushes { samples: Vec::with_capacity(params.count), redraws: Vec::new() };
    for r in results {
        let scene = r?;
        out.redraws.extend(scene.redraws);
        out.samples.extend(scene.sample);
    }
    Ok(out)
}
