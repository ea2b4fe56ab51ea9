use sim_rapier::{Category, ObjectSpec, Push, PushParams, Scene, SceneSpec};

fn all_body_poses(scene: &Scene) -> Vec<[f32; 7]> {
    scene
        .world()
        .bodies
        .iter()
        .map(|(_, b)| {
            let p = b.position();
            [p.translation.x, p.translation.y, p.translation.z, p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w]
        })
        .collect()
}

fn mixed_spec(seed: u64) -> SceneSpec {
    let mut spec = SceneSpec::with_objects(
        seed,
        vec![
            ObjectSpec::at(Category::Box, -0.08, 0.0, 0.0),
            ObjectSpec::new(Category::Mug),
            ObjectSpec::new(Category::TBlock),
            ObjectSpec::new(Category::Debris),
        ],
    );
    spec.debris_count = Some(60);
    spec
}

#[test]
fn same_seed_and_actions_give_bit_identical_poses() {
    let push = Push::new([-0.2, 0.0], [-0.05, 0.0]);
    let params = PushParams { return_to: None, settle_steps: 10, ..PushParams::default() };
    let run = |seed| {
        let mut scene = Scene::new(&mixed_spec(seed)).unwrap();
        scene.execute_push(&push, &params).unwrap();
        scene.step_n(50).unwrap();
        all_body_poses(&scene)
    };
    let a = run(11);
    let b = run(11);
    assert_eq!(a.len(), b.len());
    for (pa, pb) in a.iter().zip(&b) {
        assert_eq!(pa.map(f32::to_bits), pb.map(f32::to_bits));
    }
    let c = run(12);
    assert_ne!(a, c, "a different seed should change the scene");
}

#[test]
fn objects_stay_put_for_ten_thousand_steps_at_rest() {
    let mut spec = SceneSpec::with_objects(
        3,
        vec![
            ObjectSpec::new(Category::Box),
            ObjectSpec::new(Category::TBlock),
            ObjectSpec::new(Category::Mug),
            ObjectSpec::new(Category::Shoe),
            ObjectSpec::new(Category::Debris),
        ],
    );
    spec.debris_count = Some(80);
    let mut scene = Scene::new(&spec).unwrap();
    let ids: Vec<u16> = scene.objects().iter().map(|o| o.instance_id).collect();
    let before: Vec<_> = ids.iter().map(|&id| scene.body_poses_in_world(id).unwrap()).collect();
    scene.step_n(10_000).unwrap();
    for (id, poses) in ids.iter().zip(&before) {
        for (p0, p1) in poses.iter().zip(scene.body_poses_in_world(*id).unwrap()) {
            let moved = (p1.translation.vector - p0.translation.vector).norm();
            assert!(p1.translation.vector.iter().all(|v| v.is_finite()));
            assert!(moved < 1e-3, "instance {id} moved {moved} m");
            assert!(p1.translation.z > -0.01, "instance {id} fell off the table");
        }
    }
}

#[test]
fn instances_vary_with_the_seed_within_documented_ranges() {
    let spec = SceneSpec::with_objects(
        5,
        vec![ObjectSpec::new(Category::Shoe), ObjectSpec::new(Category::Shoe), ObjectSpec::new(Category::Debris)],
    );
    let scene = Scene::new(&spec).unwrap();
    let objects = scene.objects();
    assert_eq!(objects.iter().map(|o| o.instance_id).collect::<Vec<_>>(), vec![1, 2, 3]);
    for o in objects {
        assert!((0.8..=1.2).contains(&o.variation.scale));
        assert!((0.85..=1.15).contains(&o.variation.aspect));
    }
    assert_ne!(objects[0].variation, objects[1].variation);
    assert_eq!(objects[0].bodies[0].geometry.parts.len(), 3, "shoe = sole + toe box + heel counter");
    assert!((50..=300).contains(&objects[2].bodies.len()));
    let mass = objects[0].mass_kg;
    assert!((0.15..0.7).contains(&mass), "shoe mass {mass}");
    assert_eq!(scene.robot_label(), 4);
    assert_eq!(scene.num_labels(), 5);
}

#[test]
fn keypoints_follow_the_object_pose() {
    let scene = Scene::new(&SceneSpec::with_objects(2, vec![ObjectSpec::at(Category::Box, 0.05, 0.1, 0.5)])).unwrap();
    let h = scene.object(1).unwrap().bodies[0].geometry.half_extents_m;
    let top = nalgebra::Point3::new(0.0, 0.0, h.z);
    let kp = scene.keypoints_in_world(1, &[top]).unwrap();
    assert!((kp[0].x - 0.05).abs() < 2e-3 && (kp[0].y - 0.1).abs() < 2e-3, "{}", kp[0]);
    assert!((kp[0].z - 2.0 * h.z).abs() < 2e-3, "top face at {} (expected {})", kp[0].z, 2.0 * h.z);
    assert!(scene.keypoints_in_world(9, &[top]).is_err());
}

#[test]
fn a_raised_interrupt_flag_stops_stepping_between_steps() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};

    use d3fields_core::interrupt;

    let mut scene = Scene::new(&mixed_spec(4)).expect("scene");
    let before = scene.steps();
    let flag = Arc::new(AtomicBool::new(false));
    // Lowered: the steps run.
    interrupt::with_flag(flag.clone(), || scene.step_n(10)).expect("steps");
    assert_eq!(scene.steps(), before + 10);
    // Raised: nothing more is stepped, the error says why, and the scene
    // still steps once the flag is gone.
    flag.store(true, Ordering::Relaxed);
    let err = interrupt::with_flag(flag, || scene.step_n(1_000_000_000)).expect_err("interrupted");
    assert!(matches!(err, sim_rapier::SimError::Core(d3fields_core::Error::Interrupted)), "{err}");
    assert_eq!(scene.steps(), before + 10);
    scene.step_n(1).expect("steps after");
    assert_eq!(scene.steps(), before + 11);
}

/// The error of a scene whose given placements are `objects`, or `None` if it builds.
fn placement_error(objects: Vec<ObjectSpec>) -> Option<String> {
    match Scene::new(&SceneSpec::with_objects(3, objects)) {
        Ok(_) => None,
        Err(e) => Some(e.to_string()),
    }
}

#[test]
fn a_given_placement_off_the_table_is_an_error() {
    // The table is 1.0 × 0.8 m around the origin: (5, 5) is far off it, and
    // a box whose centre is on the edge hangs half over it.
    let far = placement_error(vec![ObjectSpec::at(Category::Box, 5.0, 5.0, 0.0)]).expect("off the table");
    assert!(far.contains("does not fit on the table") && far.contains("object 0"), "{far}");
    let edge = placement_error(vec![ObjectSpec::at(Category::Box, 0.0, 0.4, 0.0)]).expect("over the edge");
    assert!(edge.contains("does not fit on the table"), "{edge}");
    assert!(placement_error(vec![ObjectSpec::at(Category::Box, 0.3, 0.25, 0.3)]).is_none());
}

#[test]
fn given_placements_that_overlap_are_an_error_and_neighbours_are_not() {
    let same = placement_error(vec![
        ObjectSpec::at(Category::Box, 0.0, 0.0, 0.0),
        ObjectSpec::at(Category::Box, 0.0, 0.0, 0.0),
    ])
    .expect("two boxes at one spot");
    assert!(same.contains("object 1 (box)") && same.contains("overlaps object 0"), "{same}");
    // Two shoes side by side, 0.12 m apart across their length: their
    // bounding circles overlap, their footprints do not.
    let side_by_side =
        vec![ObjectSpec::at(Category::Shoe, 0.0, -0.06, 0.0), ObjectSpec::at(Category::Shoe, 0.0, 0.06, 0.0)];
    assert_eq!(placement_error(side_by_side), None);
    // Turned by 90°, the same two shoes cross each other.
    let crossed = vec![
        ObjectSpec::at(Category::Shoe, 0.0, -0.06, 0.0),
        ObjectSpec::at(Category::Shoe, 0.0, 0.06, std::f64::consts::FRAC_PI_2),
    ];
    assert!(placement_error(crossed).is_some_and(|e| e.contains("overlaps")));
}
