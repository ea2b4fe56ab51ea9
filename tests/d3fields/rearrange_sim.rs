//! The rearrangement loop and its parts, checked against the simulator's
//! ground truth and independent computations.

use d3fields::rearrange::{
    PlannerParams, RearrangeParams, Task, TaskSpec, convex_hull, debris_proposals, debris_region_radius_m, goal_cost,
    goal_region, proposals, ray_at_height, reference_camera, region_on_table, render_goals, run_episode,
    signed_distance, wrap,
};
use d3fields_core::keypoints::{KeypointParams, sample_keypoints};
use nalgebra::Point3;
use sim_rapier::{RenderParams, Scene};

use super::common::{field_of, rig};

#[test]
fn tasks_are_seeded_and_within_their_ranges() {
    for seed in 0..30 {
        let a = TaskSpec::new(Task::PushSingle, seed).unwrap();
        assert_eq!(a, TaskSpec::new(Task::PushSingle, seed).unwrap());
        let o = &a.objects[0];
        let d = (o.goal.x_m - o.start.x_m).hypot(o.goal.y_m - o.start.y_m);
        assert!((0.1..=0.25).contains(&d), "seed {seed}: distance {d}");
        assert!(wrap(o.goal.yaw_rad - o.start.yaw_rad).abs() <= std::f64::consts::FRAC_PI_2 + 1e-9);
        let multi = TaskSpec::new(Task::PushMulti, seed).unwrap();
        assert!((2..=3).contains(&multi.objects.len()));
        for (i, p) in multi.objects.iter().enumerate() {
            for q in &multi.objects[i + 1..] {
                assert!((p.start.x_m - q.start.x_m).hypot(p.start.y_m - q.start.y_m) > 0.1);
                assert!((p.goal.x_m - q.goal.x_m).hypot(p.goal.y_m - q.goal.y_m) > 0.1);
            }
        }
        let comp = TaskSpec::new(Task::Compositional, seed).unwrap();
        let shown: Vec<usize> = comp.goal_images.iter().flat_map(|g| g.objects.clone()).collect();
        assert_eq!(comp.goal_images.len(), 2);
        assert_eq!(shown, (0..comp.objects.len()).collect::<Vec<_>>(), "every object in exactly one image");
    }
    assert!("push_multi".parse::<Task>().is_ok() && "pushmulti".parse::<Task>().is_err());
}

#[test]
fn signed_distance_to_the_hull_matches_brute_force() {
    // A T-shaped point set: the hull covers the notches.
    let mut points = Vec::new();
    for i in 0..=12 {
        for j in 0..=2 {
            points.push([i as f32 * 0.01 - 0.06, 0.04 + j as f32 * 0.01]);
        }
    }
    for i in 0..=2 {
        for j in 0..=6 {
            points.push([i as f32 * 0.01 - 0.01, j as f32 * 0.01 - 0.03]);
        }
    }
    let hull = convex_hull(points.clone());
    // Every point is inside or on the hull; hull vertices are input points.
    assert!(points.iter().all(|p| signed_distance(&hull, *p) <= 1e-6));
    assert!(hull.iter().all(|h| points.contains(h)));
    // Far away, the distance is the distance to the nearest hull vertex or
    // edge: compare with a dense sampling of the hull's boundary.
    for q in [[0.2f32, 0.0], [0.0, -0.2], [-0.15, 0.1], [0.07, 0.07]] {
        let mut best = f32::INFINITY;
        for k in 0..hull.len() {
            let (a, b) = (hull[k], hull[(k + 1) % hull.len()]);
            for s in 0..=1000 {
                let t = s as f32 / 1000.0;
                best = best.min((q[0] - a[0] - t * (b[0] - a[0])).hypot(q[1] - a[1] - t * (b[1] - a[1])));
            }
        }
        assert!((signed_distance(&hull, q) - best).abs() < 1e-4, "{q:?}: {} vs {best}", signed_distance(&hull, q));
    }
    // The notch between the bar and the stem is inside the hull.
    assert!(signed_distance(&hull, [-0.03, 0.02]) < 0.0);
}

#[test]
fn the_goal_pixel_ray_meets_the_table_where_the_point_projects() {
    let cam = reference_camera().unwrap();
    for p in [Point3::new(0.1, -0.05, 0.03), Point3::new(-0.2, 0.15, 0.0), Point3::new(0.0, 0.0, 0.1)] {
        let (u, v, _) = cam.project(p);
        let q = ray_at_height(&cam, [u as f32, v as f32], p.z).unwrap();
        assert!((q[0] - p.x).abs() < 1e-4 && (q[1] - p.y).abs() < 1e-4, "{p:?} → {q:?}");
    }
}

/// Keypoints moved onto the true goal pose cost less than where they start,
/// and the proposals push from outside the object toward the goal.
#[test]
fn the_goal_image_cost_is_lowest_at_the_true_goal_pose() {
    for seed in [0, 1, 2] {
        let task = TaskSpec::new(Task::PushSingle, seed).unwrap();
        let scene = Scene::new(&task.scene_spec()).unwrap();
        let params = RearrangeParams::default();
        let goals = render_goals(&task, &reference_camera().unwrap(), &RenderParams::default()).unwrap();
        let field = field_of(&scene, &rig(), &RenderParams::default());
        let kp = sample_keypoints(&field, 1, params.keypoint_bounds_m, &KeypointParams::default()).unwrap();
        let goal =
            goal_cost(&[goals[0].view.clone()], std::slice::from_ref(&kp), &params.correspondence, None).unwrap();
        let pose = scene.pose_in_world(1).unwrap();
        // The keypoints as they would be with the object at `goal`.
        let moved_to = |goal: d3fields::rearrange::PlanarPose| -> Vec<[f32; 3]> {
            let transform = goal.at_height(pose.translation.z) * pose.inverse();
            kp.points_in_world
                .iter()
                .map(|p| {
                    let q = transform * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                    [q.x as f32, q.y as f32, q.z as f32]
                })
                .collect()
        };
        let moved = moved_to(task.objects[0].goal);
        let (start, at_goal) = (goal.cost.cost(&kp.points_in_world).unwrap(), goal.cost.cost(&moved).unwrap());
        eprintln!("seed {seed}: cost {start:.0} px² at the start, {at_goal:.0} px² at the true goal pose");
        assert!(at_goal < 0.1 * start, "seed {seed}: {at_goal} vs {start}");
        // Rotating the goal pose by 30° more costs more than the goal pose.
        let goal_pose = task.objects[0].goal;
        let moved_turned = moved_to(d3fields::rearrange::PlanarPose { yaw_rad: goal_pose.yaw_rad + 0.5, ..goal_pose });
        assert!(goal.cost.cost(&moved_turned).unwrap() > at_goal);

        let flat: Vec<f32> = kp.points_in_world.iter().flatten().copied().collect();
        let props = proposals(&flat, &vec![0; kp.points_in_world.len()], &goal.targets_xy, &params.planner);
        assert!(!props.is_empty());
        let hull = convex_hull(kp.points_in_world.iter().map(|p| [p[0], p[1]]).collect());
        let toward = [task.objects[0].goal.x_m - pose.translation.x, task.objects[0].goal.y_m - pose.translation.y];
        let first = props[0];
        assert!(
            signed_distance(&hull, [first[0], first[1]]) > params.planner.clearance_m * 0.9,
            "proposal starts on the object"
        );
        let along = (first[2] - first[0]) as f64 * toward[0] + (first[3] - first[1]) as f64 * toward[1];
        assert!(along > 0.0, "the first proposal pushes toward the goal");
    }
}

/// The README test of the loop: a short `push_single` with few MPPI samples
/// and a small budget at least halves the ground-truth error.
#[test]
fn a_short_push_single_halves_the_ground_truth_error() {
    let task = TaskSpec::new(Task::PushSingle, 0).unwrap();
    let mut params = RearrangeParams { push_budget: 3, ..RearrangeParams::default() };
    params.planner.samples = 32;
    params.planner.iterations = 1;
    let report = run_episode(&task, &params, None, None).unwrap();
    for p in &report.pushes {
        eprintln!(
            "push {:?}: cost {:.0} → {:.0} px², error {:.1} → {:.1} mm, tracking {:.1} mm",
            p.push,
            p.cost_before,
            p.cost_after,
            p.error_before_m * 1e3,
            p.error_after_m * 1e3,
            p.tracking_error_m * 1e3
        );
    }
    // After every push the keypoints are where the true poses put them
    // (tracked, or re-detected when lost), within a centimetre.
    for p in &report.pushes {
        assert!(p.tracking_error_m < 0.01, "tracking error {:.1} mm", p.tracking_error_m * 1e3);
    }
    assert!(report.pushes_executed() >= 1);
    assert!(
        report.final_error_m <= 0.5 * report.initial_error_m,
        "error {:.1} → {:.1} mm",
        report.initial_error_m * 1e3,
        report.final_error_m * 1e3
    );
    // The tracked keypoints agree with the cost the loop reports.
    assert!(report.final_cost < report.initial_cost);
    // Exact descriptors: the matched goal (Eq. 7) is where the true goal pose
    // puts the keypoints up to the two instances' shape difference (the goal
    // image shows another instance): 15 mm per keypoint, 6 mm for the rigid
    // fit here, against a start 23 cm away (a wrong goal pose or keypoint
    // pairing gives errors of that size).
    let belief = report.goal_belief.expect("push_single has a goal belief");
    eprintln!(
        "goal belief: keypoints {:.1} mm weighted mean, rigid fit {:.1} mm; initial error {:.1} mm",
        belief.keypoint_weighted_mean_m * 1e3,
        belief.fit_mean_m * 1e3,
        report.initial_error_m * 1e3
    );
    assert!(belief.fit_mean_m < 0.01 && belief.keypoint_weighted_mean_m < 0.025, "{belief:?}");
    assert!(report.initial_error_m > 0.05, "{}", report.initial_error_m);
}

#[test]
fn two_debris_pushes_gather_pieces_into_the_region() {
    // Seed 6: 140 pieces, a 69 mm region 113 mm away.
    let task = TaskSpec::new(Task::Debris, 6).unwrap();
    let mut params = RearrangeParams { push_budget: 2, ..RearrangeParams::default() };
    params.planner.samples = 16;
    params.planner.iterations = 1;
    let report = run_episode(&task, &params, None, None).unwrap();
    let (before, after) = (report.initial_fraction_inside.unwrap(), report.final_fraction_inside.unwrap());
    eprintln!(
        "debris seed 6: inside {:.0} % → {:.0} %, outside distance {:.1} → {:.1} mm, cost {:.0} → {:.0} px², {} pushes",
        100.0 * before,
        100.0 * after,
        report.initial_error_m * 1e3,
        report.final_error_m * 1e3,
        report.initial_cost,
        report.final_cost,
        report.pushes_executed()
    );
    assert_eq!(report.pushes_executed(), 2);
    // Ground truth: more pieces inside, the rest closer; and the keypoints'
    // region cost agrees.
    assert!(after >= before + 0.05, "inside {before:.2} → {after:.2}");
    assert!(report.final_error_m <= 0.85 * report.initial_error_m);
    assert!(report.final_cost < report.initial_cost);
    assert_eq!(report.success, after >= params.debris.success_fraction);
    // The oracle is refused with a reason.
    let e =
        run_episode(&task, &params.clone().with_dynamics(d3fields::rearrange::DynamicsChoice::Simulator), None, None)
            .unwrap_err();
    assert!(e.to_string().contains("dynamics"), "{e}");
}

#[test]
fn the_debris_goal_image_draws_the_task_disc() {
    let reference = reference_camera().unwrap();
    for seed in 0..3 {
        let task = TaskSpec::new(Task::Debris, seed).unwrap();
        assert!((100..=300).contains(&task.debris_count));
        assert_eq!(task.goal_radius_m, debris_region_radius_m(task.debris_count));
        let (start, goal) = (task.objects[0].start, task.objects[0].goal);
        let d = (goal.x_m - start.x_m).hypot(goal.y_m - start.y_m);
        assert!((0.10..=0.16).contains(&d), "seed {seed}: {d}");
        let goals = render_goals(&task, &reference, &RenderParams::default()).unwrap();
        assert_eq!(goals.len(), 1);
        // What the planner reads back from the image is the task's disc.
        let region = goal_region(&goals[0].view).unwrap();
        let (centre, radius) = region_on_table(&region, 0.0).unwrap();
        assert!(
            (centre[0] - goal.x_m).hypot(centre[1] - goal.y_m) < 0.002,
            "seed {seed}: centre {centre:?} vs {goal:?}"
        );
        assert!((radius - task.goal_radius_m).abs() < 0.002, "seed {seed}: radius {radius} vs {}", task.goal_radius_m);
        // The empty goal table has no debris; the scene has the pieces.
        let scene = Scene::new(&task.scene_spec()).unwrap();
        assert_eq!(scene.object(1).unwrap().bodies.len(), task.debris_count);
    }
}

#[test]
fn debris_proposals_sweep_outlying_keypoints_toward_the_region() {
    let params = PlannerParams::default();
    let centre = [0.0f32, 0.0];
    // A ring of keypoints at 0.15 m around a region of 0.05 m; one inside.
    let mut keypoints: Vec<f32> = (0..24)
        .flat_map(|k| {
            let a = k as f32 * std::f32::consts::TAU / 24.0;
            [0.15 * a.cos(), 0.15 * a.sin(), 0.003]
        })
        .collect();
    keypoints.extend([0.01, 0.0, 0.003]);
    let props = debris_proposals(&keypoints, centre, 0.05, 0.01, 6, &params);
    assert_eq!(props.len(), 6 * 3 * 3);
    for u in &props {
        let (s, e) = ([u[0], u[1]], [u[2], u[3]]);
        // Each starts outside the ring's radius and moves toward the centre.
        assert!(s[0].hypot(s[1]) > 0.15, "{u:?}");
        assert!(e[0].hypot(e[1]) < s[0].hypot(s[1]) - 0.05, "{u:?}");
        let len = (e[0] - s[0]).hypot(e[1] - s[1]);
        assert!(len <= params.max_push_m + 1e-6);
    }
    // Nothing outside: nothing to sweep.
    assert!(debris_proposals(&[0.01, 0.0, 0.0], centre, 0.05, 0.01, 6, &params).is_empty());
    // A paddle's lateral offsets widen by half its centre line: the same
    // directions, starts 2 + 2.5 cm beside the anchor's line instead of 2.
    let paddle = PlannerParams { pusher_half_width_m: 0.05, ..params.clone() };
    let wide = debris_proposals(&keypoints, centre, 0.05, 0.01, 6, &paddle);
    assert_eq!(wide.len(), props.len());
    let lateral = |u: &[f32; 4]| {
        let (dx, dy) = (u[2] - u[0], u[3] - u[1]);
        let len = dx.hypot(dy);
        // Signed distance of the push line from the region's centre.
        (u[0] * dy - u[1] * dx) / len
    };
    // Pushes clamped to the push area (x ≤ 0.16) are left out: clamping moves their lines.
    let widest =
        |v: &[[f32; 4]]| v.iter().filter(|u| u[0] < 0.15 && u[2] < 0.15).map(|u| lateral(u).abs()).fold(0.0, f32::max);
    let (narrow_max, wide_max) = (widest(&props), widest(&wide));
    assert!((narrow_max - 0.02).abs() < 1e-3 && (wide_max - 0.045).abs() < 1e-3, "{narrow_max} {wide_max}");
}

/// A cost that is zero everywhere, so a push's cost is its penalty alone.
struct Zero;

impl d3fields::rearrange::KeypointCost for Zero {
    fn n_keypoints(&self) -> Option<usize> {
        None
    }
    fn cost(&self, _: &[[f32; 3]]) -> d3fields::rearrange::Result<f32> {
        Ok(0.0)
    }
}

#[test]
fn pushes_near_a_waypoint_the_arm_failed_to_reach_are_penalised() {
    use d3fields::rearrange::{Avoidance, PushCost, UNREACHABLE_RADIUS_M};
    // 1.2 m from the base: the first waypoint, over the start, fails.
    let mut scene = Scene::new(&sim_rapier::SceneSpec::default()).unwrap();
    let far = sim_rapier::Push::new([0.6, 0.3], [0.5, 0.3]);
    let Err(sim_rapier::SimError::Unreachable { target_m, .. }) =
        scene.execute_push(&far, &sim_rapier::PushParams::default())
    else {
        panic!("a push 1.2 m from the base was executed");
    };
    assert!((target_m[0] - 0.6).abs() < 1e-9 && (target_m[1] - 0.3).abs() < 1e-9, "failed at {target_m:?}");
    let params = PlannerParams::default();
    let keypoints = [-0.2f32, -0.2, 0.01];
    let mut avoid = Avoidance::new();
    let near = [0.6 - 0.9 * UNREACHABLE_RADIUS_M, 0.3, 0.45, 0.3];
    let (elsewhere, both) = ([0.1, 0.1, 0.0, 0.1], [0.61, 0.3, 0.59, 0.31]);
    let before = PushCost::new(&Zero, &keypoints, &[0], &avoid, &params).unwrap();
    assert_eq!([before.penalty(&near), before.penalty(&elsewhere), before.penalty(&both)], [0.0; 3]);
    avoid.unreachable_xy.push([target_m[0] as f32, target_m[1] as f32]);
    let after = PushCost::new(&Zero, &keypoints, &[0], &avoid, &params).unwrap();
    // Weight: `penalty` × max(current cost, 1) per end near the failure.
    assert_eq!(
        [after.penalty(&near), after.penalty(&elsewhere), after.penalty(&both)],
        [params.penalty, 0.0, 2.0 * params.penalty]
    );
}

#[test]
fn a_paddle_starts_clear_of_pieces_beside_its_centre_not_just_ahead() {
    use d3fields::rearrange::{Avoidance, PushCost};
    // One piece at the origin; pushes along +x starting 4 cm from it, either
    // beside the piece (across the push) or behind it (along the push).
    let keypoints = [0.0f32, 0.0, 0.003];
    let avoid = Avoidance::new();
    let beside = [0.0, -0.04, 0.1, -0.04];
    let behind = [-0.04, 0.0, 0.06, 0.0];
    let rod = PlannerParams { clearance_m: 0.02, ..PlannerParams::default() };
    let paddle = PlannerParams { pusher_half_width_m: 0.05, ..rod.clone() };
    let with_rod = PushCost::new(&Zero, &keypoints, &[0], &avoid, &rod).unwrap();
    let with_paddle = PushCost::new(&Zero, &keypoints, &[0], &avoid, &paddle).unwrap();
    // The rod's centre is 4 cm away both times: clear.
    assert_eq!([with_rod.penalty(&beside), with_rod.penalty(&behind)], [0.0, 0.0]);
    // The paddle's face runs across the push: beside, it comes down on the
    // piece (distance 0, the full penalty); behind, it is 4 cm clear.
    assert_eq!(with_paddle.penalty(&behind), 0.0);
    assert!((with_paddle.penalty(&beside) - rod.penalty).abs() < 1e-4, "{}", with_paddle.penalty(&beside));
    // 5.5 cm beside: 5 mm past the face's end, within the 2 cm clearance:
    // penalty · ((2 − 0.5) / 2)².
    let past_the_end = with_paddle.penalty(&[0.0, -0.055, 0.1, -0.055]);
    assert!((past_the_end - rod.penalty * 0.75f32.powi(2)).abs() < 1e-3, "{past_the_end}");
}
