//! Goal correspondence against a goal image of a *different* shoe (other
//! size, aspect and colour) in a known pose, seen from a top-down reference
//! camera.

use d3fields_core::correspondence::{CorrespondenceParams, GoalImage, goal_correspondence};
use d3fields_core::keypoints::{KeypointParams, sample_keypoints};
use nalgebra::Point3;
use sim_rapier::{CameraRig, Category, ObjectSpec, Scene, SceneSpec, centred_intrinsics};

use super::common::{field_of, median_p95, render_params, rig};
use super::tracking_sim::object_bounds;

#[test]
fn a_different_shoe_in_the_goal_image_is_matched_part_by_part() {
    let scene = Scene::new(&SceneSpec::with_objects(21, vec![ObjectSpec::at(Category::Shoe, 0.0, 0.05, 0.2)])).unwrap();
    let goal_scene =
        Scene::new(&SceneSpec::with_objects(5, vec![ObjectSpec::at(Category::Shoe, 0.05, -0.05, 1.3)])).unwrap();
    let (a, b) = (&scene.objects()[0], &goal_scene.objects()[0]);
    assert!(
        (a.variation.scale - b.variation.scale).abs() > 0.05 || (a.variation.aspect - b.variation.aspect).abs() > 0.05,
        "instances too alike: {:?} vs {:?}",
        a.variation,
        b.variation
    );
    assert!(a.variation.rgb != b.variation.rgb);

    let field = field_of(&scene, &rig(), &render_params(0.0, 0));
    let kp = sample_keypoints(&field, 1, object_bounds(&scene, 1, 0.03), &KeypointParams::default()).unwrap();
    // Correspondence is defined by canonical normalised coordinates.
    let (geom_a, geom_b) = (&a.bodies[0].geometry, &b.bodies[0].geometry);
    let pose_a = scene.pose_in_world(1).unwrap();
    let pose_b = goal_scene.pose_in_world(1).unwrap();
    let reference =
        CameraRig::top_down(centred_intrinsics(600.0, 640, 480).unwrap(), Point3::new(0.0, 0.0, 0.0), 0.7).unwrap();
    let params = render_params(0.0, 0);
    let goal_view = goal_scene.render(&reference, &params).unwrap();
    let goal = GoalImage::new(
        d3fields_core::DescriptorMap::new(
            goal_view.grid_rows,
            goal_view.grid_cols,
            goal_view.channels,
            goal_view.descriptors.clone(),
        )
        .unwrap(),
        goal_view.width,
        goal_view.height,
        Some(goal_view.labels.clone()),
    )
    .unwrap();
    let corr =
        goal_correspondence(&goal, &kp.descriptors, &CorrespondenceParams { instance: Some(1), ..Default::default() })
            .unwrap();
    // Only keypoints whose corresponding point the goal image shows can be
    // matched: those within 1 cm of the goal depth at their pixel.
    let (mut errors, mut hidden) = (Vec::new(), 0);
    for (p, g) in kp.points_in_world.iter().zip(&corr.points_px) {
        let in_a = pose_a.inverse() * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let in_b = Point3::from(geom_a.normalised(&in_a).component_mul(&geom_b.half_extents_m));
        let (u, v, z) = reference.project(pose_b * in_b);
        let (pu, pv) = ((u + 0.5).floor(), (v + 0.5).floor());
        let seen = pu >= 0.0 && pv >= 0.0 && (pu as usize) < goal_view.width && (pv as usize) < goal_view.height && {
            let depth = goal_view.depth_m[pv as usize * goal_view.width + pu as usize] as f64;
            (depth - z).abs() < 0.01
        };
        if seen {
            errors.push(((u - g[0] as f64).powi(2) + (v - g[1] as f64).powi(2)).sqrt());
        } else {
            hidden += 1;
        }
    }
    eprintln!("{} of {} keypoints visible in the goal image", errors.len(), errors.len() + hidden);
    assert!(errors.len() >= 30, "too few keypoints visible in the goal image");
    let (median, p95) = median_p95(errors);
    let patch = goal.cell_width_px() as f64;
    eprintln!(
        "different-instance correspondence: median {:.1} px = {:.2} patches (p95 {:.2} patches)",
        median,
        median / patch,
        p95 / patch
    );
    assert!(median <= 1.5 * patch, "median {median} px");
}
