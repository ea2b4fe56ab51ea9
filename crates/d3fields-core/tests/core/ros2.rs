//! ROS 2 bags (rosbag2 MCAP, CDR): a RealSense-like rig written with
//! `BagWriter`, read back with `ros2::Bag` and compared with the views it
//! was made from; every bad input is an error naming topic, index and reason.

use d3fields_core::descriptor_provider::color_descriptor;
use d3fields_core::ros2::messages::{
    Bytes, CameraInfo, Header, Image, Quaternion, RegionOfInterest, TfMessage, Time, Transform, TransformStamped,
    Vector3,
};
use d3fields_core::ros2::{Bag, BagWriter, Calibration, SyncParams, TopicLayout};
use d3fields_core::synthetic::{RenderSpec, Tabletop, corner_cameras};
use d3fields_core::{Camera, Error, Field, FieldParams, Grid, InstanceMasks, View};
use nalgebra::{Isometry3, Quaternion as NQuat, Translation3, UnitQuaternion};

const W: usize = 64;
const H: usize = 48;
const F: f64 = 60.0;
/// First frame, ns (2023-11-14; fits `int32` seconds).
const T0: i64 = 1_700_000_000_000_000_000;
const DT: i64 = 100_000_000;
const FRAMES: usize = 6;
/// Camera 1's colour image of frame 3 is never written.
const DROPPED: (usize, usize) = (1, 3);
/// Camera 2's lens (plumb_bob k1, k2, p1, p2, k3).
const LENS: [f64; 5] = [-0.3, 0.1, 0.002, -0.003, 0.0];

/// Deterministic jitter of a few ms (seed = camera, frame, stream).
fn jitter_ns(cam: usize, frame: usize, stream: usize) -> i64 {
    let h = (cam * 7919 + frame * 104_729 + stream * 1299) % 11;
    (h as i64 - 5) * 1_000_000
}

fn stamp(cam: usize, frame: usize, stream: usize) -> i64 {
    T0 + frame as i64 * DT + jitter_ns(cam, frame, stream)
}

/// base_link x forward, z up → optical frame z forward, x right, y down.
fn link_t_optical() -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_quaternion(NQuat::new(0.5, -0.5, 0.5, -0.5)))
}

fn world_t_base() -> Isometry3<f64> {
    Isometry3::new(nalgebra::Vector3::new(0.1, -0.2, 0.0), nalgebra::Vector3::new(0.0, 0.0, 0.4))
}

fn base_t_rig() -> Isometry3<f64> {
    Isometry3::new(nalgebra::Vector3::new(-0.05, 0.02, 0.3), nalgebra::Vector3::new(0.02, -0.01, 0.1))
}

fn to_msg(parent: &str, child: &str, t_ns: i64, p: &Isometry3<f64>) -> TransformStamped {
    let q = p.rotation.quaternion();
    let t = p.translation.vector;
    TransformStamped {
        header: Header { stamp: Time::from_ns(t_ns), frame_id: parent.into() },
        child_frame_id: child.into(),
        transform: Transform {
            translation: Vector3 { x: t.x, y: t.y, z: t.z },
            rotation: Quaternion { x: q.i, y: q.j, z: q.k, w: q.w },
        },
    }
}

fn isometry_of(camera: &Camera) -> Isometry3<f64> {
    let m = camera.camera_to_world();
    let r = nalgebra::Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), UnitQuaternion::from_rotation_matrix(&r))
}

/// What the bag should give back per camera.
struct Truth {
    cameras: Vec<Camera>,
    depth_m: Vec<Vec<f32>>,
    rgb: Vec<Vec<f32>>,
}

/// Faults to write into the rig.
#[derive(Default, Clone)]
struct Faults {
    /// (camera, frame, encoding) of a colour image with that encoding.
    color_encoding: Option<(usize, usize, &'static str)>,
    /// (camera, frame) of a depth image with half its data.
    short_depth: Option<(usize, usize)>,
    /// (camera, frame) of a colour message that holds CameraInfo bytes.
    schema_mismatch: Option<(usize, usize)>,
    /// Dynamic tf starts this late (ns after T0 − 50 ms).
    tf_late_ns: i64,
    /// Camera 0's CameraInfo has k[0] = 0.
    uncalibrated: bool,
    /// Compress chunks with zstd.
    zstd: bool,
}

fn topic(cam: usize, what: &str) -> String {
    match what {
        "color" => format!("/cam_{cam}/color/image_raw"),
        "depth" if cam == 1 => format!("/cam_{cam}/depth/image_rect_raw"),
        "depth" => format!("/cam_{cam}/aligned_depth_to_color/image_raw"),
        _ => format!("/cam_{cam}/color/camera_info"),
    }
}

fn optical(cam: usize) -> String {
    format!("cam_{cam}_color_optical_frame")
}

fn camera_info(cam: usize, t_ns: i64, k: &d3fields_core::Intrinsics, d: Vec<f64>) -> CameraInfo {
    CameraInfo {
        header: Header { stamp: Time::from_ns(t_ns), frame_id: optical(cam) },
        height: k.height as u32,
        width: k.width as u32,
        distortion_model: "plumb_bob".into(),
        d,
        k: [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest::default(),
    }
}

/// The raw (distorted) image of camera 2: raw pixel `(u_d, v_d)` shows
/// undistorted pixel `(u, v)`, found by the fixed-point iteration OpenCV's
/// `undistortPoints` uses (independent of the reader's forward mapping).
fn distort_nearest<T: Copy + Default>(k: &d3fields_core::Intrinsics, undistorted: &[T], channels: usize) -> Vec<T> {
    let [k1, k2, p1, p2, k3] = LENS;
    let mut out = vec![T::default(); undistorted.len()];
    for vd in 0..H {
        for ud in 0..W {
            let (xd, yd) = ((ud as f64 - k.cx) / k.fx, (vd as f64 - k.cy) / k.fy);
            let (mut x, mut y) = (xd, yd);
            for _ in 0..50 {
                let r2 = x * x + y * y;
                let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
                let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
                let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
                x = (xd - dx) / radial;
                y = (yd - dy) / radial;
            }
            let (u, v) = ((k.fx * x + k.cx).round(), (k.fy * y + k.cy).round());
            if u >= 0.0 && v >= 0.0 && (u as usize) < W && (v as usize) < H {
                let (src, dst) = ((v as usize * W + u as usize) * channels, (vd * W + ud) * channels);
                out[dst..dst + channels].copy_from_slice(&undistorted[src..src + channels]);
            }
        }
    }
    out
}

/// Writes the rig: 3 cameras, 16UC1 (cameras 0 and 2) and big-endian padded
/// 32FC1 (camera 1) depth, rgb8 / padded bgr8 / rgba8 colour, camera 2 with
/// plumb_bob distortion; tf world → base_link (static) → rig (dynamic) →
/// cam_i_link (static) → cam_i optical (static); jittered stamps, one
/// dropped colour image.
fn write_rig(path: &std::path::Path, faults: &Faults) -> Truth {
    let scene = Tabletop::new(3, 0);
    let spec = RenderSpec { grid_rows: 6, grid_cols: 8, color: true };
    let cameras: Vec<Camera> = corner_cameras(W, H, F, 0.8, 0.6).unwrap().into_iter().take(3).collect();
    let mut bag = if faults.zstd { BagWriter::create_compressed(path) } else { BagWriter::create(path) }.unwrap();

    // tf: static chain, then the dynamic rig edge every 50 ms over all stamps.
    let world_t_rig = world_t_base() * base_t_rig();
    let mut statics = vec![to_msg("world", "base_link", T0, &world_t_base())];
    for (i, cam) in cameras.iter().enumerate() {
        let rig_t_optical = world_t_rig.inverse() * isometry_of(cam);
        let rig_t_link = rig_t_optical * link_t_optical().inverse();
        statics.push(to_msg("rig", &format!("cam_{i}_link"), T0, &rig_t_link));
        statics.push(to_msg(&format!("cam_{i}_link"), &optical(i), T0, &link_t_optical()));
    }
    bag.write_tf("/tf_static", T0 - DT, &TfMessage { transforms: statics }).unwrap();
    let mut t = T0 - 50_000_000 + faults.tf_late_ns;
    while t <= T0 + FRAMES as i64 * DT {
        bag.write_tf("/tf", t, &TfMessage { transforms: vec![to_msg("base_link", "rig", t, &base_t_rig())] }).unwrap();
        t += 50_000_000;
    }

    let mut truth = Truth { cameras: cameras.clone(), depth_m: vec![], rgb: vec![] };
    for (i, cam) in cameras.iter().enumerate() {
        let view = scene.render(cam, &spec).unwrap();
        let k = *cam.intrinsics();
        let d = if i == 2 { LENS.to_vec() } else { vec![0.0; 5] };
        let mut info = camera_info(i, T0, &k, d);
        if faults.uncalibrated && i == 0 {
            info.k[0] = 0.0;
        }
        bag.write_camera_info(&topic(i, "info"), &info).unwrap();

        let color8: Vec<u8> = view.color().unwrap().iter().map(|&c| (c * 255.0).round() as u8).collect();
        let rgb: Vec<f32> = color8.iter().map(|&b| b as f32 / 255.0).collect();
        let mm: Vec<u16> = view.depth_m().iter().map(|&d| (d * 1000.0).round() as u16).collect();
        let depth_m: Vec<f32> = if i == 1 {
            // 32FC1 in metres; a few NaN and ∞ pixels read back as no reading.
            view.depth_m().iter().enumerate().map(|(p, &d)| if p % 97 == 5 { 0.0 } else { d }).collect()
        } else {
            mm.iter().map(|&v| f32::from(v) * 1e-3).collect()
        };
        let (raw_rgb8, raw_mm) =
            if i == 2 { (distort_nearest(&k, &color8, 3), distort_nearest(&k, &mm, 1)) } else { (color8, mm) };

        let header = |stream: usize, frame: usize| Header {
            stamp: Time::from_ns(stamp(i, frame, stream)),
            frame_id: optical(i),
        };
        for frame in 0..FRAMES {
            // Colour: cam 0 rgb8, cam 1 bgr8 with 5 bytes of row padding, cam 2 rgba8.
            let (encoding, bpp, pad) = [("rgb8", 3, 0), ("bgr8", 3, 5), ("rgba8", 4, 0)][i];
            let mut data = Vec::with_capacity(H * (W * bpp + pad));
            for v in 0..H {
                for u in 0..W {
                    let p = &raw_rgb8[(v * W + u) * 3..(v * W + u) * 3 + 3];
                    match encoding {
                        "bgr8" => data.extend([p[2], p[1], p[0]]),
                        "rgba8" => data.extend([p[0], p[1], p[2], 255]),
                        _ => data.extend_from_slice(p),
                    }
                }
                data.extend(std::iter::repeat_n(0xAB, pad));
            }
            let mut encoding = encoding.to_string();
            if let Some((c, f, e)) = faults.color_encoding
                && (c, f) == (i, frame)
            {
                encoding = e.into();
            }
            let img = Image {
                header: header(0, frame),
                height: H as u32,
                width: W as u32,
                encoding,
                is_bigendian: 0,
                step: (W * bpp + pad) as u32,
                data: Bytes(&data),
            };
            if (i, frame) == DROPPED {
                // dropped by the recorder
            } else if faults.schema_mismatch == Some((i, frame)) {
                let bytes = d3fields_core::ros2::cdr::encode(&info).unwrap();
                bag.write_raw(&topic(i, "color"), d3fields_core::ros2::messages::IMAGE, stamp(i, frame, 0), &bytes)
                    .unwrap();
            } else {
                bag.write_image(&topic(i, "color"), &img).unwrap();
            }

            // Depth: cam 1 32FC1 big-endian with 4 bytes of padding; others 16UC1.
            let (encoding, big, data, step) = if i == 1 {
                let mut data = Vec::with_capacity(H * (W * 4 + 4));
                for v in 0..H {
                    for u in 0..W {
                        let p = v * W + u;
                        let d = if p % 97 == 5 { [f32::NAN, f32::INFINITY][p % 2] } else { view.depth_m()[p] };
                        data.extend(d.to_be_bytes());
                    }
                    data.extend([0u8; 4]);
                }
                ("32FC1", 1, data, W * 4 + 4)
            } else {
                ("16UC1", 0, raw_mm.iter().flat_map(|v| v.to_le_bytes()).collect(), W * 2)
            };
            let mut data = data;
            if faults.short_depth == Some((i, frame)) {
                data.truncate(data.len() / 2);
            }
            let img = Image {
                header: header(1, frame),
                height: H as u32,
                width: W as u32,
                encoding: encoding.into(),
                is_bigendian: big,
                step: step as u32,
                data: Bytes(&data),
            };
            bag.write_image(&topic(i, "depth"), &img).unwrap();
        }
        truth.depth_m.push(depth_m);
        truth.rgb.push(rgb);
    }
    bag.finish().unwrap();
    truth
}

fn temp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("d3fields_ros2_{name}_{}.mcap", std::process::id()))
}

fn direct_view(camera: &Camera, depth_m: &[f32], rgb: &[f32]) -> View {
    let map = color_descriptor(d3fields_core::descriptor_provider::ColorImage { width: W, height: H, rgb }).unwrap();
    View::new(camera.clone(), depth_m.to_vec(), map, InstanceMasks::labels(vec![0; W * H], 1).unwrap())
        .unwrap()
        .with_color(rgb.to_vec())
        .unwrap()
}

fn all_frames(bag: &Bag, params: &SyncParams) -> Vec<(i64, Vec<View>)> {
    bag.frames(params, &color_descriptor, None).collect::<Result<Vec<_>, _>>().unwrap()
}

#[test]
fn rig_is_discovered_and_synchronised() {
    for zstd in [false, true] {
        let path = temp(&format!("discover_{zstd}"));
        write_rig(&path, &Faults { zstd, ..Faults::default() });
        let bag = Bag::open(&path).unwrap();
        let cams = bag.cameras();
        assert_eq!(cams.iter().map(|c| c.topics.name.as_str()).collect::<Vec<_>>(), ["/cam_0", "/cam_1", "/cam_2"]);
        assert_eq!(cams[1].topics.depth, "/cam_1/depth/image_rect_raw");
        assert_eq!((cams[1].color_messages, cams[0].color_messages), (FRAMES - 1, FRAMES));
        assert_eq!(cams.iter().map(|c| c.distorted).collect::<Vec<_>>(), [false, false, true]);
        assert_eq!(bag.num_frames(), FRAMES - 1, "the frame with the dropped image is left out");
        let (first, last) = bag.time_span_ns().unwrap();
        assert!(first >= T0 - 5_000_000 && last <= T0 + (FRAMES as i64 - 1) * DT + 5_000_000);
        let stamps: Vec<i64> = bag.synced_frames(20_000_000).iter().map(|f| f.stamp_ns).collect();
        let expected: Vec<i64> = (0..FRAMES).filter(|&f| f != DROPPED.1).map(|f| stamp(0, f, 0)).collect();
        assert_eq!(stamps, expected);
        // A tolerance below the jitter loses frames.
        assert!(bag.synced_frames(1_000_000).len() < FRAMES - 1);
        assert!(bag.bad_messages().is_empty());
    }
}

#[test]
fn bag_views_match_direct_views() {
    let path = temp("match");
    let truth = write_rig(&path, &Faults::default());
    let bag = Bag::open(&path).unwrap();
    let frames = all_frames(&bag, &SyncParams::default());
    assert_eq!(frames.len(), FRAMES - 1);
    let grid = Grid::new([-0.3, -0.35, -0.05], [0.3, 0.25, 0.2], 0.02).unwrap();
    let points = grid.points();
    for (_, views) in &frames {
        assert_eq!(views.len(), 3);
        for (i, view) in views.iter().enumerate() {
            let (got, want) = (view.camera().world_to_camera(), truth.cameras[i].world_to_camera());
            assert!((got - want).abs().max() < 1e-9, "camera {i} extrinsics through the tf chain");
            assert_eq!(view.camera().intrinsics(), truth.cameras[i].intrinsics());
        }
        // No resampling for cameras 0 and 1: pixels bit for bit.
        for (i, view) in views.iter().enumerate().take(2) {
            assert_eq!(view.depth_m(), truth.depth_m[i].as_slice(), "camera {i} depth");
            assert_eq!(view.color().unwrap(), truth.rgb[i].as_slice(), "camera {i} colour");
        }
        // Fused geometry: bit for bit with the bag's cameras, within 1e-5 m with the true poses.
        let bag_field = Field::new(views[..2].to_vec(), FieldParams::default()).unwrap();
        let same_cameras: Vec<View> =
            (0..2).map(|i| direct_view(views[i].camera(), &truth.depth_m[i], &truth.rgb[i])).collect();
        let true_cameras: Vec<View> =
            (0..2).map(|i| direct_view(&truth.cameras[i], &truth.depth_m[i], &truth.rgb[i])).collect();
        let g_bag = bag_field.geometry(&points).unwrap();
        let g_same = Field::new(same_cameras, FieldParams::default()).unwrap().geometry(&points).unwrap();
        let g_true = Field::new(true_cameras, FieldParams::default()).unwrap().geometry(&points).unwrap();
        assert_eq!(g_bag.d, g_same.d);
        assert_eq!(g_bag.valid, g_same.valid);
        assert!(g_bag.valid.iter().filter(|&&v| v).count() > points.len() / 4);
        assert_eq!(g_bag.valid, g_true.valid);
        let worst = g_bag.d.iter().zip(&g_true.d).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "geometry through tf vs true poses: {worst}");

        // Camera 2, undistorted: nearly every reading within a few mm of the pinhole truth.
        let (d2, t2) = (views[2].depth_m(), &truth.depth_m[2]);
        let close = d2.iter().zip(t2).filter(|&(&a, &b)| b > 0.0 && (a - b).abs() <= 0.005).count();
        let valid = t2.iter().filter(|&&b| b > 0.0).count();
        assert!(close as f64 > 0.9 * valid as f64, "undistorted depth: {close} of {valid} within 5 mm");
        let c2 = views[2].color().unwrap();
        let centre = (H / 2 * W + W / 2) * 3;
        for c in 0..3 {
            assert!((c2[centre + c] - truth.rgb[2][centre + c]).abs() < 1e-3, "undistorted colour at the centre");
        }
    }
    // All three views fuse.
    let field = Field::new(frames[0].1.clone(), FieldParams::default()).unwrap();
    assert!(field.geometry(&points).unwrap().valid.iter().any(|&v| v));
}

#[test]
fn world_frame_is_chosen_by_the_caller() {
    let path = temp("world_frame");
    let truth = write_rig(&path, &Faults::default());
    let bag = Bag::open(&path).unwrap();
    let params = SyncParams { world_frame: "base_link".into(), ..SyncParams::default() };
    let (_, views) = bag.frames(&params, &color_descriptor, None).next().unwrap().unwrap();
    // base_link → camera = (world → camera) · (base_link → world)⁻¹ … = T_wc · world_T_base.
    let want = truth.cameras[0].world_to_camera() * world_t_base().to_homogeneous();
    assert!((views[0].camera().world_to_camera() - want).abs().max() < 1e-9);
}

#[test]
fn undistortion_samples_the_forward_model() {
    // A ramp raw image: the undistorted value at (u, v) is the raw value at
    // the rounded distorted pixel, computed here independently.
    let k = d3fields_core::Intrinsics::new(F, F, 31.5, 23.5, W, H).unwrap();
    let info = camera_info(0, 0, &k, LENS.to_vec());
    let calib = Calibration::from_camera_info(&info).unwrap();
    let raw: Vec<f32> = (0..W * H).map(|p| 1.0 + (p % W) as f32 * 0.01 + (p / W) as f32 * 0.001).collect();
    let out = calib.undistort_depth(&raw);
    let [k1, k2, p1, p2, k3] = LENS;
    let mut checked = 0;
    for v in 0..H {
        for u in 0..W {
            let (x, y) = ((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy);
            let r2 = x * x + y * y;
            let radial = 1.0 + k1 * r2 + k2 * r2.powi(2) + k3 * r2.powi(3);
            let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            let (ud, vd) = ((k.fx * xd + k.cx).round(), (k.fy * yd + k.cy).round());
            let want = if ud >= 0.0 && vd >= 0.0 && (ud as usize) < W && (vd as usize) < H {
                raw[vd as usize * W + ud as usize]
            } else {
                0.0
            };
            assert_eq!(out[v * W + u], want, "pixel ({u}, {v})");
            checked += usize::from(want > 0.0 && (ud as usize, vd as usize) != (u, v));
        }
    }
    assert!(checked > 100, "the lens moves pixels ({checked})");
}

/// The error of a bag's first failing frame.
fn first_error(path: &std::path::Path, params: &SyncParams) -> Error {
    let bag = Bag::open(path).unwrap();
    bag.frames(params, &color_descriptor, None).find_map(Result::err).expect("an error")
}

fn assert_message(err: &Error, topic: &str, index: usize, reason: &str) {
    match err {
        Error::Message { topic: t, index: i, reason: r, .. } => {
            assert_eq!((t.as_str(), *i), (topic, index), "{err}");
            assert!(r.contains(reason), "reason `{r}` lacks `{reason}`");
        }
        other => panic!("expected a message error, got {other}"),
    }
}

#[test]
fn truncated_and_corrupt_files_are_errors() {
    let path = temp("truncated");
    write_rig(&path, &Faults::default());
    let bytes = std::fs::read(&path).unwrap();
    for cut in [bytes.len() / 2, bytes.len() - 10, 20] {
        let err = Bag::from_bytes(&bytes[..cut], "cut.mcap", &TopicLayout::default()).unwrap_err();
        assert!(
            matches!(&err, Error::Format { path, reason } if path == "cut.mcap" && reason.contains("MCAP")),
            "{err}"
        );
    }
    let mut corrupt = bytes.clone();
    corrupt[..8].copy_from_slice(b"\x89XXXX\r\n\n");
    assert!(matches!(Bag::from_bytes(&corrupt, "c.mcap", &TopicLayout::default()), Err(Error::Format { .. })));
    // A record length pointing past the end.
    let mut corrupt = bytes;
    corrupt[9..17].copy_from_slice(&u64::MAX.to_le_bytes());
    assert!(matches!(Bag::from_bytes(&corrupt, "c.mcap", &TopicLayout::default()), Err(Error::Format { .. })));
    assert!(matches!(Bag::open(temp("does_not_exist")), Err(Error::Io { .. })));
}

#[test]
fn unknown_encoding_is_an_error_and_skip_bad_counts_it() {
    let path = temp("encoding");
    write_rig(&path, &Faults { color_encoding: Some((0, 2, "yuv422")), ..Faults::default() });
    let err = first_error(&path, &SyncParams::default());
    assert_message(&err, "/cam_0/color/image_raw", 2, "unsupported colour encoding `yuv422`");
    assert!(err.to_string().contains("topic `/cam_0/color/image_raw`, message 2"), "{err}");

    let bag = Bag::open(&path).unwrap();
    let params = SyncParams { skip_bad: true, ..SyncParams::default() };
    let mut frames = bag.frames(&params, &color_descriptor, None);
    let got: Vec<i64> = frames.by_ref().map(|f| f.unwrap().0).collect();
    assert_eq!(got.len(), FRAMES - 2);
    assert!(!got.contains(&stamp(0, 2, 0)));
    assert_eq!(frames.skipped().len(), 1);
}

#[test]
fn schema_mismatch_is_an_error() {
    let path = temp("schema");
    write_rig(&path, &Faults { schema_mismatch: Some((2, 4)), ..Faults::default() });
    let bag = Bag::open(&path).unwrap();
    assert_eq!(bag.bad_messages().len(), 1);
    assert_message(&bag.bad_messages()[0], "/cam_2/color/image_raw", 4, "do not match the schema");
    let err = first_error(&path, &SyncParams::default());
    assert_message(&err, "/cam_2/color/image_raw", 4, "do not match the schema");
    let params = SyncParams { skip_bad: true, ..SyncParams::default() };
    let mut frames = bag.frames(&params, &color_descriptor, None);
    assert_eq!(frames.by_ref().filter(Result::is_ok).count(), FRAMES - 2);
    assert_eq!(frames.skipped().len(), 1);
}

#[test]
fn step_times_height_beyond_the_data_is_an_error() {
    let path = temp("short");
    write_rig(&path, &Faults { short_depth: Some((1, 0)), ..Faults::default() });
    let err = first_error(&path, &SyncParams::default());
    assert_message(&err, "/cam_1/depth/image_rect_raw", 0, "exceeds");
}

#[test]
fn tf_without_a_path_or_outside_the_buffer_is_an_error() {
    let path = temp("tf");
    write_rig(&path, &Faults::default());
    let params = SyncParams { world_frame: "map".into(), ..SyncParams::default() };
    assert_message(&first_error(&path, &params), "/cam_0/color/image_raw", 0, "no tf path");

    let path = temp("tf_late");
    write_rig(&path, &Faults { tf_late_ns: 2 * DT, ..Faults::default() });
    assert_message(&first_error(&path, &SyncParams::default()), "/cam_0/color/image_raw", 0, "outside the tf buffer");
    let bag = Bag::open(&path).unwrap();
    let params = SyncParams { skip_bad: true, ..SyncParams::default() };
    let mut frames = bag.frames(&params, &color_descriptor, None);
    let ok = frames.by_ref().filter(Result::is_ok).count();
    assert!((2..FRAMES - 1).contains(&ok), "{ok}");
    assert_eq!(frames.skipped().len(), FRAMES - 1 - ok);
}

#[test]
fn calibration_problems_are_errors() {
    let path = temp("uncalibrated");
    write_rig(&path, &Faults { uncalibrated: true, ..Faults::default() });
    assert_message(&first_error(&path, &SyncParams::default()), "/cam_0/color/camera_info", 0, "not calibrated");
    let path = temp("distorted");
    write_rig(&path, &Faults::default());
    let params = SyncParams { undistort: false, ..SyncParams::default() };
    assert_message(&first_error(&path, &params), "/cam_2/color/camera_info", 0, "undistort is off");
}

#[test]
fn no_camera_is_an_error() {
    let path = temp("empty");
    BagWriter::create(&path).unwrap().finish().unwrap();
    assert!(matches!(Bag::open(&path), Err(Error::Format { reason, .. }) if reason.contains("no camera")));
}

/// A one-camera bag whose colour is a `CompressedImage` of `format` and `data`.
fn write_compressed(path: &std::path::Path, format: &str, data: &[u8], k: &d3fields_core::Intrinsics) {
    use d3fields_core::ros2::messages::CompressedImage;
    let mut bag = BagWriter::create(path).unwrap();
    let pose = Isometry3::translation(0.0, 0.0, -1.0);
    bag.write_tf("/tf_static", T0, &TfMessage { transforms: vec![to_msg("world", &optical(0), T0, &pose)] }).unwrap();
    bag.write_camera_info(&topic(0, "info"), &camera_info(0, T0, k, vec![])).unwrap();
    let header = Header { stamp: Time::from_ns(T0), frame_id: optical(0) };
    let img = CompressedImage { header: header.clone(), format: format.into(), data: Bytes(data) };
    bag.write_compressed_image("/cam_0/color/image_raw/compressed", &img).unwrap();
    let mm: Vec<u8> = (0..k.width * k.height).flat_map(|_| 1000u16.to_le_bytes()).collect();
    let depth = Image {
        header,
        height: k.height as u32,
        width: k.width as u32,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: k.width as u32 * 2,
        data: Bytes(&mm),
    };
    bag.write_image(&topic(0, "depth"), &depth).unwrap();
    bag.finish().unwrap();
}

#[test]
fn compressed_colour_png_and_jpeg() {
    use image::ImageEncoder;
    let k = d3fields_core::Intrinsics::new(F, F, 15.5, 11.5, 32, 24).unwrap();
    let pixels: Vec<u8> = (0..32 * 24 * 3).map(|i| ((i * 37) % 256) as u8).collect();
    let smooth: Vec<u8> = (0..32 * 24 * 3).map(|i| ((i / 3) % 32 * 8) as u8).collect();
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png).write_image(&pixels, 32, 24, image::ExtendedColorType::Rgb8).unwrap();
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95)
        .write_image(&smooth, 32, 24, image::ExtendedColorType::Rgb8)
        .unwrap();
    let path = temp("compressed");
    for (format, data, source, tolerance) in
        [("png", &png, &pixels, 0.0f32), ("rgb8; jpeg compressed bgr8", &jpeg, &smooth, 0.05)]
    {
        write_compressed(&path, format, data, &k);
        let bag = Bag::open(&path).unwrap();
        assert_eq!(bag.cameras()[0].topics.color, "/cam_0/color/image_raw/compressed");
        let (_, views) = bag.frames(&SyncParams::default(), &color_descriptor, None).next().unwrap().unwrap();
        let got = views[0].color().unwrap();
        let mean_error: f32 =
            got.iter().zip(source.iter()).map(|(&a, &b)| (a - b as f32 / 255.0).abs()).sum::<f32>() / got.len() as f32;
        assert!(mean_error <= tolerance, "{format}: mean error {mean_error}");
        assert_eq!(views[0].depth_m()[0], 1.0);
    }
    write_compressed(&path, "16UC1; compressedDepth png", &png, &k);
    let err = first_error(&path, &SyncParams::default());
    assert_message(&err, "/cam_0/color/image_raw/compressed", 0, "compressedDepth");
    write_compressed(&path, "png", &png[..png.len() / 2], &k);
    assert_message(
        &first_error(&path, &SyncParams::default()),
        "/cam_0/color/image_raw/compressed",
        0,
        "cannot decode",
    );
}

#[test]
fn depth_of_another_size_is_an_error_or_resampled() {
    // Colour 8 × 6, depth 4 × 3 (each depth pixel covers 2 × 2 colour pixels).
    let k = d3fields_core::Intrinsics::new(8.0, 8.0, 3.5, 2.5, 8, 6).unwrap();
    let path = temp("resample");
    let mut bag = BagWriter::create(&path).unwrap();
    let pose = Isometry3::translation(0.0, 0.0, -1.0);
    bag.write_tf("/tf_static", T0, &TfMessage { transforms: vec![to_msg("world", &optical(0), T0, &pose)] }).unwrap();
    bag.write_camera_info(&topic(0, "info"), &camera_info(0, T0, &k, vec![])).unwrap();
    let header = Header { stamp: Time::from_ns(T0), frame_id: optical(0) };
    let rgb = vec![100u8; 8 * 6 * 3];
    let color = Image {
        header: header.clone(),
        height: 6,
        width: 8,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: 24,
        data: Bytes(&rgb),
    };
    bag.write_image(&topic(0, "color"), &color).unwrap();
    let mm: Vec<u16> = (0..12).map(|p| 1000 + p as u16).collect();
    let bytes: Vec<u8> = mm.iter().flat_map(|v| v.to_le_bytes()).collect();
    let depth =
        Image { header, height: 3, width: 4, encoding: "16UC1".into(), is_bigendian: 0, step: 8, data: Bytes(&bytes) };
    bag.write_image(&topic(0, "depth"), &depth).unwrap();
    bag.finish().unwrap();

    let err = first_error(&path, &SyncParams::default());
    assert_message(&err, &topic(0, "depth"), 0, "depth image is 4×3 but colour image");
    let bag = Bag::open(&path).unwrap();
    let params = SyncParams { resample_depth: true, ..SyncParams::default() };
    let (_, views) = bag.frames(&params, &color_descriptor, None).next().unwrap().unwrap();
    let got = views[0].depth_m();
    for v in 0..6 {
        for u in 0..8 {
            assert_eq!(got[v * 8 + u], f32::from(mm[(v / 2) * 4 + u / 2]) * 1e-3, "pixel ({u}, {v})");
        }
    }
}

#[test]
fn depth_in_another_frame_than_colour_is_an_error() {
    // The RealSense driver's unaligned depth carries the depth optical frame:
    // fusing it as if seen from the colour camera would be wrong geometry.
    let k = d3fields_core::Intrinsics::new(8.0, 8.0, 3.5, 2.5, 8, 6).unwrap();
    let path = temp("unregistered");
    let mut bag = BagWriter::create(&path).unwrap();
    let pose = Isometry3::translation(0.0, 0.0, -1.0);
    bag.write_tf("/tf_static", T0, &TfMessage { transforms: vec![to_msg("world", &optical(0), T0, &pose)] }).unwrap();
    bag.write_camera_info(&topic(0, "info"), &camera_info(0, T0, &k, vec![])).unwrap();
    let rgb = vec![100u8; 8 * 6 * 3];
    let color = Image {
        header: Header { stamp: Time::from_ns(T0), frame_id: optical(0) },
        height: 6,
        width: 8,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: 24,
        data: Bytes(&rgb),
    };
    bag.write_image(&topic(0, "color"), &color).unwrap();
    let bytes: Vec<u8> = (0..48u16).flat_map(|p| (1000 + p).to_le_bytes()).collect();
    let depth = Image {
        header: Header { stamp: Time::from_ns(T0), frame_id: "cam_0_depth_optical_frame".into() },
        height: 6,
        width: 8,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: 16,
        data: Bytes(&bytes),
    };
    bag.write_image(&topic(0, "depth"), &depth).unwrap();
    bag.finish().unwrap();
    let err = first_error(&path, &SyncParams::default());
    assert_message(&err, &topic(0, "depth"), 0, "depth is in frame `cam_0_depth_optical_frame`");
}

/// Image messages whose width × height (or step) claim more than the data
/// holds, or more than `MAX_IMAGE_PIXELS`, are errors before anything is allocated.
#[test]
fn image_header_claiming_a_huge_size_is_an_error() {
    use d3fields_core::ros2::image::{color_rgb, depth_m};
    use d3fields_core::ros2::messages::{Bytes, Header, Image};
    let data = [7u8; 64];
    let image = |encoding: &str, width: u32, height: u32, step: u32| Image {
        header: Header::default(),
        height,
        width,
        encoding: encoding.into(),
        is_bigendian: 0,
        step,
        data: Bytes(&data),
    };
    assert_eq!(color_rgb(&image("rgb8", 2, 2, 6)).unwrap().values.len(), 12);
    for (w, h, step, what) in [
        (1 << 20, 1 << 20, 3 << 20, "MAX_IMAGE_PIXELS"),
        (u32::MAX, u32::MAX, u32::MAX, "MAX_IMAGE_PIXELS"),
        (4096, 4096, 3 * 4096, "exceeds the 64 bytes"),
        (2, 1 << 24, u32::MAX, "exceeds the 64 bytes"),
    ] {
        let err = color_rgb(&image("rgb8", w, h, step)).unwrap_err();
        assert!(err.contains(what), "{w}×{h} step {step}: {err}");
        let err = depth_m(&image("16UC1", w, h, step)).unwrap_err();
        assert!(err.contains(what), "{w}×{h} step {step}: {err}");
    }
}
