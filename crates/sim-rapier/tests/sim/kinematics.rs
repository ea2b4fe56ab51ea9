use nalgebra::{Isometry3, Vector3};
use sim_rapier::{Category, GEN3_END_EFFECTOR_LINK, GEN3_HOME_Q, ObjectSpec, RobotModel, Scene, SceneSpec};

#[test]
fn end_effector_at_zero_matches_published_composition() {
    let model = RobotModel::gen3().unwrap();
    let ee = model.link_pose_in_base(GEN3_END_EFFECTOR_LINK, &[0.0; 7]).unwrap();
    let t = ee.translation.vector;
    assert!((t - Vector3::new(0.0, -0.0249, 1.1874)).norm() < 1e-4, "{t}");
    assert!(ee.rotation.angle() < 1e-6, "orientation {:?}", ee.rotation);
}

fn assert_close(a: &Isometry3<f64>, b: &Isometry3<f64>, tol_m: f64, tol_rad: f64) {
    let dt = (a.translation.vector - b.translation.vector).norm();
    let dr = a.rotation.angle_to(&b.rotation);
    assert!(dt < tol_m && dr < tol_rad, "translation error {dt:.2e} m, rotation error {dr:.2e} rad\n{a}\n{b}");
}

#[test]
fn forward_kinematics_matches_rapier_link_poses() {
    let mut scene = Scene::new(&SceneSpec::with_objects(0, vec![ObjectSpec::new(Category::Box)])).unwrap();
    let model = scene.robot().model().clone();
    let base = *scene.robot().base_in_world();
    for q in [vec![0.0; 7], GEN3_HOME_Q.to_vec(), vec![0.3, -0.4, 1.0, 0.8, -1.2, 0.7, 2.0]] {
        scene.teleport_robot(&q).unwrap();
        let q_rapier = scene.robot_joint_positions().unwrap();
        for (a, b) in q_rapier.iter().zip(&q) {
            assert!((a - b).abs() < 1e-3, "rapier q {q_rapier:?} vs {q:?}");
        }
        let poses = model.forward_kinematics(&q_rapier).unwrap();
        for (link, pose_in_base) in &poses.links_in_base {
            let rapier = scene.robot_link_pose_in_world(link).unwrap();
            assert_close(&(base * pose_in_base), &rapier, 2e-4, 1e-3);
        }
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let model = RobotModel::gen3().unwrap();
    let q = vec![0.2, 0.5, 2.8, -1.7, 0.3, -0.9, 1.4];
    let (poses, jac) = model.tool_jacobian(&q).unwrap();
    let h = 1e-6;
    for i in 0..7 {
        let mut qp = q.clone();
        qp[i] += h;
        let p = model.forward_kinematics(&qp).unwrap().tool_point_in_base;
        let fd = (p - poses.tool_point_in_base) / h;
        assert!((fd - jac.linear.column(i)).norm() < 1e-5, "column {i}");
    }
}
