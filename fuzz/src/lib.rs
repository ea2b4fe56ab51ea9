//! The functions the fuzz targets call, one per reader, on the fuzz input's
//! bytes. The stable-toolchain replay test (`tests/d3fields/fuzz_corpus.rs`
//! in the root crate) includes this same file and runs every corpus file and
//! every kept crash through it, so CI keeps the guarantee without nightly.
//!
//! Each function returns whether the reader accepted the input (`Ok`); a
//! panic, abort, hang or huge allocation inside is the bug the fuzzer and the
//! replay test look for. Multi-file inputs (the reference layout's four
//! files) are packed with [`pack`]: each part a little-endian `u32` length
//! then its bytes, the last part the rest of the input.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use d3fields_core::descriptor_provider::color_descriptor;
use d3fields_core::{Camera, DescriptorMap, Field, FieldParams, InstanceMasks, Intrinsics, QueryOutputs, View};

/// A target: the input's bytes → whether the reader accepted them.
pub type Target = fn(&[u8]) -> bool;

/// The targets, by the names of `fuzz/fuzz_targets/<name>.rs` and of the
/// corpus folders `fuzz/corpus/<name>/`.
pub const TARGETS: &[(&str, Target)] = &[
    ("urdf", urdf),
    ("reference_layout", reference_layout),
    ("mcap_replay", mcap_replay),
    ("checkpoint", checkpoint),
    ("pca_basis", pca_basis),
    ("ros2_bag", ros2_bag),
    ("field", field),
    ("push_sequences", push_sequences),
];

/// Splits `data` into `n` parts packed by [`pack`] (missing parts empty).
pub fn unpack(mut data: &[u8], n: usize) -> Vec<&[u8]> {
    let mut parts = Vec::with_capacity(n);
    for _ in 0..n.saturating_sub(1) {
        let len = data.get(..4).map_or(0, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
        data = data.get(4..).unwrap_or(&[]);
        let len = len.min(data.len());
        parts.push(&data[..len]);
        data = &data[len..];
    }
    parts.push(data);
    parts
}

/// Packs `parts` into one input for [`unpack`].
pub fn pack(parts: &[&[u8]]) -> Vec<u8> {
    let mut out = Vec::new();
    for (i, p) in parts.iter().enumerate() {
        if i + 1 < parts.len() {
            out.extend_from_slice(&(p.len() as u32).to_le_bytes());
        }
        out.extend_from_slice(p);
    }
    out
}

/// URDF text → the robot model (`RobotModel::from_urdf_str` with the Gen3
/// link names), then its limits, forward kinematics at zero and the pusher
/// variants.
pub fn urdf(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else { return false };
    let Ok(model) =
        sim_rapier::RobotModel::from_urdf_str(text, sim_rapier::GEN3_BASE_LINK, sim_rapier::GEN3_PUSHER_LINK)
    else {
        return false;
    };
    let q = vec![0.0; model.dof()];
    let _ = model.check_q(&q);
    let _ = model.forward_kinematics(&q);
    let _ = (model.joint_limits_rad(), model.velocity_limits_rad_s(), model.effort_limits_nm());
    let _ = model.clone().with_pusher_radius(0.02);
    let _ = model.with_pusher_paddle(0.05);
    true
}

/// The reference layout's four files of one camera (colour PNG, depth PNG,
/// extrinsics npy, params npy, packed) → a view, as
/// `ReferenceLayout::load_frame` reads them; each npy also through
/// `npy::parse_floats`.
pub fn reference_layout(data: &[u8]) -> bool {
    let parts = unpack(data, 4);
    for p in &parts[2..] {
        let _ = d3fields_core::npy::parse_floats(p, &"fuzz.npy");
    }
    let file = |name: &str, p: &[u8]| (PathBuf::from(name), p.to_vec());
    let files = d3fields_core::dataset::FrameFiles {
        color_png: file("color/0.png", parts[0]),
        depth_png: file("depth/0.png", parts[1]),
        extrinsics_npy: file("camera_extrinsics.npy", parts[2]),
        params_npy: file("camera_params.npy", parts[3]),
    };
    d3fields_core::dataset::view_from_files(
        &files,
        d3fields_core::dataset::DEFAULT_DEPTH_SCALE,
        &color_descriptor,
        None,
    )
    .is_ok()
}

/// An MCAP recording → `record::Replay`, then `load` of its first frames.
pub fn mcap_replay(data: &[u8]) -> bool {
    let Ok(replay) = d3fields_core::record::Replay::from_bytes(data, "fuzz.mcap") else { return false };
    for t in replay.times_ns().into_iter().take(4) {
        let _ = replay.load(t, &color_descriptor);
    }
    true
}

/// A dynamics checkpoint (safetensors + metadata) → `PropNet`, then one push
/// of four keypoints through it.
pub fn checkpoint(data: &[u8]) -> bool {
    use d3fields_mppi::BatchDynamics;
    let Ok(mut net) = d3fields_mppi::checkpoint::from_safetensors(data) else { return false };
    net.set_threads(1);
    let Ok(dynamics) = d3fields_mppi::PushDynamics::new(net, vec![0, 0, 1, 1], d3fields_mppi::RolloutParams::default())
    else {
        return true;
    };
    let mut ws = dynamics.workspace(1);
    let mut keypoints = [0.0, 0.0, 0.02, 0.02, 0.0, 0.02, 0.1, 0.0, 0.02, 0.1, 0.02, 0.02];
    let push = d3fields_mppi::PushAction { start: [-0.1, 0.0], end: [0.05, 0.0] };
    let _ = dynamics.apply(&mut ws, &mut keypoints, &push);
    true
}

/// A PCA basis file → `pca::Pca::read`, then colours of a few features.
pub fn pca_basis(data: &[u8]) -> bool {
    let Ok(pca) = d3fields_core::pca::Pca::read(data) else { return false };
    let c = pca.channels();
    if c <= 4096 {
        let features = vec![0.25f32; 2 * c];
        let _ = pca.colors(&features, Some(&[0, 1]));
    }
    true
}

/// A ROS 2 bag (rosbag2 MCAP) → `ros2::Bag`, then its first frames as views
/// (world frame `base_link` as `BagWriter::write_example` writes, and
/// `world`), bad messages skipped.
pub fn ros2_bag(data: &[u8]) -> bool {
    use d3fields_core::ros2::{Bag, SyncParams, TopicLayout};
    let Ok(bag) = Bag::from_bytes(data, "fuzz.mcap", &TopicLayout::default()) else { return false };
    let _ = (bag.cameras(), bag.num_frames(), bag.time_span_ns(), bag.topic_counts());
    for world in ["base_link", "world"] {
        for skip_bad in [false, true] {
            let params =
                SyncParams { world_frame: world.into(), skip_bad, resample_depth: true, ..SyncParams::default() };
            for frame in bag.frames(&params, &color_descriptor, None).take(2) {
                let _ = frame;
            }
        }
    }
    true
}

/// Bytes read in order as small numbers; past the end everything is 0.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn u8(&mut self) -> u8 {
        let (&b, rest) = self.0.split_first().unwrap_or((&0, &[]));
        self.0 = rest;
        b
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }
    /// An f32 that is mostly `lo..hi` (one byte) and sometimes raw bits
    /// (NaN, inf, huge, denormal).
    fn value(&mut self, lo: f32, hi: f32) -> f32 {
        match self.u8() {
            255 => self.f32(),
            b => lo + (hi - lo) * f32::from(b) / 254.0,
        }
    }
}

/// Arbitrary small cameras, depth, descriptor maps and masks built from the
/// bytes → `Field::new`, then `geometry` and `query` at points from the bytes.
pub fn field(data: &[u8]) -> bool {
    let mut b = Bytes(data);
    let num_views = 1 + usize::from(b.u8() % 4);
    let channels = 1 + usize::from(b.u8() % 8);
    let mut views = Vec::new();
    for _ in 0..num_views {
        let (w, h) = (1 + usize::from(b.u8() % 16), 1 + usize::from(b.u8() % 16));
        let f = b.value(0.5, 40.0);
        let k = Intrinsics::new(
            f64::from(f),
            f64::from(b.value(0.5, 40.0)),
            f64::from(b.value(-2.0, 18.0)),
            f64::from(b.value(-2.0, 18.0)),
            w,
            h,
        );
        let eye = nalgebra::Point3::new(
            f64::from(b.value(-1.0, 1.0)),
            f64::from(b.value(-1.0, 1.0)),
            f64::from(b.value(0.1, 2.0)),
        );
        let target = nalgebra::Point3::new(f64::from(b.value(-0.2, 0.2)), f64::from(b.value(-0.2, 0.2)), 0.0);
        // y up-ish: never along the (mostly downward) view direction unless the bytes ask.
        let up = nalgebra::Vector3::new(f64::from(b.value(-1.0, 1.0)), 1.0, f64::from(b.value(-1.0, 1.0)));
        let Ok(camera) = k.and_then(|k| Camera::look_at(k, eye, target, up)) else { return false };
        let depth: Vec<f32> = (0..w * h).map(|_| b.value(0.0, 3.0)).collect();
        let (rows, cols) = (1 + usize::from(b.u8() % 4), 1 + usize::from(b.u8() % 4));
        let desc: Vec<f32> = (0..rows * cols * channels).map(|_| b.value(-1.0, 1.0)).collect();
        let Ok(map) = DescriptorMap::new(rows, cols, channels, desc) else { return false };
        let masks = match b.u8() % 3 {
            0 => InstanceMasks::labels(vec![0; w * h], 1),
            1 => {
                let m = 1 + usize::from(b.u8() % 8);
                InstanceMasks::labels((0..w * h).map(|_| u16::from(b.u8()) % m as u16).collect(), m)
            }
            _ => {
                let m = 1 + usize::from(b.u8() % 4);
                let (r, c) = (1 + usize::from(b.u8() % 4), 1 + usize::from(b.u8() % 4));
                InstanceMasks::probabilities(r, c, m, (0..r * c * m).map(|_| b.value(0.0, 1.0)).collect())
            }
        };
        let Ok(masks) = masks else { return false };
        let Ok(view) = View::new(camera, depth, map, masks) else { return false };
        views.push(view);
    }
    let params = FieldParams {
        mu: f64::from(b.value(0.001, 0.2)),
        delta: f64::from(b.value(0.0, 1e-3)),
        depth_interp: if b.u8() % 2 == 0 {
            d3fields_core::DepthInterp::Nearest
        } else {
            d3fields_core::DepthInterp::Bilinear
        },
        min_depth_m: f64::from(b.value(0.0, 0.5)),
        max_depth_m: if b.u8() % 2 == 0 { f64::INFINITY } else { f64::from(b.value(0.5, 5.0)) },
        noise_truncation: if b.u8() % 2 == 0 {
            None
        } else {
            Some(d3fields_core::NoiseTruncation {
                k: f64::from(b.value(0.0, 5.0)),
                sigma_0_m: f64::from(b.value(0.0, 0.01)),
                sigma_per_m2: f64::from(b.value(0.0, 0.05)),
            })
        },
    };
    let Ok(field) = Field::new(views, params) else { return false };
    let n = usize::from(b.u16() % 64);
    let points: Vec<[f32; 3]> = (0..n).map(|_| [b.value(-1.0, 1.0), b.value(-1.0, 1.0), b.value(-0.5, 1.5)]).collect();
    let _ = field.geometry(&points);
    let _ = field.query(&points, None, QueryOutputs::default());
    true
}

/// A push data set (safetensors) → `PushSequences::from_bytes`, then its windows.
pub fn push_sequences(data: &[u8]) -> bool {
    let Ok(set) = d3fields_mppi::PushSequences::from_bytes(data) else { return false };
    let all: Vec<usize> = (0..set.sequences().len()).collect();
    let _ = set.windows(&all, 2);
    let _ = set.split(0.5, 0);
    true
}
