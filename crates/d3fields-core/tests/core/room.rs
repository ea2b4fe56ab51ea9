//! The room-scale synthetic scene: exact depth lies on the true surface, the
//! noise model has the documented statistics, everything is seeded, and the
//! cameras and surface samples see what they claim to.

use d3fields_core::View;
use d3fields_core::room::{DepthNoise, Room, RoomParams};

/// Small images keep the debug-mode tests fast; the geometry is the same.
const W: usize = 160;
const H: usize = 120;
/// The resolution, for the tests that are about what the cameras see.
const VGA: (usize, usize) = (640, 480);

fn room() -> Room {
    Room::new(&RoomParams { channels: 4, ..RoomParams::default() }).unwrap()
}

/// The world points of a view's depth readings.
fn back_project(view: &View) -> Vec<[f64; 3]> {
    let cam = view.camera();
    let w = cam.intrinsics().width;
    let c = cam.center_in_world();
    view.depth_m()
        .iter()
        .enumerate()
        .filter(|(_, z)| **z > 0.0)
        .map(|(i, &z)| {
            let (dir, scale) = cam.pixel_ray_in_world((i % w) as f64, (i / w) as f64);
            let p = c + dir * (z as f64 * scale);
            [p.x, p.y, p.z]
        })
        .collect()
}

#[test]
fn noise_free_depth_lies_on_the_true_surface() {
    let room = room();
    let (w, h) = VGA;
    let cams = room.cameras(w, h).unwrap();
    assert!(cams.len() >= 5);
    let views = room.views(&cams, &DepthNoise::none(), 0).unwrap();
    for (i, view) in views.iter().enumerate() {
        let points = back_project(view);
        assert_eq!(points.len(), w * h, "view {i}: a closed room gives every pixel a reading");
        for p in points {
            // f32 depth: half an ulp at ≤ 7 m is ≤ 2.4e-7 m.
            let d = room.distance_to_surface(p);
            assert!(d < 1e-6, "view {i}: {p:?} is {d} m from the surface");
        }
    }
}

#[test]
fn cameras_see_the_room_and_its_furniture() {
    let room = room();
    let (w, h) = VGA;
    let cams = room.cameras(w, h).unwrap();
    let views = room.views(&cams, &DepthNoise::default(), 3).unwrap();
    let mut seen = vec![false; room.scene().num_labels()];
    for (i, (cam, view)) in cams.iter().zip(&views).enumerate() {
        let z = cam.center_in_world().z;
        assert!((1.2..=2.0).contains(&z), "camera {i} at height {z}");
        let valid = view.depth_m().iter().filter(|z| **z > 0.0).count();
        assert!(valid as f64 >= 0.9 * (w * h) as f64, "camera {i}: {valid} valid pixels");
        if let d3fields_core::InstanceMasks::Labels { labels, .. } = view.masks() {
            for &l in labels {
                seen[l as usize] = true;
            }
        }
    }
    // Every solid but the ceiling (label 2) and the legs' hidden sides shows up
    // somewhere: floor, walls, table top, objects, cabinet, sphere.
    for (label, name) in
        [(1, "floor"), (3, "wall −x"), (4, "wall +x"), (5, "wall −y"), (6, "wall +y"), (7, "table top")]
            .into_iter()
            .chain([(12, "box on table"), (13, "tall box"), (14, "crate"), (15, "floor box"), (16, "cabinet")])
            .chain([(17, "sphere")])
    {
        assert!(seen[label], "no camera sees the {name} (label {label})");
    }
}

#[test]
fn intrinsics_are_primesense_at_vga() {
    let cams = room().cameras(640, 480).unwrap();
    let k = cams[0].intrinsics();
    assert_eq!((k.fx, k.fy, k.cx, k.cy, k.width, k.height), (525.0, 525.0, 319.5, 239.5, 640, 480));
}

#[test]
fn noise_has_the_modelled_sigma_and_dropout() {
    let noise = DepthNoise { quantum_m: 0.0, ..DepthNoise::default() };
    for z in [1.0f32, 3.0, 8.0] {
        let n = 200_000;
        let mut depth = vec![z; n];
        noise.apply(&mut depth, 11).unwrap();
        let valid: Vec<f64> = depth.iter().filter(|d| **d > 0.0).map(|&d| d as f64).collect();
        let dropout = 1.0 - valid.len() as f64 / n as f64;
        // Binomial: σ = √(0.02·0.98/200 000) ≈ 3.1e-4; allow ~6σ.
        assert!((dropout - noise.dropout).abs() < 2e-3, "z = {z}: dropout {dropout}");
        let mean = valid.iter().sum::<f64>() / valid.len() as f64;
        let var = valid.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (valid.len() - 1) as f64;
        let (sigma, model) = (var.sqrt(), noise.sigma_m(z as f64));
        assert!((sigma / model - 1.0).abs() < 0.1, "z = {z}: σ = {sigma}, model {model}");
        assert!((mean - z as f64).abs() < 5.0 * model / (valid.len() as f64).sqrt() + 1e-6, "z = {z}: mean {mean}");
    }
}

#[test]
fn noise_is_quantised_to_millimetres() {
    let mut depth: Vec<f32> = (0..10_000).map(|i| 0.5 + i as f32 * 1e-4).collect();
    DepthNoise::default().apply(&mut depth, 2).unwrap();
    for z in depth.into_iter().filter(|z| *z > 0.0) {
        let mm = z as f64 * 1000.0;
        assert!((mm - mm.round()).abs() < 1e-3, "{z} m is not a whole millimetre");
    }
}

#[test]
fn invalid_noise_and_sizes_are_errors() {
    let mut depth = vec![1.0f32; 4];
    for bad in [
        DepthNoise { dropout: 1.5, ..DepthNoise::default() },
        DepthNoise { sigma_0_m: -1.0, ..DepthNoise::default() },
        DepthNoise { quantum_m: f64::NAN, ..DepthNoise::default() },
    ] {
        assert!(bad.apply(&mut depth, 0).is_err(), "{bad:?}");
    }
    for size in [[f64::NAN, 4.0, 2.6], [4.4, 2.0, 2.6], [4.4, 4.2, f64::INFINITY]] {
        let err = Room::new(&RoomParams { size_m: size, ..RoomParams::default() }).unwrap_err();
        assert!(err.to_string().contains("size_m"), "{err}");
    }
    assert!(Room::new(&RoomParams { channels: 0, ..RoomParams::default() }).is_err());
}

#[test]
fn views_are_deterministic_by_seed() {
    let room = room();
    let cams = room.cameras(80, 60).unwrap();
    let noise = DepthNoise::default();
    let a = room.views(&cams, &noise, 5).unwrap();
    let b = room.views(&cams, &noise, 5).unwrap();
    let c = room.views(&cams, &noise, 6).unwrap();
    let bytes =
        |v: &[View]| v.iter().flat_map(|v| v.depth_m().iter().flat_map(|z| z.to_le_bytes())).collect::<Vec<_>>();
    assert_eq!(bytes(&a), bytes(&b));
    assert_ne!(bytes(&a), bytes(&c));
    // Views get different noise from each other, not one shared stream.
    let clean = room.views(&cams[..1], &DepthNoise::none(), 5).unwrap();
    let one = room.views(&cams[..1], &noise, 5).unwrap();
    assert_eq!(bytes(&one), bytes(&a[..1]), "view 0's noise does not depend on the other views");
    assert_ne!(bytes(&one), bytes(&clean));
}

#[test]
fn far_camera_reads_ten_metres() {
    let room = Room::new(&RoomParams { channels: 2, ..RoomParams::long() }).unwrap();
    let cam = room.far_camera(W, H).unwrap();
    let view = &room.views(std::slice::from_ref(&cam), &DepthNoise::default(), 0).unwrap()[0];
    let valid = view.depth_m().iter().filter(|z| **z > 0.0).count();
    assert!(valid as f64 >= 0.9 * (W * H) as f64, "{valid} valid pixels");
    let far = view.depth_m().iter().filter(|z| **z >= 9.5).count();
    assert!(far as f64 >= 0.05 * (W * H) as f64, "only {far} readings beyond 9.5 m");
    let max = view.depth_m().iter().copied().fold(0.0f32, f32::max);
    assert!(max < 11.0, "deepest reading {max} m, the far wall is at 10.35 m");
}

#[test]
fn surface_samples_lie_on_the_surface_and_are_visible() {
    let room = room();
    let cams = room.cameras(W, H).unwrap();
    let samples = room.sample_observed_surface(&cams, 3000, 9).unwrap();
    assert_eq!(samples.len(), 3000);
    assert_eq!(samples, room.sample_observed_surface(&cams, 3000, 9).unwrap());
    let (lo, hi) = room.interior_m();
    for p in &samples {
        assert!(room.distance_to_surface(*p) < 1e-9, "{p:?} is off the surface");
        // Observed surfaces face the interior: the walls' outer faces never show.
        assert!((0..3).all(|a| p[a] >= lo[a] - 1e-9 && p[a] <= hi[a] + 1e-9), "{p:?} is outside the room");
        // Seen: in front of some camera, inside its image, not occluded.
        let visible = cams.iter().any(|cam| {
            let (u, v, z) = cam.project((*p).into());
            let k = cam.intrinsics();
            let c = cam.center_in_world();
            let to = nalgebra::Point3::from(*p) - c;
            z > 0.0
                && (-0.5..k.width as f64 - 0.5).contains(&u)
                && (-0.5..k.height as f64 - 0.5).contains(&v)
                && room.scene().cast(c, to.normalize()).is_some_and(|(s, _)| s >= to.norm() - 1e-3)
        });
        assert!(visible, "{p:?} is seen by no camera");
    }
    // Uniform by area: the floor (≈ 18 m² visible) gets far more samples than the sphere (0.08 m²).
    let on_floor = samples.iter().filter(|p| p[2].abs() < 1e-12).count();
    assert!(on_floor > 300, "{on_floor} floor samples");
    // No camera sees the hidden underside of the table top.
    assert!(samples.iter().all(|p| (p[2] - 0.71).abs() > 1e-12 || p[0].abs() > 0.6 || p[1].abs() > 0.4));
}

#[test]
fn distance_to_surface_is_exact_in_free_space() {
    let room = room();
    // 20 cm above the table top, away from the objects on it.
    let d = room.distance_to_surface([-0.4, -0.3, 0.95]);
    assert!((d - 0.2).abs() < 1e-12, "{d}");
    // 5 cm below the floor's top, inside the floor slab.
    assert!((room.distance_to_surface([1.0, 1.0, -0.05]) - 0.05).abs() < 1e-12);
    // Sphere: 2 cm outside its surface, straight above its centre.
    let s = room.scene().spheres[0];
    let d = room.distance_to_surface([s.center[0], s.center[1], s.center[2] + s.radius + 0.02]);
    assert!((d - 0.02).abs() < 1e-12, "{d}");
}
