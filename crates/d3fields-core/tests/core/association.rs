//! Instance association: per-view label ids are randomly permuted; the
//! consensus labelling matches the ground truth up to one global permutation.

use std::collections::HashMap;

use d3fields_core::association::{AssociationParams, ViewSegmentation, associate};
use d3fields_core::synthetic::{RenderSpec, Tabletop};
use d3fields_core::{Camera, InstanceMasks, View};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::scenes::random_camera;

fn labels(view: &View) -> Vec<u16> {
    match view.masks() {
        InstanceMasks::Labels { labels, .. } => labels.clone(),
        InstanceMasks::Probabilities { .. } => unreachable!(),
    }
}

#[test]
fn permuted_ids_are_associated_consistently() {
    for seed in 0..3u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(100 + seed);
        let scene = Tabletop::new(4, seed);
        let spec = RenderSpec { grid_rows: 4, grid_cols: 4, color: false };
        let cams: Vec<Camera> = (0..4).map(|_| random_camera(&mut rng)).collect();
        let views: Vec<View> = cams.iter().map(|c| scene.render(c, &spec).unwrap()).collect();
        let truth: Vec<Vec<u16>> = views.iter().map(labels).collect();
        // Per view: a random injective map of ground-truth ids 1..=3 into 1..=9.
        let local: Vec<Vec<u16>> = truth
            .iter()
            .map(|t| {
                let mut ids: Vec<u16> = (1..=9).collect();
                ids.shuffle(&mut rng);
                t.iter().map(|&g| if g == 0 { 0 } else { ids[g as usize - 1] }).collect()
            })
            .collect();
        let segs: Vec<ViewSegmentation<'_>> = views
            .iter()
            .zip(&local)
            .map(|(v, l)| ViewSegmentation { camera: v.camera(), depth_m: v.depth_m(), labels: l, classes: &[] })
            .collect();
        let a = associate(&segs, &AssociationParams::default()).unwrap();
        // Objects visible in ≥ 2 views (≥ 20 pixels each).
        let visible_in = |g: u16| truth.iter().filter(|t| t.iter().filter(|&&x| x == g).count() >= 20).count();
        let objects: Vec<u16> = (1..=3).filter(|&g| visible_in(g) >= 2).collect();
        assert!(objects.len() >= 2, "seed {seed}: the test scene should show most boxes twice");
        // Majority consensus id per ground-truth object, over all views.
        let mut perm: HashMap<u16, u16> = HashMap::new();
        for &g in &objects {
            let mut votes: HashMap<u16, usize> = HashMap::new();
            for (t, c) in truth.iter().zip(&a.labels) {
                for (&tg, &cl) in t.iter().zip(c) {
                    if tg == g {
                        *votes.entry(cl).or_default() += 1;
                    }
                }
            }
            let (&best, _) = votes.iter().max_by_key(|(_, n)| **n).unwrap();
            assert_ne!(best, 0);
            perm.insert(g, best);
        }
        let mut ids: Vec<u16> = perm.values().copied().collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), objects.len(), "seed {seed}: two objects share an id: {perm:?}");
        // Every pixel of those objects, in every view, carries its object's id.
        let (mut agree, mut total) = (0usize, 0usize);
        for (t, c) in truth.iter().zip(&a.labels) {
            for (&tg, &cl) in t.iter().zip(c) {
                if tg == 0 {
                    assert_eq!(cl, 0, "background stays 0");
                } else if let Some(&p) = perm.get(&tg) {
                    total += 1;
                    agree += usize::from(cl == p);
                }
            }
        }
        let frac = agree as f64 / total as f64;
        assert!(frac > 0.999, "seed {seed}: {agree}/{total} pixels agree");
        // The per-view maps send each local id to its object's consensus id.
        for (i, t) in truth.iter().enumerate() {
            for &g in &objects {
                if let Some(p) = t.iter().position(|&x| x == g) {
                    assert_eq!(a.local_to_consensus[i][local[i][p] as usize], perm[&g]);
                }
            }
        }
    }
}

#[test]
fn mismatched_shapes_are_errors() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let cam = random_camera(&mut rng);
    let seg = ViewSegmentation { camera: &cam, depth_m: &[1.0; 10], labels: &[0; 10], classes: &[] };
    let err = associate(&[seg], &AssociationParams::default()).unwrap_err();
    assert!(err.to_string().contains("view 0"), "{err}");
}
