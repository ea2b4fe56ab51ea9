//! Push-data generation, the planar filter, the baselines and the held-out
//! evaluation of `d3fields::push_data`, checked against independent
//! computations and the simulator itself.

use d3fields::push_data::{
    self, GenerateParams, KEYPOINTS, OBJECT_CATEGORIES, PlanarFilter, PushDataError, PushSample, PusherKind, Redraw,
    SUBSTEP_M, evaluate_category, generate_push, generate_pushes, planar_turn_deg, rigid_touch, rigid_touch_each,
};
use d3fields_mppi::{NetworkConfig, PropNet, PushAction, PushSequences, Sequence};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim_rapier::{Category, ObjectSpec, Scene, SceneSpec};

/// A fresh folder under the target directory's temp space.
fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("d3fields-push-data-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Two 4 cm pushes (two sub-steps each) on a box and a T-block.
fn small_params() -> GenerateParams {
    GenerateParams::objects(1000, 2, 0.04)
}

#[test]
fn generated_data_is_the_same_bytes_for_the_same_seeds() {
    let params = small_params();
    let (a, b) = (generate_pushes(&params).unwrap(), generate_pushes(&params).unwrap());
    assert_eq!(a, b);
    let (dir_a, dir_b) = (temp_dir("a"), temp_dir("b"));
    push_data::write_data_set(a.samples.clone(), &dir_a).unwrap();
    push_data::write_data_set(b.samples, &dir_b).unwrap();
    for file in [push_data::DATA_SET_FILE, push_data::MANIFEST_FILE] {
        let (x, y) = (std::fs::read(dir_a.join(file)).unwrap(), std::fs::read(dir_b.join(file)).unwrap());
        assert!(!x.is_empty());
        assert_eq!(x, y, "{file} differs between two runs");
    }
    // The stored data set reads back as the generated sequences.
    let loaded = PushSequences::load(&push_data::data_set_path(&dir_a)).unwrap();
    let sequences: Vec<Sequence> = a.samples.iter().map(|s| s.sequence.clone()).collect();
    assert_eq!(loaded.sequences(), &sequences[..]);
    // Another seed base gives other data.
    let other = generate_pushes(&GenerateParams { seed_base: 2000, ..params }).unwrap();
    assert_ne!(other.samples[0].sequence.keypoints, a.samples[0].sequence.keypoints);
    let _ = std::fs::remove_dir_all(dir_a);
    let _ = std::fs::remove_dir_all(dir_b);
}

#[test]
fn shards_simulate_to_the_same_bytes_and_load_back_as_the_whole_data_set() {
    // Five scenes of 4 cm pushes over three categories, in shards of two:
    // the shards' samples in order are the whole run's, each shard is the
    // same bytes twice, and a folder of them loads back as the whole set.
    let whole = GenerateParams {
        categories: vec![Category::Box, Category::TBlock, Category::Shoe],
        ..GenerateParams::objects(40, 5, 0.04)
    };
    let shards = whole.shards(2).unwrap();
    assert_eq!(shards.iter().map(|s| (s.seed_base, s.count)).collect::<Vec<_>>(), [(40, 2), (42, 2), (44, 1)]);
    let expected = generate_pushes(&whole).unwrap().samples;
    let dir = temp_dir("shards");
    // Written in reverse: the files' names, not their order on disk, order them.
    for (k, shard) in shards.iter().enumerate().rev() {
        let bytes = push_data::generate_shard(shard).unwrap();
        assert_eq!(bytes, push_data::generate_shard(shard).unwrap(), "shard {k} differs between two runs");
        std::fs::write(dir.join(push_data::shard_file_name(k)), bytes).unwrap();
    }
    std::fs::write(dir.join("shards.json"), "{}").unwrap();
    let loaded = push_data::load_shards(&dir).unwrap();
    let want: Vec<Sequence> = expected.into_iter().map(|x| x.sequence).collect();
    assert_eq!(loaded.sequences(), &want[..]);
    assert_eq!(loaded.seeds().len(), 5);
    assert!(whole.shards(0).is_err());
    assert!(matches!(push_data::load_shards(&temp_dir("no-shards")), Err(PushDataError::InvalidArgument { .. })));
}

#[test]
fn generated_sequences_have_the_documented_shape_and_metadata() {
    let params = small_params();
    let generated = generate_pushes(&params).unwrap();
    assert_eq!(generated.samples.len(), 2, "redraws: {:?}", generated.redraws);
    let substeps = (0.04 / SUBSTEP_M).ceil() as usize;
    for (i, sample) in generated.samples.iter().enumerate() {
        let seq = &sample.sequence;
        assert_eq!(sample.category, OBJECT_CATEGORIES[i]);
        assert_eq!(seq.seed, 1000 + i as u64);
        assert_eq!(seq.num_points(), KEYPOINTS);
        assert_eq!(seq.num_frames(), substeps + 1);
        assert_eq!(seq.keypoints.len(), (substeps + 1) * KEYPOINTS * 3);
        assert!(seq.instance_ids.iter().all(|&id| id == 0));
        // The push is 4 cm long and the pusher walks it in equal sub-steps at height 0.
        let p = &sample.push;
        assert!(((p.end[0] - p.start[0]).hypot(p.end[1] - p.start[1]) - 0.04).abs() < 1e-12);
        for f in 0..seq.num_frames() {
            let s = f as f64 / substeps as f64;
            let want = [p.start[0] + (p.end[0] - p.start[0]) * s, p.start[1] + (p.end[1] - p.start[1]) * s];
            let at = seq.pusher_at(f);
            assert!((f64::from(at[0]) - want[0]).abs() < 1e-6 && (f64::from(at[1]) - want[1]).abs() < 1e-6);
            assert_eq!(at[2], push_data::PUSHER_Z_M);
        }
        // Frame 0 is the scene as built, the object's 100 surface points moved
        // by its true pose, up to the settling while the arm comes down
        // (about 30 µm; the pusher starts 0.5–3 cm before contact).
        let spec = SceneSpec::with_objects(seq.seed, vec![ObjectSpec::new(sample.category)]);
        let scene = Scene::new(&spec).unwrap();
        let geometry = scene.objects()[0].bodies[0].geometry.clone();
        let truth = scene.keypoints_in_world(1, &geometry.surface_points(KEYPOINTS, seq.seed)).unwrap();
        let worst = seq
            .frame(0)
            .chunks_exact(3)
            .zip(&truth)
            .map(|(a, b)| (f64::from(a[0]) - b.x).hypot(f64::from(a[1]) - b.y).hypot(f64::from(a[2]) - b.z))
            .fold(0.0, f64::max);
        assert!(worst < 1e-3, "frame 0 is {worst} m from the built scene");
        // Replaying the recorded push gives the same sequence.
        let replay = generate_push(seq.seed, sample.category, 0.04, Some(*p)).unwrap();
        assert_eq!(replay.sample.as_ref(), Some(sample));
    }
    let manifest = push_data::manifest(&generated.samples);
    let lines: Vec<&str> = manifest.lines().collect();
    assert_eq!(lines.len(), 3);
    assert!(lines[0].starts_with('#'));
    assert!(lines[1].starts_with("1000 box "), "{}", lines[1]);
    assert!(lines[2].starts_with("1001 t_block "), "{}", lines[2]);
}

#[test]
fn invalid_generation_parameters_are_errors() {
    let bad = |params: GenerateParams| matches!(generate_pushes(&params), Err(PushDataError::InvalidArgument { .. }));
    assert!(bad(GenerateParams { categories: vec![], ..small_params() }));
    assert!(bad(GenerateParams { push_length_m: 0.0, ..small_params() }));
    assert!(bad(GenerateParams { push_length_m: f64::NAN, ..small_params() }));
    assert!(bad(GenerateParams { seed_base: u64::MAX, ..small_params() }));
    let r = Redraw::MissingFrames { seed: 4, frames: 2 };
    assert_eq!(r.to_string(), "seed 4: 2 frames");
}

/// A sequence of `points` keypoints over `frames` frames, each keypoint moving
/// by a random step of up to `max_step_m` per frame (uniform per axis,
/// `dz` a fifth of it), seeded.
fn random_sequence(rng: &mut ChaCha8Rng, frames: usize, points: usize, max_step_m: f32, seed: u64) -> Sequence {
    let mut keypoints: Vec<f32> = (0..points * 3).map(|_| rng.random_range(-0.1..0.1)).collect();
    for f in 1..frames {
        let prev = keypoints[(f - 1) * points * 3..f * points * 3].to_vec();
        for p in prev.chunks_exact(3) {
            let step = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-0.2..0.2)];
            keypoints.extend((0..3).map(|d| p[d] + step[d] * max_step_m / 3f32.sqrt()));
        }
    }
    Sequence { instance_ids: vec![0; points], keypoints, pusher: vec![0.0; frames * 3], seed }
}

/// The largest keypoint motion and height change of one sub-step, in f64.
fn largest_steps_m(q: &Sequence) -> (f64, f64) {
    let n = q.num_points();
    let (mut step, mut dz) = (0.0f64, 0.0f64);
    for f in 1..q.num_frames() {
        for k in 0..n {
            let at = |f: usize, d: usize| f64::from(q.keypoints[(f * n + k) * 3 + d]);
            let d: Vec<f64> = (0..3).map(|d| at(f, d) - at(f - 1, d)).collect();
            step = step.max((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
            dz = dz.max(d[2].abs());
        }
    }
    (step, dz)
}

#[test]
fn the_filter_drops_exactly_the_sequences_that_move_too_far_in_a_sub_step() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // Steps up to 1–6 cm: about half above the 3 cm limit.
    let sequences: Vec<Sequence> = (0..40)
        .map(|i| {
            let max_step = rng.random_range(0.01..0.06);
            random_sequence(&mut rng, 4, 5, max_step, i)
        })
        .collect();
    let filter = PlanarFilter::default();
    let expected: Vec<u64> = sequences
        .iter()
        .filter(|q| {
            let (step, dz) = largest_steps_m(q);
            // Keep the check away from the f32 rounding at the limits.
            assert!((step - 0.03).abs() > 1e-6 && (dz - 0.01).abs() > 1e-6);
            step <= 0.03 && dz <= 0.01
        })
        .map(|q| q.seed)
        .collect();
    assert!(expected.len() > 5 && expected.len() < 35, "{} kept", expected.len());
    let data = PushSequences::new(sequences).unwrap();
    assert_eq!(filter.keep_planar(&data, usize::MAX).unwrap().seeds(), expected);
    assert_eq!(filter.keep_planar(&data, 3).unwrap().seeds(), expected[..3].to_vec());

    // One keypoint rising 1.5 cm in a sub-step (2 cm in all) fails the height limit only.
    let mut tip = random_sequence(&mut rng, 3, 4, 0.0, 99);
    tip.keypoints[4 * 3 + 3 + 2] += 0.015;
    tip.keypoints[4 * 3 + 3] += 0.013;
    assert!(!filter.is_planar(&tip));
    assert!(PlanarFilter { max_step_dz_m: 0.02, ..filter }.is_planar(&tip));
    assert!(!PlanarFilter { max_step_dz_m: 0.02, ..PlanarFilter::with_max_step_m(0.019) }.is_planar(&tip));

    // Nothing kept: an empty data set; a NaN limit: an error, not a panic.
    let still = PushSequences::new(vec![tip]).unwrap();
    assert!(PlanarFilter::with_max_step_m(0.001).keep_planar(&still, 10).unwrap().sequences().is_empty());
    assert!(matches!(
        PlanarFilter::with_max_step_m(f32::NAN).keep_planar(&still, 10),
        Err(PushDataError::InvalidArgument { .. })
    ));
}

#[test]
fn rigid_touch_moves_what_the_pusher_meets_by_the_remaining_travel() {
    let push = PushAction { start: [0.0, 0.0], end: [0.1, 0.0] };
    let rod = PusherKind::Rod;
    let reach = (rod.radius_m() + 0.005) as f32;
    // On the push line 5 cm ahead: met after 5 cm − reach, then carried for the rest.
    let ahead = [0.05, 0.0, 0.02, 0.07, 0.0, 0.02];
    let moved = rigid_touch(&ahead, &push, rod);
    let travel = 0.1 - (0.05 - reach);
    for (m, a) in moved.chunks_exact(3).zip(ahead.chunks_exact(3)) {
        assert!((m[0] - (a[0] + travel)).abs() < 1e-6 && m[1] == a[1] && m[2] == a[2]);
    }
    // Beside the path, or beyond its end: untouched.
    let beside = [0.05, reach + 0.001, 0.02];
    assert_eq!(rigid_touch(&beside, &push, rod), beside.to_vec());
    let beyond = [0.1 + reach + 0.001, 0.0, 0.02];
    assert_eq!(rigid_touch(&beyond, &push, rod), beyond.to_vec());
    // The paddle reaches further sideways: a point 4 cm off the line is met.
    let off = [0.05, 0.04, 0.0];
    assert_eq!(rigid_touch(&off, &push, rod), off.to_vec());
    assert!(rigid_touch(&off, &push, PusherKind::Paddle)[0] > 0.09);
    // Each keypoint its own instance: the one on the line moves, the one beside stays.
    let pair = [0.05, 0.0, 0.0, 0.05, 0.05, 0.0];
    let each = rigid_touch_each(&pair, &push, rod);
    assert!(each[0] > 0.1 && each[3..] == pair[3..]);
    assert!(rigid_touch(&pair, &push, rod)[3] > 0.1);
}

#[test]
fn the_no_motion_baseline_error_is_the_mean_keypoint_displacement() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let net = PropNet::new(NetworkConfig { hidden: 8, propagation_steps: 1, ..NetworkConfig::default() }, 0).unwrap();
    let tests: Vec<PushSample> = (0..3)
        .map(|i| {
            let mut sequence = random_sequence(&mut rng, 3, 6, 0.02, i);
            sequence.pusher = vec![-0.2, 0.0, 0.0, -0.15, 0.0, 0.0, -0.1, 0.0, 0.0];
            let push = sim_rapier::Push::new([-0.2, 0.0], [-0.1, 0.0]);
            PushSample { category: if i == 1 { Category::Mug } else { Category::Box }, push, sequence }
        })
        .collect();
    let errors = evaluate_category(&net, &tests, Category::Box, &PlanarFilter::default()).unwrap();
    assert_eq!(errors.pushes, 2);
    let mut displacement = Vec::new();
    for t in tests.iter().filter(|t| t.category == Category::Box) {
        let q = &t.sequence;
        let (x0, xf) = (q.frame(0), q.frame(q.num_frames() - 1));
        for (a, b) in x0.chunks_exact(3).zip(xf.chunks_exact(3)) {
            let d: f64 = (0..3).map(|k| (f64::from(a[k]) - f64::from(b[k])).powi(2)).sum();
            displacement.push(d.sqrt());
        }
    }
    assert_eq!(errors.no_motion.len(), displacement.len());
    let mean = displacement.iter().sum::<f64>() / displacement.len() as f64;
    let summary = errors.debris_summary();
    assert!(
        (summary.mean_no_motion_mm - 1000.0 * mean).abs() < 1e-6,
        "{} vs {}",
        summary.mean_no_motion_mm,
        1e3 * mean
    );
    displacement.sort_by(f64::total_cmp);
    assert!((errors.summary().no_motion_mm - 1000.0 * displacement[displacement.len() / 2]).abs() < 1e-6);
    // The learned errors are measured against the same last frames.
    assert_eq!(errors.learned.len(), displacement.len());
    assert_eq!(errors.predictions.len(), 2);
    // Not debris: no moved-keypoint errors.
    assert!(errors.moved_no_motion.is_empty());
    // A sequence whose keypoints do not fill its frames is an error, not a panic.
    let mut broken = tests[0].clone();
    broken.sequence.keypoints.pop();
    assert!(evaluate_category(&net, &[broken], Category::Box, &PlanarFilter::default()).is_err());
}

#[test]
fn planar_turn_recovers_a_known_rotation() {
    let from = [0.1, 0.0, 0.0, 0.0, 0.05, 0.0, -0.03, -0.02, 0.01];
    let (s, c) = 30f32.to_radians().sin_cos();
    let to: Vec<f32> =
        from.chunks_exact(3).flat_map(|p| [c * p[0] - s * p[1] + 0.2, s * p[0] + c * p[1], p[2]]).collect();
    assert!((planar_turn_deg(&from, &to) - 30.0).abs() < 1e-3);
}
