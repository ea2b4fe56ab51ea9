use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim_rapier::{GEN3_HOME_Q, IkParams, IkTarget, RobotModel, SceneSpec, SimError, solve_tool_ik};

#[test]
fn ik_reaches_fifty_random_table_targets_within_2mm() {
    let model = RobotModel::gen3().unwrap();
    let spec = SceneSpec::default();
    let base = spec.robot_base_xy_m;
    let limits = model.joint_limits_rad();
    let mut rng = ChaCha8Rng::seed_from_u64(50);
    let params = IkParams::default();
    let mut q_seed = GEN3_HOME_Q.to_vec();
    let mut worst: f64 = 0.0;
    for k in 0..50 {
        // Reachable targets on the table: 0.3–0.62 m from the base, within ±1 rad of +x, 1–12 cm high.
        let r: f64 = rng.random_range(0.3..0.62);
        let a: f64 = rng.random_range(-1.0..1.0);
        let (x, y) = (base[0] + r * a.cos(), base[1] + r * a.sin());
        let (x, y) = (x.clamp(-0.48, 0.48), y.clamp(-0.38, 0.38));
        let z: f64 = rng.random_range(0.01..0.12);
        let target = IkTarget::pointing_down(Point3::new(x - base[0], y - base[1], z));
        let sol = solve_tool_ik(&model, &target, &q_seed, &params).unwrap_or_else(|e| panic!("target {k}: {e}"));
        let reached = model.forward_kinematics(&sol.q).unwrap().tool_point_in_base;
        let err = (reached - target.tool_point_in_base).norm();
        worst = worst.max(err);
        assert!(err <= 2e-3, "target {k}: error {err}");
        assert!(sol.pointing_error_rad < 0.01);
        for (q, (lo, hi)) in sol.q.iter().zip(&limits) {
            assert!(q >= lo && q <= hi, "joint limits violated: {:?}", sol.q);
        }
        q_seed = sol.q;
    }
    eprintln!("worst IK error over 50 targets: {worst:.2e} m");
}

#[test]
fn ik_reports_unreachable_target() {
    let model = RobotModel::gen3().unwrap();
    let target = IkTarget::pointing_down(Point3::new(1.5, 0.0, 0.0));
    let err = solve_tool_ik(&model, &target, &GEN3_HOME_Q, &IkParams::default()).unwrap_err();
    assert!(matches!(err, SimError::Unreachable { .. }), "{err:?}");
}

#[test]
fn ik_holds_a_given_tool_x_axis_over_the_table() {
    // A paddle held across a push: the tool points down and its x axis lies
    // along the push direction, checked by forward kinematics.
    let model = RobotModel::gen3().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(51);
    let mut q_seed = GEN3_HOME_Q.to_vec();
    for k in 0..30 {
        let r: f64 = rng.random_range(0.3..0.6);
        let a: f64 = rng.random_range(-0.8..0.8);
        let yaw: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let along = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
        let target = IkTarget::pointing_down(Point3::new(r * a.cos(), r * a.sin(), rng.random_range(0.005..0.12)))
            .with_tool_x(along);
        let sol = solve_tool_ik(&model, &target, &q_seed, &IkParams::default())
            .unwrap_or_else(|e| panic!("target {k} (yaw {yaw:.2}): {e}"));
        let poses = model.forward_kinematics(&sol.q).unwrap();
        let tip = poses.tip_in_base();
        assert!((poses.tool_point_in_base - target.tool_point_in_base).norm() <= 2e-3, "target {k}");
        assert!((tip * Vector3::z()).dot(&-Vector3::z()) > 0.9999, "target {k}: axis not down");
        assert!(
            (tip * Vector3::x()).dot(&along) > 0.9999,
            "target {k}: x axis {:?} not along {along:?}",
            tip * Vector3::x()
        );
        q_seed = sol.q;
    }
    // An x axis parallel to the tool axis cannot be held.
    let bad = IkTarget::pointing_down(Point3::new(0.4, 0.0, 0.05)).with_tool_x(Vector3::z());
    assert!(matches!(
        solve_tool_ik(&model, &bad, &GEN3_HOME_Q, &IkParams::default()),
        Err(SimError::InvalidArgument { .. })
    ));
}
