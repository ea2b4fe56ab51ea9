//! The pick-and-place tasks and the segmenter-id mode, against the
//! simulator's ground truth.

use d3fields::rearrange::{
    MUG_PAD_RADIUS_M, PICK_PLACE_WORKSPACE_M, PickPlaceTaskParams, RearrangeParams, Skill, Task, TaskSpec, run_episode,
};
use sim_rapier::{Category, Scene, SegmenterIds};

#[test]
fn pick_and_place_tasks_are_seeded_and_lay_out_clear_starts_and_goals() {
    // One reach box: the place TCP is kept in the box the starts are drawn in.
    let reach = PickPlaceTaskParams::default().reach_xy_m;
    assert_eq!(reach, PICK_PLACE_WORKSPACE_M.map(|axis| axis.map(|v| v as f32)));
    let inside = |o: &d3fields::rearrange::TaskObject| {
        (reach[0][0]..=reach[0][1]).contains(&(o.start.x_m as f32))
            && (reach[1][0]..=reach[1][1]).contains(&(o.start.y_m as f32))
    };
    for seed in 0..20 {
        let shoes = TaskSpec::new(Task::ShoeRow, seed).unwrap();
        assert_eq!(shoes, TaskSpec::new(Task::ShoeRow, seed).unwrap());
        assert_eq!(Task::ShoeRow.skill(), Skill::PickPlace);
        assert_eq!(shoes.objects.len(), 3);
        assert!(shoes.objects.iter().all(|o| o.category == Category::Shoe && o.interchangeable));
        // The goal slots form a row: consecutive slots 12.5 cm apart.
        for w in shoes.objects.windows(2) {
            let d = (w[0].goal.x_m - w[1].goal.x_m).hypot(w[0].goal.y_m - w[1].goal.y_m);
            assert!((d - 0.125).abs() < 1e-9, "seed {seed}: slots {d} m apart");
        }
        let mugs = TaskSpec::new(Task::MugPads, seed).unwrap();
        assert!(shoes.objects.iter().chain(&mugs.objects).all(inside), "seed {seed}: a start out of reach");
        assert_eq!(mugs.objects[0].category, Category::Box);
        assert_eq!(mugs.objects[1].start_on, Some(0), "the first mug starts on the box");
        assert_eq!(mugs.pads.len(), mugs.objects.len() - 1);
        for (mug, pad) in mugs.objects[1..].iter().zip(&mugs.pads) {
            assert!((mug.goal.x_m - pad.position_xy_m[0]).hypot(mug.goal.y_m - pad.position_xy_m[1]) < 1e-12);
            assert!(mug.goal_support_m > 0.0);
        }
    }
    // In the scene, each object rests where the task says: a mug on its box,
    // the rest on the table, none on another.
    for seed in 0..3 {
        for task in [Task::ShoeRow, Task::MugPads] {
            let spec = TaskSpec::new(task, seed).unwrap();
            let scene = Scene::new(&spec.scene_spec()).unwrap();
            for (i, o) in spec.objects.iter().enumerate() {
                let pose = scene.pose_in_world(i as u16 + 1).unwrap();
                let h = scene.object(i as u16 + 1).unwrap().bodies[0].geometry.half_extents_m.z;
                let support = o.start_on.map_or(0.0, |k| {
                    let below = scene.object(k as u16 + 1).unwrap().bodies[0].geometry.half_extents_m.z;
                    scene.pose_in_world(k as u16 + 1).unwrap().translation.z + below
                });
                let planar = (pose.translation.x - o.start.x_m).hypot(pose.translation.y - o.start.y_m);
                assert!((pose.translation.z - support - h).abs() < 0.004, "{task} seed {seed} object {i}: z");
                assert!(planar < 0.01, "{task} seed {seed} object {i}: {planar} m from its start");
            }
        }
    }
}

#[test]
fn a_short_mug_pads_episode_sets_every_mug_upright_on_a_pad() {
    let spec = TaskSpec::new(Task::MugPads, 0).unwrap();
    let params = RearrangeParams::default();
    let params = RearrangeParams {
        pick_place: d3fields::rearrange::PickPlaceTaskParams { budget: 3, ..params.pick_place.clone() },
        ..params
    };
    let r = run_episode(&spec, &params, None, None).unwrap();
    assert!(r.pushes.len() <= 3);
    assert!(r.success, "final error {} mm", 1e3 * r.final_error_m);
    for (i, (position_m, _)) in r.final_planar_error.iter().enumerate().skip(1) {
        assert!(*position_m < MUG_PAD_RADIUS_M, "mug {i} is {position_m} m from its pad");
    }
}

#[test]
fn a_short_shoe_row_episode_with_segmenter_ids_fills_the_row() {
    let spec = TaskSpec::new(Task::ShoeRow, 1).unwrap();
    let base = RearrangeParams::default();
    let params = RearrangeParams {
        segmenter: Some(SegmenterIds { seed: 1, ..SegmenterIds::default() }),
        pick_place: d3fields::rearrange::PickPlaceTaskParams { budget: 3, ..base.pick_place.clone() },
        ..base
    };
    let r = run_episode(&spec, &params, None, None).unwrap();
    assert_eq!(r.pushes.len(), 3);
    assert!(r.success, "final error {} mm", 1e3 * r.final_error_m);
    // Each place lowered the ground-truth error: the ids kept by the tracked
    // keypoints still name the objects the planner means.
    for p in &r.pushes {
        assert!(p.error_after_m < p.error_before_m - 0.05, "{p:?}");
    }
}

#[test]
fn a_short_desk_episode_follows_its_two_goal_images_in_order() {
    let spec = TaskSpec::new(Task::Desk, 1).unwrap();
    assert_eq!(spec.goal_images.len(), 2);
    let base = RearrangeParams::default();
    let params = RearrangeParams {
        pick_place: d3fields::rearrange::PickPlaceTaskParams { budget: 3, ..base.pick_place.clone() },
        ..base
    };
    let r = run_episode(&spec, &params, None, None).unwrap();
    assert!(r.success, "final error {} mm", 1e3 * r.final_error_m);
    // The mug (the second image) is placed last: the last place starts where it stood.
    let last = r.pushes.last().unwrap();
    let mug = &spec.objects[2];
    assert!((last.push[0] as f64 - mug.start.x_m).hypot(last.push[1] as f64 - mug.start.y_m) < 0.06, "{last:?}");
}
