use nalgebra::{Point3, Vector3};
use sim_rapier::{CameraRig, Category, DepthNoise, ObjectSpec, RenderParams, Scene, SceneSpec, centred_intrinsics};

#[test]
fn fronto_parallel_box_depth_matches_analytic_distance() {
    let scene = Scene::new(&SceneSpec::with_objects(4, vec![ObjectSpec::at(Category::Box, 0.0, 0.0, 0.3)])).unwrap();
    let k = centred_intrinsics(600.0, 320, 240).unwrap();
    let camera = CameraRig::top_down(k, Point3::new(0.0, 0.0, 0.0), 1.0).unwrap();
    let r = scene.render(&camera, &RenderParams::default()).unwrap();
    let pose = scene.pose_in_world(1).unwrap();
    let h = scene.object(1).unwrap().bodies[0].geometry.half_extents_m;
    // The top face plane: normal n = R·e_z through c + R·(0, 0, h_z).
    let n = pose.rotation * Vector3::z();
    let p0 = pose * Point3::new(0.0, 0.0, h.z);
    let origin = camera.center_in_world();
    let mut checked = 0;
    let mut worst: f64 = 0.0;
    for v in 0..240 {
        for u in 0..320 {
            let i = v * 320 + u;
            if r.labels[i] != 1 {
                continue;
            }
            let (d, s) = camera.pixel_ray_in_world(u as f64, v as f64);
            let t = n.dot(&(p0 - origin)) / n.dot(&d);
            let hit = origin + d * t;
            let local = pose.inverse() * hit;
            // Only pixels whose ray meets the top face inside it (not near an edge).
            if local.x.abs() > h.x - 1e-3 || local.y.abs() > h.y - 1e-3 {
                continue;
            }
            let analytic = t / s;
            let err = (r.depth_m[i] as f64 - analytic).abs();
            worst = worst.max(err);
            checked += 1;
        }
    }
    assert!(checked > 500, "only {checked} pixels on the top face");
    assert!(worst <= 1e-5, "worst depth error {worst:.3e} m over {checked} pixels");
}

#[test]
fn labels_match_the_object_each_ray_hit() {
    let spec = SceneSpec::with_objects(
        8,
        vec![
            ObjectSpec::new(Category::Box),
            ObjectSpec::new(Category::Mug),
            ObjectSpec::new(Category::Shoe),
            ObjectSpec::new(Category::TBlock),
        ],
    );
    let scene = Scene::new(&spec).unwrap();
    let camera = scene.camera_rig().cameras()[0].camera.clone();
    let r = scene.render(&camera, &RenderParams::default()).unwrap();
    let k = camera.intrinsics();
    let origin = camera.center_in_world();
    let mut seen = [0usize; 6];
    let mut labelled = 0usize;
    for v in (0..k.height).step_by(3) {
        for u in (0..k.width).step_by(3) {
            let i = v * k.width + u;
            let depth = r.depth_m[i] as f64;
            if depth <= 0.0 {
                continue;
            }
            let (d, s) = camera.pixel_ray_in_world(u as f64, v as f64);
            let hit = origin + d * (depth * s);
            let label = r.labels[i];
            seen[label as usize] += 1;
            if label == 0 {
                // The table slab: its top face z = 0 or a side face.
                let on_top = hit.z.abs() < 1e-3 && hit.x.abs() < 0.501 && hit.y.abs() < 0.401;
                let on_side = hit.z <= 1e-3
                    && hit.z >= -0.041
                    && ((hit.x.abs() - 0.5).abs() < 1e-3 || (hit.y.abs() - 0.4).abs() < 1e-3);
                assert!(on_top || on_side, "background pixel ({u}, {v}) is not on the table: {hit}");
            } else if label <= 4 {
                let object = scene.object(label).unwrap();
                let local = scene.pose_in_world(label).unwrap().inverse() * hit;
                let h = object.bodies[0].geometry.half_extents_m;
                // Distance of the hit point outside the object's bounding box.
                let outside = (local.coords.abs() - h).map(|e| e.max(0.0)).norm();
                labelled += 1;
                assert!(
                    outside < 1e-3,
                    "pixel ({u}, {v}) labelled {label} hit {local:?}, {outside:.4} m outside half extents {h:?}"
                );
            }
        }
    }
    for label in 0..=4 {
        assert!(seen[label] > 0, "label {label} never seen: {seen:?}");
    }
    assert!(labelled > 500, "only {labelled} object pixels");
}

fn cosine(a: &[f32], b: &[f32]) -> f32 {
    let dot: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let na: f32 = a.iter().map(|x| x * x).sum::<f32>().sqrt();
    let nb: f32 = b.iter().map(|x| x * x).sum::<f32>().sqrt();
    dot / (na * nb)
}

#[test]
fn descriptors_agree_part_by_part_across_instance_sizes() {
    // Find a seed whose two boxes differ in size by at least 15 %.
    let spec = (0..50)
        .map(|seed| {
            SceneSpec::with_objects(
                seed,
                vec![
                    ObjectSpec::at(Category::Box, -0.1, -0.12, 0.4),
                    ObjectSpec::at(Category::Box, 0.1, 0.1, -1.0),
                    ObjectSpec::at(Category::Mug, -0.1, 0.12, 0.0),
                ],
            )
        })
        .find(|spec| {
            let scene = Scene::new(&SceneSpec {
                physics: sim_rapier::PhysicsParams { settle_steps: 1, ..Default::default() },
                ..spec.clone()
            })
            .unwrap();
            let (a, b) = (scene.objects()[0].variation.scale, scene.objects()[1].variation.scale);
            (a / b - 1.0).abs() > 0.15
        })
        .unwrap();
    let scene = Scene::new(&spec).unwrap();
    let (w, h) = (320, 240);
    let camera = CameraRig::top_down(centred_intrinsics(300.0, w, h).unwrap(), Point3::origin(), 0.8).unwrap();
    // A full-resolution grid with one sample per cell gives per-pixel descriptors.
    let params = RenderParams { grid_rows: h, grid_cols: w, descriptor_samples_per_axis: 1, ..RenderParams::default() };
    let r = scene.render(&camera, &params).unwrap();
    let c = r.channels;
    let descriptor_at = |instance: u16, u: Vector3<f64>| -> Option<Vec<f32>> {
        let half = scene.object(instance).unwrap().bodies[0].geometry.half_extents_m;
        let p = scene.pose_in_world(instance).unwrap() * Point3::from(u.component_mul(&half));
        let (x, y, _) = camera.project(p);
        let (x, y) = (x.round() as usize, y.round() as usize);
        let i = y * w + x;
        (r.labels[i] == instance).then(|| r.descriptors[i * c..(i + 1) * c].to_vec())
    };
    let mut same = Vec::new();
    let mut other_point = Vec::new();
    let mut other_category = Vec::new();
    for ux in [-0.5, 0.0, 0.5] {
        for uy in [-0.5, 0.0, 0.5] {
            let u = Vector3::new(ux, uy, 1.0);
            let (Some(a), Some(b)) = (descriptor_at(1, u), descriptor_at(2, u)) else { continue };
            same.push(cosine(&a, &b));
            if let Some(far) = descriptor_at(2, Vector3::new(-ux - 0.4, -uy + 0.4, 1.0).map(|v| v.clamp(-0.8, 0.8))) {
                other_point.push(cosine(&a, &far));
            }
            if let Some(m) = descriptor_at(3, Vector3::new(0.0, 0.0, 1.0)) {
                other_category.push(cosine(&a, &m));
            }
        }
    }
    assert!(same.len() >= 7, "too few corresponding points visible: {}", same.len());
    let min_same = same.iter().cloned().fold(f32::INFINITY, f32::min);
    let max_other_category = other_category.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
    let mean_other_point = other_point.iter().sum::<f32>() / other_point.len().max(1) as f32;
    assert!(min_same > 0.98, "corresponding points: {same:?}");
    assert!(max_other_category < 0.8, "box vs mug: {other_category:?}");
    assert!(mean_other_point < min_same - 0.05, "different parts {other_point:?} vs same {same:?}");
}

#[test]
fn rendering_shapes_view_conversion_and_noise() {
    let scene = Scene::new(&SceneSpec::with_objects(1, vec![ObjectSpec::new(Category::Mug)])).unwrap();
    let camera = scene.camera_rig().cameras()[2].camera.clone();
    let params = RenderParams::default();
    let r = scene.render(&camera, &params).unwrap();
    assert_eq!((r.width, r.height), (640, 480));
    assert_eq!(r.depth_m.len(), 480 * 640);
    assert_eq!(r.rgb.len(), 480 * 640 * 3);
    assert_eq!((r.grid_rows, r.grid_cols, r.channels), (48, 64, 64));
    assert_eq!(r.descriptors.len(), 48 * 64 * 64);
    assert!(r.rgb.iter().all(|v| (0.0..=1.0).contains(v)));
    let view = r.to_view(&camera, scene.num_labels()).unwrap();
    assert_eq!(view.descriptors().channels(), 64);
    assert!(view.color().is_some());

    let noisy_params = RenderParams {
        depth_noise: DepthNoise { sigma_m: 0.002, dropout_probability: 0.1, seed: 9 },
        ..RenderParams::default()
    };
    let n1 = scene.render(&camera, &noisy_params).unwrap();
    let n2 = scene.render(&camera, &noisy_params).unwrap();
    assert_eq!(n1.depth_m, n2.depth_m, "noise is seeded");
    let valid: Vec<usize> = (0..r.depth_m.len()).filter(|&i| r.depth_m[i] > 0.0).collect();
    let dropped = valid.iter().filter(|&&i| n1.depth_m[i] == 0.0).count() as f64 / valid.len() as f64;
    assert!((dropped - 0.1).abs() < 0.01, "dropout fraction {dropped}");
    let diffs: Vec<f64> =
        valid.iter().filter(|&&i| n1.depth_m[i] > 0.0).map(|&i| (n1.depth_m[i] - r.depth_m[i]) as f64).collect();
    let sd = (diffs.iter().map(|d| d * d).sum::<f64>() / diffs.len() as f64).sqrt();
    assert!((sd - 0.002).abs() < 2e-4, "noise sd {sd}");

    let bad = RenderParams { grid_rows: 0, ..RenderParams::default() };
    assert!(scene.render(&camera, &bad).is_err());
}

#[test]
fn segmenter_ids_change_per_view_and_frame_and_map_back_to_the_truth() {
    use sim_rapier::SegmenterIds;
    let objects = vec![
        ObjectSpec::at(Category::Shoe, -0.1, -0.1, 0.0),
        ObjectSpec::at(Category::Shoe, 0.1, 0.1, 0.5),
        // Clear of the first shoe's footprint (at (0.05, -0.12) the two overlap by 5 cm).
        ObjectSpec::at(Category::Mug, 0.12, -0.15, 0.0),
    ];
    let mut scene = Scene::new(&SceneSpec::with_objects(9, objects)).unwrap();
    let params = RenderParams::default();
    let ids = SegmenterIds { seed: 3, min_area_px: 50 };
    let mut numberings = std::collections::HashSet::new();
    for _frame in 0..3 {
        for (v, r) in scene.render_rig(&params).unwrap().iter().enumerate() {
            let local = scene.segment(r, v, &ids);
            // Every local pixel maps back to the object the renderer saw there.
            for (l, t) in local.labels.iter().zip(&r.labels) {
                if *l > 0 {
                    assert_eq!(local.truth[*l as usize], *t);
                } else {
                    assert!(*t == 0 || *t == scene.robot_label() || local.truth.iter().all(|x| x != t));
                }
            }
            for (l, &t) in local.truth.iter().enumerate().skip(1) {
                let category = scene.object(t).unwrap().category;
                assert_eq!(local.classes[l], category.code() as u32);
            }
            numberings.insert(local.truth.clone());
        }
        scene.step_n(1).unwrap();
    }
    assert!(numberings.len() > 3, "the numbering barely changes: {numberings:?}");
    // A mask smaller than the threshold is dropped.
    let r = &scene.render_rig(&params).unwrap()[0];
    let huge = scene.segment(r, 0, &SegmenterIds { seed: 3, min_area_px: usize::MAX });
    assert!(huge.labels.iter().all(|&l| l == 0) && huge.truth == vec![0]);
}
