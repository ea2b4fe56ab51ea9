//! Writes the seed corpora of the fuzz targets (`fuzz/`): small real files
//! made by the code's own writers, one folder per target.
//!
//! ```text
//! cargo run --example fuzz_seeds -- fuzz/seeds [fuzz/artifacts-kept]
//! ```
//!
//! With a second folder it also writes there the hand-made inputs that
//! crashed a reader before its fix (found by the readers' tests, kept
//! beside the fuzzers' crashes as `handmade-*`).
//!
//! Then `cargo +nightly fuzz cmin <target> fuzz/corpus/<target> fuzz/seeds/<target>`
//! merges them into the committed corpora (see `fuzz/README.md`). Every file
//! is deterministic (fixed seeds), so rerunning writes the same bytes.

use std::path::{Path, PathBuf};

use d3fields_core::View;
use d3fields_core::record::Recorder;
use d3fields_core::ros2::BagWriter;
use d3fields_core::ros2::messages::{
    Bytes, CameraInfo, Header, Image, Quaternion, RegionOfInterest, TfMessage, Time, Transform, TransformStamped,
    Vector3,
};
use d3fields_core::synthetic::{RenderSpec, Tabletop, corner_cameras};
use d3fields_mppi::{GraphFrame, NetworkConfig, OutputHead, PropNet, PushSequences, Sequence, checkpoint};
use rand::{RngCore, SeedableRng};

#[allow(dead_code)]
#[path = "../fuzz/src/lib.rs"]
mod harness;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

fn write(dir: &Path, target: &str, name: &str, bytes: &[u8]) -> Result<()> {
    let d = dir.join(target);
    std::fs::create_dir_all(&d)?;
    std::fs::write(d.join(name), bytes)?;
    Ok(())
}

/// Small colour views of the synthetic tabletop from its four corner cameras.
fn views(width: usize, height: usize, seed: u64) -> Result<Vec<View>> {
    let scene = Tabletop::new(3, seed);
    let spec = RenderSpec { grid_rows: 2, grid_cols: 3, color: true };
    Ok(corner_cameras(width, height, width as f64, 0.8, 0.6)?
        .iter()
        .map(|c| scene.render(c, &spec))
        .collect::<std::result::Result<_, _>>()?)
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("d3fields_fuzz_seeds_{name}_{}", std::process::id()))
}

fn main() -> Result<()> {
    let out = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "fuzz/seeds".into()));

    // URDF: the shipped Gen3 arm, and a minimal chain.
    write(&out, "urdf", "gen3.urdf", sim_rapier::GEN3_URDF.as_bytes())?;
    let tiny = r#"<robot name="r"><link name="base_link"/><link name="pusher_link"/>
<joint name="j" type="revolute"><parent link="base_link"/><child link="pusher_link"/>
<origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;
    write(&out, "urdf", "tiny.urdf", tiny.as_bytes())?;

    // Reference layout: one camera's four files, packed.
    for (w, h, seed) in [(8usize, 6usize, 1u64), (20, 15, 2)] {
        let dir = temp("layout");
        d3fields_core::dataset::write_frame(&dir, "0", &views(w, h, seed)?[..1])?;
        let cam = dir.join("camera_0");
        let files = [
            std::fs::read(cam.join("color/0.png"))?,
            std::fs::read(cam.join("depth/0.png"))?,
            std::fs::read(cam.join("camera_extrinsics.npy"))?,
            std::fs::read(cam.join("camera_params.npy"))?,
        ];
        let parts: Vec<&[u8]> = files.iter().map(Vec::as_slice).collect();
        write(&out, "reference_layout", &format!("camera_{w}x{h}"), &harness::pack(&parts))?;
        std::fs::remove_dir_all(&dir).ok();
    }

    // MCAP replay: two cameras at two times.
    let path = temp("replay.mcap");
    let mut rec = Recorder::create(&path)?;
    let v = views(8, 6, 3)?;
    rec.log_views(1, &v[..2])?;
    rec.log_views(2, &v[2..3])?;
    rec.finish()?;
    write(&out, "mcap_replay", "two_cameras.mcap", &std::fs::read(&path)?)?;
    std::fs::remove_file(&path).ok();

    // Checkpoints: small networks with each head, feature frame and depth.
    for (name, layers, head, frame) in [
        ("displacement_world", 2, OutputHead::Displacement, GraphFrame::World),
        ("rigid_push_3", 3, OutputHead::PlanarRigid, GraphFrame::Push),
    ] {
        let mut config = NetworkConfig { hidden: 4, mlp_layers: layers, head, ..Default::default() };
        config.graph.frame = frame;
        let net = PropNet::new(config, 7)?;
        write(&out, "checkpoint", &format!("{name}.safetensors"), &checkpoint::to_safetensors(&net)?)?;
    }

    // PCA basis of 5 channels.
    let c = 5;
    let mean: Vec<f32> = (0..c).map(|i| i as f32 * 0.1).collect();
    let mut components = vec![0.0f32; 3 * c];
    for k in 0..3 {
        components[k * c + k] = 1.0;
    }
    let pca = d3fields_core::pca::Pca::from_parts(mean, components, [[-1.0, 1.0], [-0.5, 0.5], [0.0, 2.0]])?;
    let mut bytes = Vec::new();
    pca.write(&mut bytes)?;
    write(&out, "pca_basis", "c5.d3pca", &bytes)?;

    // ROS 2: the writer's example bag, and the same messages in a
    // compressed-chunk bag (the other read path).
    let path = temp("example.mcap");
    BagWriter::write_example(&path)?;
    let example = std::fs::read(&path)?;
    write(&out, "ros2_bag", "example.mcap", &example)?;
    let compressed = temp("compressed.mcap");
    let mut bag = BagWriter::create_compressed(&compressed)?;
    let (w, h) = (3u32, 2u32);
    let stamp = Time { sec: 2, nanosec: 5 };
    let header = Header { stamp, frame_id: "cam_optical".into() };
    let tf = TfMessage {
        transforms: vec![TransformStamped {
            header: Header { stamp, frame_id: "world".into() },
            child_frame_id: "cam_optical".into(),
            transform: Transform {
                translation: Vector3 { x: 0.0, y: 0.0, z: 1.0 },
                rotation: Quaternion { x: 1.0, y: 0.0, z: 0.0, w: 0.0 },
            },
        }],
    };
    bag.write_tf("/tf", stamp.to_ns(), &tf)?;
    bag.write_camera_info(
        "/cam/color/camera_info",
        &CameraInfo {
            header: header.clone(),
            height: h,
            width: w,
            distortion_model: "plumb_bob".into(),
            d: vec![0.01, 0.0, 0.0, 0.0, 0.0],
            k: [3.0, 0.0, 1.0, 0.0, 3.0, 0.5, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [3.0, 0.0, 1.0, 0.0, 0.0, 3.0, 0.5, 0.0, 0.0, 0.0, 1.0, 0.0],
            binning_x: 0,
            binning_y: 0,
            roi: RegionOfInterest::default(),
        },
    )?;
    let bgr = vec![200u8; (w * h * 3) as usize];
    let depth: Vec<u8> = (0..w * h).flat_map(|i| (0.5f32 + i as f32 * 0.1).to_le_bytes()).collect();
    let image = |encoding: &str, step: u32, data: &'static [u8]| Image {
        header: header.clone(),
        height: h,
        width: w,
        encoding: encoding.into(),
        is_bigendian: 0,
        step,
        data: Bytes(data),
    };
    let bgr: &'static [u8] = Box::leak(bgr.into_boxed_slice());
    let depth: &'static [u8] = Box::leak(depth.into_boxed_slice());
    bag.write_image("/cam/color/image_raw", &image("bgr8", w * 3, bgr))?;
    bag.write_image("/cam/aligned_depth_to_color/image_raw", &image("32FC1", w * 4, depth))?;
    bag.finish()?;
    write(&out, "ros2_bag", "distorted_compressed.mcap", &std::fs::read(&compressed)?)?;
    std::fs::remove_file(&path).ok();
    std::fs::remove_file(&compressed).ok();

    // Field: random bytes (the target decodes any bytes into views).
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(26);
    for len in [16usize, 200, 1000, 3000] {
        let mut b = vec![0u8; len];
        rng.fill_bytes(&mut b);
        write(&out, "field", &format!("random_{len}"), &b)?;
    }
    for byte in [0x40u8, 0x80, 0xc0] {
        write(&out, "field", &format!("constant_{byte:02x}"), &[byte; 800])?;
    }

    // Push data set: two short sequences.
    let seq = |seed: u64| Sequence {
        instance_ids: vec![0, 0, 1],
        keypoints: (0..3 * 3 * 3).map(|i| i as f32 * 0.01).collect(),
        pusher: vec![0.0, 0.0, 0.02, 0.01, 0.0, 0.02, 0.02, 0.0, 0.02],
        seed,
    };
    write(&out, "push_sequences", "two.safetensors", &PushSequences::new(vec![seq(1), seq(2)])?.to_bytes()?)?;

    println!("seeds written under {}", out.display());
    if let Some(kept) = std::env::args().nth(2) {
        handmade_crashes(Path::new(&kept), &out)?;
        println!("hand-made crash inputs written under {kept}");
    }
    Ok(())
}

/// A safetensors file with metadata `key` set to `value` (the JSON header
/// rewritten; tensor offsets are relative to the data, so they stay valid).
fn with_metadata(file: &[u8], key: &str, value: &str) -> Result<Vec<u8>> {
    let n = u64::from_le_bytes(file[..8].try_into()?) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&file[8..8 + n])?;
    header["__metadata__"][key] = serde_json::Value::String(value.into());
    let text = serde_json::to_vec(&header)?;
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(&file[8 + n..]);
    Ok(out)
}

/// Inputs that crashed a reader before its fix (issue 26).
fn handmade_crashes(kept: &Path, seeds: &Path) -> Result<()> {
    let ckpt = std::fs::read(seeds.join("checkpoint/displacement_world.safetensors"))?;
    // "capacity overflow" panic in PropNet::zeros.
    write(kept, "checkpoint", "handmade-hidden-1e9", &with_metadata(&ckpt, "hidden", "1000000000")?)?;
    // An endless forward pass (libFuzzer: timeout).
    write(
        kept,
        "checkpoint",
        "handmade-propagation-steps-1e8",
        &with_metadata(&ckpt, "propagation_steps", "100000000")?,
    )?;
    // npyz multiplies the shape out unchecked: overflow panic (debug builds).
    let mut header =
        "{'descr': '<f8', 'fortran_order': False, 'shape': (4294967296, 4294967296, 4294967296), }".to_string();
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut npy = b"\x93NUMPY\x01\x00".to_vec();
    npy.extend_from_slice(&(header.len() as u16).to_le_bytes());
    npy.extend_from_slice(header.as_bytes());
    let layout = std::fs::read(seeds.join("reference_layout/camera_8x6"))?;
    let parts = harness::unpack(&layout, 4);
    write(
        kept,
        "reference_layout",
        "handmade-npy-shape-overflow",
        &harness::pack(&[parts[0], parts[1], &npy, parts[3]]),
    )?;
    Ok(())
}
