//! MCAP recording of an episode, read back with the `mcap` crate (counts,
//! schemas, timestamps) and replayed into views.

use std::collections::BTreeMap;

use d3fields_core::descriptor_provider::color_descriptor;
use d3fields_core::mesh::{MarchingCubes, MeshParams};
use d3fields_core::record::{LinkFrame, PushMark, Recorder, Replay};
use d3fields_core::synthetic::{RenderSpec, Tabletop};
use d3fields_core::{Field, FieldParams, Grid, View};
use nalgebra::Matrix4;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::scenes::random_camera;

#[test]
fn episode_round_trip() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let scene = Tabletop::new(4, 21);
    let views: Vec<View> = (0..2)
        .map(|_| {
            scene.render(&random_camera(&mut rng), &RenderSpec { grid_rows: 6, grid_cols: 8, color: true }).unwrap()
        })
        .collect();
    let field = Field::new(views.clone(), FieldParams::default()).unwrap();
    let grid = Grid::new([-0.3, -0.35, -0.05], [0.3, 0.25, 0.2], 0.01).unwrap();
    let g = field.geometry(&grid.points()).unwrap();
    let mesh = MarchingCubes::new().extract(&grid, &g.d, &g.valid, &MeshParams::default()).unwrap();
    assert!(mesh.num_triangles() > 0);

    let path = std::env::temp_dir().join(format!("d3fields_episode_{}.mcap", std::process::id()));
    let steps = 3u64;
    let t0 = 1_700_000_000_000_000_000u64;
    let dt = 100_000_000u64;
    let mut rec = Recorder::create(&path).unwrap();
    for s in 0..steps {
        let t = t0 + s * dt;
        rec.log_views(t, &views).unwrap();
        let colors = vec![[200u8, 10, 10]; mesh.num_vertices()];
        rec.log_point_cloud(t, &mesh.positions_in_world, &colors).unwrap();
        rec.log_mesh(t, "scene", &mesh.positions_in_world, &mesh.triangles, &colors).unwrap();
        let mut link = Matrix4::identity();
        link[(2, 3)] = 0.3 + 0.01 * s as f64;
        rec.log_link_frames(
            t,
            &[LinkFrame { parent: "world".into(), child: "panda_hand".into(), parent_from_child: link }],
        )
        .unwrap();
        rec.log_joint_states(t, &["j1", "j2"], &[0.1 * s as f64, -0.2]).unwrap();
        rec.log_keypoints(t, &mesh.positions_in_world[..5], 0.005, [0, 255, 0]).unwrap();
        rec.log_pushes(t, &[PushMark { start_in_world: [0.0, 0.0, 0.05], end_in_world: [0.1, 0.0, 0.05] }]).unwrap();
    }
    // Bad input is an error, not a panic.
    assert!(rec.log_point_cloud(t0, &mesh.positions_in_world, &[]).is_err());
    assert!(rec.log_joint_states(t0, &["a"], &[]).is_err());
    rec.finish().unwrap();

    let bytes = std::fs::read(&path).unwrap();
    let mut counts: BTreeMap<String, (String, usize)> = BTreeMap::new();
    let mut times: BTreeMap<String, Vec<u64>> = BTreeMap::new();
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let msg = msg.unwrap();
        let schema = msg.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "protobuf");
        assert_eq!(msg.channel.message_encoding, "protobuf");
        let e = counts.entry(msg.channel.topic.clone()).or_insert((schema.name.clone(), 0));
        assert_eq!(e.0, schema.name);
        e.1 += 1;
        times.entry(msg.channel.topic.clone()).or_default().push(msg.log_time);
    }
    let n = steps as usize;
    let expected = [
        ("/camera_0/color/image", "foxglove.RawImage", n),
        ("/camera_0/depth/image", "foxglove.RawImage", n),
        ("/camera_0/calibration", "foxglove.CameraCalibration", n),
        ("/camera_1/color/image", "foxglove.RawImage", n),
        ("/camera_1/depth/image", "foxglove.RawImage", n),
        ("/camera_1/calibration", "foxglove.CameraCalibration", n),
        ("/tf", "foxglove.FrameTransforms", 2 * n),
        ("/field/points", "foxglove.PointCloud", n),
        ("/field/mesh", "foxglove.SceneUpdate", n),
        ("/robot/joint_states", "foxglove.JointStates", n),
        ("/keypoints", "foxglove.SceneUpdate", n),
        ("/plan/pushes", "foxglove.SceneUpdate", n),
    ];
    assert_eq!(counts.len(), expected.len(), "{counts:?}");
    for (topic, schema, count) in expected {
        assert_eq!(counts.get(topic), Some(&(schema.to_string(), count)), "{topic}");
        let mut ts = times[topic].clone();
        ts.dedup();
        assert_eq!(ts, (0..steps).map(|s| t0 + s * dt).collect::<Vec<_>>(), "{topic}");
    }
    // The summary agrees.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert_eq!(summary.stats.unwrap().message_count, (13 * n) as u64);

    // Replay: the views come back (8-bit colour, exact f32 depth, cameras to ~1e-9).
    let replay = Replay::open(&path).unwrap();
    assert_eq!(replay.times_ns(), (0..steps).map(|s| t0 + s * dt).collect::<Vec<_>>());
    let back = replay.load(t0 + dt, &color_descriptor).unwrap();
    assert_eq!(back.len(), 2);
    for (a, b) in views.iter().zip(&back) {
        assert_eq!(a.camera().intrinsics(), b.camera().intrinsics());
        let e = (a.camera().world_to_camera() - b.camera().world_to_camera()).abs().max();
        assert!(e < 1e-6, "extrinsics differ by {e}");
        assert_eq!(a.depth_m(), b.depth_m());
        for (&x, &y) in a.color().unwrap().iter().zip(b.color().unwrap()) {
            assert!((x - y).abs() <= 0.5 / 255.0 + 1e-6);
        }
    }
    // And the replayed frame fuses into the same geometry.
    let f2 = Field::new(back, FieldParams::default()).unwrap();
    let g2 = f2.geometry(&grid.points()).unwrap();
    let same = g.valid.iter().zip(&g2.valid).filter(|(a, b)| a == b).count();
    assert!(same as f64 / g.valid.len() as f64 > 0.999);
    std::fs::remove_file(&path).ok();
}

/// An MCAP with the messages `Replay` reads, written with the `mcap` crate
/// (not the recorder), so that headers can claim anything: a colour and a
/// depth image of `w × h` with `step`s and `data`, a calibration and a
/// transform of frame `cam` at t = 5.
fn raw_recording(w: u32, h: u32, color_step: u32, depth_step: u32, data_len: usize) -> Vec<u8> {
    use foxglove::Encode;
    use foxglove::schemas::{CameraCalibration, FrameTransform, FrameTransforms, RawImage, Vector3};
    let mut out = Vec::new();
    {
        let mut w_ = mcap::Writer::new(std::io::Cursor::new(&mut out)).unwrap();
        let mut channel = |name: &str, topic: &str| {
            let schema = w_.add_schema(name, "protobuf", &[]).unwrap();
            w_.add_channel(schema, topic, "protobuf", &BTreeMap::new()).unwrap()
        };
        let (ci, di, ki, ti) = (
            channel("foxglove.RawImage", "/c"),
            channel("foxglove.RawImage", "/d"),
            channel("foxglove.CameraCalibration", "/k"),
            channel("foxglove.FrameTransforms", "/tf"),
        );
        let image = |encoding: &str, step: u32| RawImage {
            frame_id: "cam".into(),
            width: w,
            height: h,
            encoding: encoding.into(),
            step,
            data: vec![9u8; data_len].into(),
            ..Default::default()
        };
        let calib = CameraCalibration {
            frame_id: "cam".into(),
            width: w,
            height: h,
            k: vec![10.0, 0.0, 1.0, 0.0, 10.0, 1.0, 0.0, 0.0, 1.0],
            ..Default::default()
        };
        let tf = FrameTransforms {
            transforms: vec![FrameTransform {
                parent_frame_id: "world".into(),
                child_frame_id: "cam".into(),
                translation: Some(Vector3 { x: 0.0, y: 0.0, z: 1.0 }),
                ..Default::default()
            }],
        };
        let mut bytes: Vec<Vec<u8>> = vec![Vec::new(); 4];
        image("rgb8", color_step).encode(&mut bytes[0]).unwrap();
        image("32FC1", depth_step).encode(&mut bytes[1]).unwrap();
        calib.encode(&mut bytes[2]).unwrap();
        tf.encode(&mut bytes[3]).unwrap();
        for (channel_id, data) in [ci, di, ki, ti].into_iter().zip(&bytes) {
            let header = mcap::records::MessageHeader { channel_id, sequence: 0, log_time: 5, publish_time: 5 };
            w_.write_to_known_channel(&header, data).unwrap();
        }
        w_.finish().unwrap();
    }
    out
}

/// Image headers that claim far more pixels than the message holds (or than
/// the limit) are errors naming the image, not allocations; the same file
/// with honest headers loads.
#[test]
fn replay_refuses_images_whose_header_claims_a_huge_size() {
    let ok = Replay::from_bytes(&raw_recording(2, 2, 8, 8, 16), "ok.mcap").unwrap();
    assert_eq!(ok.load(5, &color_descriptor).unwrap().len(), 1);
    let big = 1u32 << 24;
    for (w, h, cs, ds, what) in [
        (big, big, 3 * big, 4 * big, "MAX_IMAGE_PIXELS"),
        (4096, 4096, 3 * 4096, 4 * 4096, "bytes with step"),
        (2, 2, u32::MAX, 8, "bytes with step"),
    ] {
        let replay = Replay::from_bytes(&raw_recording(w, h, cs, ds, 16), "big.mcap").unwrap();
        assert_eq!(replay.times_ns(), vec![5]);
        let err = replay.load(5, &color_descriptor).unwrap_err().to_string();
        assert!(err.contains("big.mcap") && err.contains(what), "{w}×{h}: {err}");
    }
}

/// Views without colour are an error for the recorder (they used to be
/// written as depth-only frames that `Replay.times_ns` never lists).
#[test]
fn log_views_needs_colour() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let scene = Tabletop::new(2, 3);
    let grey =
        scene.render(&random_camera(&mut rng), &RenderSpec { grid_rows: 2, grid_cols: 2, color: false }).unwrap();
    let path = std::env::temp_dir().join(format!("d3fields_colourless_{}.mcap", std::process::id()));
    let mut rec = Recorder::create(&path).unwrap();
    let err = rec.log_views(1, &[grey]).unwrap_err().to_string();
    assert!(err.contains("view 0") && err.contains("views") && err.contains("no colour"), "{err}");
    rec.finish().unwrap();
    assert!(Replay::open(&path).unwrap().times_ns().is_empty());
    std::fs::remove_file(&path).ok();
}

/// Non-finite coordinates (and a non-positive keypoint radius) are errors
/// naming the argument; nothing is logged and the file still finishes.
#[test]
fn recorder_refuses_non_finite_values() {
    let path = std::env::temp_dir().join(format!("d3fields_nonfinite_{}.mcap", std::process::id()));
    let mut rec = Recorder::create(&path).unwrap();
    let bad = [[0.0, 0.0, 0.0], [0.0, f32::NAN, 0.0]];
    let colors = [[0u8; 3]; 2];
    let errors = [
        rec.log_point_cloud(1, &bad, &colors).unwrap_err(),
        rec.log_mesh(1, "m", &bad, &[[0, 1, 0]], &colors).unwrap_err(),
        rec.log_keypoints(1, &bad, 0.01, [255, 0, 0]).unwrap_err(),
        rec.log_keypoints(1, &[[0.0; 3]], 0.0, [255, 0, 0]).unwrap_err(),
        rec.log_joint_states(1, &["a"], &[f64::INFINITY]).unwrap_err(),
        rec.log_pushes(1, &[PushMark { start_in_world: [0.0; 3], end_in_world: [f64::NAN, 0.0, 0.0] }]).unwrap_err(),
    ];
    let expected = [
        "`points_in_world`: element 4 is NaN",
        "`positions_in_world`: element 4 is NaN",
        "`points_in_world`: element 4 is NaN",
        "`radius_m`: 0 is not a positive",
        "`positions`: element 0 is inf",
        "`pushes`: element 3 is NaN",
    ];
    for (err, want) in errors.iter().zip(expected) {
        let text = err.to_string();
        assert!(text.contains(want), "{text} lacks {want}");
    }
    rec.log_keypoints(1, &[[0.0; 3]], 0.01, [255, 0, 0]).unwrap();
    rec.finish().unwrap();
    std::fs::remove_file(&path).ok();
}
