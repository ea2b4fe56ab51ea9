//! The push and pick-and-place skills share one trajectory module
//! (`trajectory.rs`: knots, transits, straight segments, the motor loop).
//! These fingerprints were recorded from the skills as they were before they
//! shared it: every bit of what the arm and the objects did must stay the
//! same. A deliberate change to the motion records them again (the failure
//! message prints the new value).

use std::ops::ControlFlow;

use sim_rapier::{
    Category, GripperGeometry, ObjectSpec, PickPlace, PickPlaceParams, Push, PushParams, Scene, SceneSpec,
};

/// FNV-1a over the bits of every value.
#[derive(Default)]
struct Fingerprint(u64);

impl Fingerprint {
    fn add(&mut self, v: f64) {
        if self.0 == 0 {
            self.0 = 0xcbf2_9ce4_8422_2325;
        }
        for b in v.to_bits().to_le_bytes() {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }

    /// The arm's joints, the simulator's step count and every object's pose.
    fn add_scene(&mut self, scene: &Scene) {
        scene.robot_joint_positions().unwrap().into_iter().for_each(|q| self.add(q));
        self.add(scene.steps() as f64);
        for o in scene.objects() {
            let pose = scene.pose_in_world(o.instance_id).unwrap();
            pose.translation.vector.iter().chain(pose.rotation.coords.iter()).for_each(|v| self.add(*v));
        }
    }
}

fn push_fingerprint(pusher_width_m: f64, stop_at_m: Option<f64>) -> u64 {
    let spec =
        SceneSpec { pusher_width_m, ..SceneSpec::with_objects(6, vec![ObjectSpec::at(Category::Box, -0.1, 0.0, 0.0)]) };
    let mut scene = Scene::new(&spec).unwrap();
    let mut f = Fingerprint::default();
    let push = Push::new([-0.2, 0.02], [-0.03, -0.01]);
    let report = scene
        .execute_push_observed(&push, &PushParams::default(), |_, step| match (stop_at_m, step.push_progress_m) {
            (Some(stop), Some(s)) if s >= stop => ControlFlow::Break(()),
            _ => ControlFlow::Continue(()),
        })
        .unwrap();
    for p in &report.planned_tip_path_in_world {
        p.iter().for_each(|v| f.add(*v));
    }
    for (t, p) in &report.tip_path_in_world {
        f.add(*t);
        p.iter().for_each(|v| f.add(*v));
    }
    f.add(report.max_push_tracking_error_m);
    f.add(report.steps as f64);
    f.add(report.sim_duration_s);
    f.add_scene(&scene);
    f.0
}

fn pick_place_fingerprint(grasp_m: [f64; 3]) -> u64 {
    let spec = SceneSpec {
        gripper: Some(GripperGeometry::default()),
        ..SceneSpec::with_objects(3, vec![ObjectSpec::at(Category::Box, 0.0, 0.0, 0.0)])
    };
    let mut scene = Scene::new(&spec).unwrap();
    let pick = PickPlace::new(grasp_m, 0.2, [0.08, -0.1, grasp_m[2] + 0.004], 0.9);
    let report = scene.execute_pick_place(&pick, &PickPlaceParams::default()).unwrap();
    let mut f = Fingerprint::default();
    f.add(report.steps as f64);
    f.add(report.sim_duration_s);
    f.add(report.grasp_opening_m.unwrap_or(-1.0));
    f.add(format!("{:?}", report.outcome).len() as f64);
    f.add_scene(&scene);
    f.0
}

#[test]
fn the_push_moves_exactly_as_before_the_shared_trajectory() {
    let got = [push_fingerprint(0.0, None), push_fingerprint(0.12, None), push_fingerprint(0.0, Some(0.06))];
    assert_eq!(
        got,
        [0x7826_a43e_3a1a_63d6, 0x1ed3_c456_a9fa_11d5, 0x5c89_8adf_1e00_de44],
        "rod, paddle, rod stopped part-way: {got:#018x?}"
    );
}

#[test]
fn the_pick_and_place_moves_exactly_as_before_the_shared_trajectory() {
    let top = 2.0
        * Scene::new(&SceneSpec::with_objects(3, vec![ObjectSpec::at(Category::Box, 0.0, 0.0, 0.0)]))
            .unwrap()
            .pose_in_world(1)
            .unwrap()
            .translation
            .z;
    // A grasp that holds and one that closes on nothing.
    let got = [pick_place_fingerprint([0.0, 0.0, top - 0.025]), pick_place_fingerprint([0.1, 0.15, 0.03])];
    assert_eq!(got, [0x5681_bf0e_57d2_2171, 0x79e1_13ff_8496_f940], "placed, missed: {got:#018x?}");
}
