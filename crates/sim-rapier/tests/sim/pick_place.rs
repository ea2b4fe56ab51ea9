//! The pick-and-place skill against the simulator's own ground truth.

use sim_rapier::{
    Category, GraspOutcome, GripperGeometry, ObjectSpec, PadSpec, PickPlace, PickPlaceParams, Scene, SceneSpec,
    SimError,
};

fn gripper_scene(objects: Vec<ObjectSpec>) -> Scene {
    let spec = SceneSpec { gripper: Some(GripperGeometry::default()), ..SceneSpec::with_objects(3, objects) };
    Scene::new(&spec).unwrap()
}

#[test]
fn a_box_is_carried_to_the_place_pose_and_turned_with_the_gripper() {
    let mut scene = gripper_scene(vec![ObjectSpec::at(Category::Box, 0.0, 0.0, 0.0)]);
    let before = scene.pose_in_world(1).unwrap();
    let top = 2.0 * before.translation.z;
    let grasp = [0.0, 0.0, top - 0.025];
    let place = [0.1, -0.12, top - 0.025 + 0.004];
    let report =
        scene.execute_pick_place(&PickPlace::new(grasp, 0.0, place, 0.6), &PickPlaceParams::default()).unwrap();
    assert_eq!(report.outcome, GraspOutcome::Placed { instance_id: 1 });
    let after = scene.pose_in_world(1).unwrap();
    let (dx, dy) = (after.translation.x - 0.1, after.translation.y + 0.12);
    let (_, _, yaw) = after.rotation.euler_angles();

    assert!(dx.hypot(dy) < 0.01, "placed {:.1} mm from the place pose", 1e3 * dx.hypot(dy));
    assert!((yaw - 0.6).abs() < 0.05, "yaw {yaw}");
    assert!((after.translation.z - before.translation.z).abs() < 0.003, "not resting on the table");
    let width = report.grasp_opening_m.unwrap();
    let box_width = 2.0 * scene.object(1).unwrap().bodies[0].geometry.half_extents_m.y;
    assert!((width - box_width).abs() < 0.006, "grasped at {width} m across a {box_width} m box");
}

#[test]
fn closing_on_nothing_is_a_miss_and_moves_no_object() {
    let mut scene = gripper_scene(vec![ObjectSpec::at(Category::Box, 0.0, 0.0, 0.0)]);
    let before = scene.pose_in_world(1).unwrap();
    let pick = PickPlace::new([0.1, 0.15, 0.03], 0.0, [0.1, -0.1, 0.03], 0.0);
    let report = scene.execute_pick_place(&pick, &PickPlaceParams::default()).unwrap();
    assert_eq!(report.outcome, GraspOutcome::Missed);
    assert!(report.grasp_opening_m.is_none());
    let after = scene.pose_in_world(1).unwrap();
    assert!((after.translation.vector - before.translation.vector).norm() < 1e-3);
}

#[test]
fn an_unreachable_place_is_an_error_before_anything_moves() {
    let mut scene = gripper_scene(vec![ObjectSpec::at(Category::Box, 0.0, 0.0, 0.0)]);
    let (q, steps) = (scene.robot_joint_positions().unwrap(), scene.steps());
    let pick = PickPlace::new([0.0, 0.0, 0.03], 0.0, [1.5, 0.0, 0.03], 0.0);
    let err = scene.execute_pick_place(&pick, &PickPlaceParams::default()).unwrap_err();
    assert!(matches!(err, SimError::Unreachable { .. }), "{err}");
    assert_eq!(scene.steps(), steps);
    assert_eq!(scene.robot_joint_positions().unwrap(), q);
    // A scene with the rod has no gripper to pick with.
    let mut rod = Scene::new(&SceneSpec::with_objects(3, vec![ObjectSpec::new(Category::Box)])).unwrap();
    let err = rod.execute_pick_place(&pick, &PickPlaceParams::default()).unwrap_err();
    assert!(err.to_string().contains("gripper"), "{err}");
}

#[test]
fn a_mug_on_a_box_is_picked_and_set_upright_on_a_pad() {
    let pad = PadSpec::at(0.1, -0.12, 0.06);
    let spec = SceneSpec {
        gripper: Some(GripperGeometry::default()),
        pads: vec![pad],
        ..SceneSpec::with_objects(
            4,
            vec![ObjectSpec::at(Category::Box, 0.0, 0.05, 0.0), ObjectSpec::at(Category::Mug, 0.0, 0.05, 0.0).on(1)],
        )
    };
    let mut scene = Scene::new(&spec).unwrap();
    let mug = scene.pose_in_world(2).unwrap();
    let box_top = 2.0 * scene.pose_in_world(1).unwrap().translation.z;
    let mug_half_height = scene.object(2).unwrap().bodies[0].geometry.half_extents_m.z;
    assert!((mug.translation.z - (box_top + mug_half_height)).abs() < 0.003, "the mug does not rest on the box");
    // Close across the mug's body, not its handle (the handle points along +x).
    let grasp = [mug.translation.x, mug.translation.y, mug.translation.z + mug_half_height - 0.03];
    let lift = grasp[2] - mug.translation.z;
    let place = [0.1, -0.12, pad.height_m + mug_half_height + lift + 0.003];
    let report =
        scene.execute_pick_place(&PickPlace::new(grasp, 0.0, place, 0.0), &PickPlaceParams::default()).unwrap();
    assert_eq!(report.outcome, GraspOutcome::Placed { instance_id: 2 });
    let after = scene.pose_in_world(2).unwrap();
    let tilt = (after.rotation * nalgebra::Vector3::z()).z.acos();
    let off_pad = (after.translation.x - 0.1).hypot(after.translation.y + 0.12);
    assert!(tilt < 0.05, "tilted {tilt} rad");
    assert!(off_pad < 0.01, "{off_pad} m from the pad centre");
    assert!((after.translation.z - (pad.height_m + mug_half_height)).abs() < 0.003, "not resting on the pad");
}

#[test]
fn pick_and_place_is_deterministic() {
    let run = || {
        let mut scene = gripper_scene(vec![ObjectSpec::at(Category::Shoe, 0.0, 0.0, 0.3)]);
        let pose = scene.pose_in_world(1).unwrap();
        let top = 2.0 * pose.translation.z;
        let pick = PickPlace::new([0.0, 0.0, top - 0.03], 0.3, [0.05, 0.1, top - 0.027], -0.4);
        let report = scene.execute_pick_place(&pick, &PickPlaceParams::default()).unwrap();
        (report.outcome, scene.pose_in_world(1).unwrap())
    };
    let (a, b) = (run(), run());
    assert!(matches!(a.0, GraspOutcome::Placed { instance_id: 1 }), "{:?}", a.0);
    assert_eq!(a, b);
}
