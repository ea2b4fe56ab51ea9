use sim_rapier::{Category, ObjectSpec, Push, PushParams, Scene, SceneSpec, SimError};

#[test]
fn push_moves_the_box_along_the_push_direction() {
    let mut scene =
        Scene::new(&SceneSpec::with_objects(6, vec![ObjectSpec::at(Category::Box, -0.1, 0.0, 0.0)])).unwrap();
    let before = scene.pose_in_world(1).unwrap();
    let push = Push::new([-0.2, 0.0], [-0.02, 0.0]);
    let report = scene.execute_push(&push, &PushParams::default()).unwrap();
    let after = scene.pose_in_world(1).unwrap();
    let moved = after.translation.vector - before.translation.vector;
    eprintln!(
        "box moved {moved:?}; max tracking error {:.4} m; {} steps ({:.2} s sim) in {:.3} s wall",
        report.max_push_tracking_error_m, report.steps, report.sim_duration_s, report.physics_wall_s
    );
    assert!(moved.x > 0.04, "box moved {moved:?}");
    assert!(moved.y.abs() < 0.03 && moved.z.abs() < 5e-3, "box moved sideways or up: {moved:?}");
    assert!(report.max_push_tracking_error_m < 5e-3, "tracking {}", report.max_push_tracking_error_m);
    // The tip came down to about 1 cm and never exceeded the Cartesian limit.
    let min_z = report.tip_path_in_world.iter().map(|(_, p)| p.z).fold(f64::INFINITY, f64::min);
    assert!((min_z - 0.01).abs() < 4e-3, "lowest tip height {min_z}");
    let dt = scene.dt_s();
    let max_speed = report.tip_path_in_world.windows(2).map(|w| (w[1].1 - w[0].1).norm() / dt).fold(0.0, f64::max);
    assert!(max_speed < 0.5, "tip speed peaked at {max_speed} m/s");
    assert!(report.planned_tip_path_in_world.len() > 30);
}

#[test]
fn unreachable_push_is_an_error_and_nothing_moves() {
    let mut scene = Scene::new(&SceneSpec::with_objects(6, vec![ObjectSpec::new(Category::Box)])).unwrap();
    let q0 = scene.robot_joint_positions().unwrap();
    let steps = scene.steps();
    let err = scene.execute_push(&Push::new([0.3, 0.0], [0.9, 0.0]), &PushParams::default()).unwrap_err();
    assert!(matches!(err, SimError::Unreachable { .. }), "{err:?}");
    assert_eq!(scene.steps(), steps);
    assert_eq!(scene.robot_joint_positions().unwrap(), q0);
    let too_fast = PushParams { speed_m_s: 0.8, ..PushParams::default() };
    assert!(matches!(
        scene.execute_push(&Push::new([-0.2, 0.0], [-0.1, 0.0]), &too_fast),
        Err(SimError::InvalidArgument { .. })
    ));
}

#[test]
fn off_centre_push_turns_the_box_the_way_the_torque_says() {
    // Regression for rapier's default `Simplified` friction, whose twist
    // constraint kept a box pushed at its corner from turning (0.3°).
    // Pushing +x at y = +2.5 cm (box half-width 3 cm) gives a torque
    // τ_z = −y·F_x < 0, so the yaw must decrease noticeably.
    let mut scene =
        Scene::new(&SceneSpec::with_objects(6, vec![ObjectSpec::at(Category::Box, -0.1, 0.0, 0.0)])).unwrap();
    let yaw_of = |scene: &Scene| {
        let r = scene.pose_in_world(1).unwrap().rotation.to_rotation_matrix();
        r[(1, 0)].atan2(r[(0, 0)])
    };
    let before = yaw_of(&scene);
    scene.execute_push(&Push::new([-0.2, 0.025], [-0.04, 0.025]), &PushParams::default()).unwrap();
    let turned = yaw_of(&scene) - before;
    eprintln!("box turned {:.1}°", turned.to_degrees());
    assert!(turned < -10f64.to_radians(), "box turned {:.1}°", turned.to_degrees());
}

#[test]
fn a_wider_rod_sweeps_what_the_default_rod_passes_by() {
    // A push along +x whose line passes 2 cm beside the box: the default
    // 1 cm rod clears it by 1 cm, a 3 cm rod overlaps it by 1 cm.
    let moved_with = |radius_m: f64| {
        let spec = SceneSpec {
            pusher_radius_m: radius_m,
            ..SceneSpec::with_objects(6, vec![ObjectSpec::at(Category::Box, -0.1, 0.0, 0.0)])
        };
        let mut scene = Scene::new(&spec).unwrap();
        let half_y = scene.objects()[0].bodies[0].geometry.half_extents_m.y;
        let before = scene.pose_in_world(1).unwrap().translation.vector;
        let y = half_y + 0.02;
        scene.execute_push(&Push::new([-0.2, y], [-0.03, y]), &PushParams::default()).unwrap();
        (scene.pose_in_world(1).unwrap().translation.vector - before).norm()
    };
    let (thin, wide) = (moved_with(sim_rapier::GEN3_PUSHER_RADIUS_M), moved_with(0.03));
    eprintln!("box moved {:.1} mm by the 1 cm rod, {:.1} mm by the 3 cm rod", 1e3 * thin, 1e3 * wide);
    assert!(thin < 5e-3, "the 1 cm rod moved the box {thin} m");
    assert!(wide > 0.02, "the 3 cm rod moved the box only {wide} m");
    let bad = SceneSpec { pusher_radius_m: 0.2, ..SceneSpec::with_objects(6, vec![ObjectSpec::new(Category::Box)]) };
    assert!(matches!(Scene::new(&bad), Err(SimError::InvalidArgument { argument: "SceneSpec::pusher_radius_m", .. })));
}

#[test]
fn a_paddle_held_across_the_push_sweeps_what_the_rod_passes_by_in_any_direction() {
    // Push lines 4.5 cm beside the box, along +x and along +y: the 1 cm rod
    // clears the box by 3.5 cm both times; a 12 cm paddle (reaching 6 cm to
    // each side when its face is across the push) overlaps it by 1.5 cm.
    // Held at a fixed yaw instead, it would pass edge-on (1 cm) one of the
    // two times and miss.
    let moved_with = |width_m: f64, along_y: bool| {
        let spec = SceneSpec {
            pusher_width_m: width_m,
            ..SceneSpec::with_objects(6, vec![ObjectSpec::at(Category::Box, -0.1, 0.0, 0.0)])
        };
        let mut scene = Scene::new(&spec).unwrap();
        let half = scene.objects()[0].bodies[0].geometry.half_extents_m;
        let before = scene.pose_in_world(1).unwrap().translation.vector;
        let push = if along_y {
            let x = -0.1 + half.x + 0.045;
            Push::new([x, -half.y - 0.08], [x, half.y - 0.03])
        } else {
            let y = half.y + 0.045;
            Push::new([-0.1 - half.x - 0.08, y], [-0.1 + half.x - 0.03, y])
        };
        scene.execute_push(&push, &PushParams::default()).unwrap();
        (scene.pose_in_world(1).unwrap().translation.vector - before).norm()
    };
    for along_y in [false, true] {
        let (rod, paddle) = (moved_with(0.0, along_y), moved_with(0.12, along_y));
        eprintln!(
            "push along {}: box moved {:.1} mm by the rod, {:.1} mm by the paddle",
            if along_y { "y" } else { "x" },
            1e3 * rod,
            1e3 * paddle
        );
        assert!(rod < 5e-3, "the rod moved the box {rod} m");
        assert!(paddle > 0.02, "the paddle moved the box only {paddle} m");
    }
    let bad = SceneSpec { pusher_width_m: 0.5, ..SceneSpec::with_objects(6, vec![ObjectSpec::new(Category::Box)]) };
    assert!(matches!(Scene::new(&bad), Err(SimError::InvalidArgument { argument: "SceneSpec::pusher_width_m", .. })));
}

#[test]
fn a_push_too_slow_to_finish_in_the_time_limit_is_refused_and_nothing_moves() {
    let mut scene =
        Scene::new(&SceneSpec::with_objects(6, vec![ObjectSpec::at(Category::Box, -0.1, 0.0, 0.0)])).unwrap();
    let steps = scene.steps();
    let q = scene.robot_joint_positions().unwrap();
    let push = Push::new([-0.2, 0.0], [0.0, 0.0]);
    // 0.2 m at 1 mm/s is 200 s of simulated time, over MAX_PUSH_DURATION_S.
    let slow = PushParams { speed_m_s: 1e-3, ..PushParams::default() };
    let err = scene.execute_push(&push, &slow).expect_err("too slow");
    assert!(matches!(err, SimError::InvalidArgument { argument: "speed_m_s", .. }), "{err}");
    assert_eq!(scene.steps(), steps);
    assert_eq!(scene.robot_joint_positions().unwrap(), q);
    // 5 mm/s (40 s) is inside the limit and runs.
    let fine = PushParams { speed_m_s: 5e-3, ..PushParams::default() };
    const { assert!(sim_rapier::MAX_PUSH_DURATION_S > 40.0) };
    assert!(scene.execute_push(&push, &fine).is_ok());
}
