//! Instance ids as a per-view segmenter gives them.
//!
//! The renderer's labels are the simulator's instance ids: the same object has
//! the same id in every view and every frame. A real segmenter (Grounding
//! DINO + SAM, run on each image alone) numbers the masks it finds in its own
//! order, differently in every view and frame, misses small ones, and knows
//! each mask's class only from its text prompt. [`Scene::segment`] turns a
//! rendering into such a labelling:
//!
//! 1. object masks with fewer than [`SegmenterIds::min_area_px`] pixels are
//!    dropped (label 0);
//! 2. the remaining object labels are renumbered `1..=K` by a random
//!    permutation drawn from `(seed, view, physics step)`, so the numbering
//!    changes from view to view and frame to frame;
//! 3. each local id's class is its category code (the prompt that found it).
//!
//! The arm's pixels become background: a robot knows its own mask from its
//! joint angles, and the rearrangement loop takes it from there, not from the
//! segmenter.

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::render::Rendering;
use crate::scene::Scene;

/// Settings of the simulated segmenter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SegmenterIds {
    /// Seed of the renumbering.
    pub seed: u64,
    /// Masks smaller than this are dropped, pixels.
    pub min_area_px: usize,
}

impl Default for SegmenterIds {
    fn default() -> Self {
        Self { seed: 0, min_area_px: 50 }
    }
}

/// One view's labelling as the segmenter gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalLabels {
    /// `H × W` local ids (0 = background, the arm included).
    pub labels: Vec<u16>,
    /// The class (category code) of each local id; index 0 (background) is 0.
    pub classes: Vec<u32>,
    /// The simulator's instance id behind each local id (index 0 is 0):
    /// ground truth for evaluation, never for the loop's decisions.
    pub truth: Vec<u16>,
}

impl Scene {
    /// The labelling a per-view segmenter would give `rendering`, the image
    /// of view `view` at the current physics step (see the module
    /// documentation).
    ///
    /// ```
    /// use sim_rapier::{Category, ObjectSpec, RenderParams, Scene, SceneSpec, SegmenterIds};
    /// let scene = Scene::new(&SceneSpec::with_objects(2, vec![ObjectSpec::new(Category::Box), ObjectSpec::new(Category::Mug)])).unwrap();
    /// let rendering = &scene.render_rig(&RenderParams::default()).unwrap()[0];
    /// let local = scene.segment(rendering, 0, &SegmenterIds::default());
    /// assert_eq!(local.classes.len(), 3);
    /// assert_eq!(local.truth.iter().filter(|&&t| t > 0).count(), 2);
    /// ```
    pub fn segment(&self, rendering: &Rendering, view: usize, ids: &SegmenterIds) -> LocalLabels {
        let objects = self.objects();
        let mut area = vec![0usize; objects.len() + 1];
        for &l in &rendering.labels {
            if let Some(a) = area.get_mut(l as usize) {
                *a += 1;
            }
        }
        let mut kept: Vec<u16> =
            (1..=objects.len() as u16).filter(|&id| area[id as usize] >= ids.min_area_px.max(1)).collect();
        let key = ids.seed
            ^ (view as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ self.steps().wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        kept.shuffle(&mut ChaCha8Rng::seed_from_u64(key));
        let mut local_of = vec![0u16; objects.len() + 1];
        let mut classes = vec![0u32];
        let mut truth = vec![0u16];
        for (k, &id) in kept.iter().enumerate() {
            local_of[id as usize] = k as u16 + 1;
            truth.push(id);
            classes.push(objects.get(id as usize - 1).map_or(0, |o| o.category.code() as u32));
        }
        let labels = rendering.labels.iter().map(|&l| local_of.get(l as usize).copied().unwrap_or(0)).collect();
        LocalLabels { labels, classes, truth }
    }
}
