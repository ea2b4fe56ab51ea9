//! Reading a ROS 2 recording: a 4-camera 640×480 rosbag2 MCAP (`16UC1`
//! depth + `rgb8` colour, uncompressed chunks as rosbag2 writes by default,
//! a static tf per camera), opened, synchronised and decoded into views.
//! The descriptor provider is a constant one-cell map, so the figure is the
//! reader's (a real provider, e.g. DINOv2, costs far more per view).
//!
//! Run: `cargo bench --bench ros2`. Frames are of 4 cameras; the
//! throughput line is frames per second.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use d3fields_core::descriptor_provider::ColorImage;
use d3fields_core::ros2::messages::{
    Bytes, CameraInfo, Header, Image, Quaternion, RegionOfInterest, TfMessage, Time, Transform, TransformStamped,
    Vector3,
};
use d3fields_core::ros2::{Bag, BagWriter, SyncParams};
use d3fields_core::synthetic::w1_views;
use d3fields_core::{DescriptorMap, Result};
use nalgebra::{Rotation3, UnitQuaternion};

const FRAMES: usize = 20;

fn write_bag(path: &std::path::Path) {
    let views = w1_views(4, 0).expect("W1 views");
    let t0: i64 = 1_700_000_000_000_000_000;
    let mut bag = BagWriter::create(path).expect("bag");
    let mut statics = Vec::new();
    for (i, v) in views.iter().enumerate() {
        let m = v.camera().camera_to_world();
        let r = Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
        let q = UnitQuaternion::from_rotation_matrix(&r);
        statics.push(TransformStamped {
            header: Header { stamp: Time::from_ns(t0), frame_id: "world".into() },
            child_frame_id: format!("cam_{i}_optical"),
            transform: Transform {
                translation: Vector3 { x: m[(0, 3)], y: m[(1, 3)], z: m[(2, 3)] },
                rotation: Quaternion { x: q.i, y: q.j, z: q.k, w: q.w },
            },
        });
    }
    bag.write_tf("/tf_static", t0, &TfMessage { transforms: statics }).expect("tf");
    for (i, v) in views.iter().enumerate() {
        let k = *v.camera().intrinsics();
        let header = |t: i64| Header { stamp: Time::from_ns(t), frame_id: format!("cam_{i}_optical") };
        let info = CameraInfo {
            header: header(t0),
            height: k.height as u32,
            width: k.width as u32,
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
            k: [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            binning_x: 0,
            binning_y: 0,
            roi: RegionOfInterest::default(),
        };
        bag.write_camera_info(&format!("/cam_{i}/color/camera_info"), &info).expect("info");
        let rgb: Vec<u8> = v.color().expect("colour").iter().map(|&c| (c * 255.0).round() as u8).collect();
        let mm: Vec<u8> = v.depth_m().iter().flat_map(|&d| ((d * 1000.0).round() as u16).to_le_bytes()).collect();
        for f in 0..FRAMES {
            let t = t0 + f as i64 * 33_333_333 + i as i64 * 1_000_000;
            let image = |encoding: &str, step: usize, data: &[u8]| {
                let img = Image {
                    header: header(t),
                    height: k.height as u32,
                    width: k.width as u32,
                    encoding: encoding.into(),
                    is_bigendian: 0,
                    step: step as u32,
                    data: Bytes(&[]),
                };
                (img, data.to_vec())
            };
            let (img, data) = image("rgb8", k.width * 3, &rgb);
            bag.write_image(&format!("/cam_{i}/color/image_raw"), &Image { data: Bytes(&data), ..img }).expect("rgb");
            let (img, data) = image("16UC1", k.width * 2, &mm);
            bag.write_image(
                &format!("/cam_{i}/aligned_depth_to_color/image_raw"),
                &Image { data: Bytes(&data), ..img },
            )
            .expect("depth");
        }
    }
    bag.finish().expect("finish");
}

fn one_cell(_: ColorImage<'_>) -> Result<DescriptorMap> {
    DescriptorMap::new(1, 1, 3, vec![0.0; 3])
}

fn read_all(path: &std::path::Path) -> usize {
    let bag = Bag::open(path).expect("open");
    let frames = bag.frames(&SyncParams::default(), &one_cell, None);
    frames.map(|f| f.expect("frame").1.len()).sum::<usize>() / 4
}

fn bench(c: &mut Criterion) {
    let path = std::env::temp_dir().join(format!("d3fields_bench_ros2_{}.mcap", std::process::id()));
    write_bag(&path);
    let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    let t = std::time::Instant::now();
    let raw = std::fs::read(&path).expect("read");
    eprintln!("fs::read: {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
    let t = std::time::Instant::now();
    let scanned = d3fields_core::ros2::scan::scan(&raw).map(|s| s.messages.len());
    eprintln!("scan: {:.1} ms, {scanned:?} messages", t.elapsed().as_secs_f64() * 1e3);
    drop(raw);
    let t = std::time::Instant::now();
    let opened = Bag::open(&path).expect("open");
    eprintln!("open alone: {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
    drop(opened);
    let t = std::time::Instant::now();
    assert_eq!(read_all(&path), FRAMES);
    let s = t.elapsed().as_secs_f64();
    eprintln!(
        "one cold pass: open + sync + decode {FRAMES} frames in {:.1} ms = {:.0} frames/s",
        s * 1e3,
        FRAMES as f64 / s
    );
    eprintln!(
        "{FRAMES} frames of 4 cameras 640×480, {:.1} MB, rayon threads {}",
        bytes as f64 / 1e6,
        rayon::current_num_threads()
    );

    let mut group = c.benchmark_group("ros2 bag, 4 × 640×480 16UC1 + rgb8");
    group.sample_size(10);
    group.throughput(Throughput::Elements(FRAMES as u64));
    group.bench_function("open + sync + decode all frames", |b| b.iter(|| read_all(&path)));
    let bag = Bag::open(&path).expect("open");
    group.bench_function("decode all frames (bag open)", |b| {
        b.iter(|| bag.frames(&SyncParams::default(), &one_cell, None).map(|f| f.expect("frame").1.len()).sum::<usize>())
    });
    group.finish();
    let _ = std::fs::remove_file(&path);
}

criterion_group!(benches, bench);
criterion_main!(benches);
