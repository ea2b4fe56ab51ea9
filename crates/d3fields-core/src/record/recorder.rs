//! [`Recorder`]: an MCAP file written through the Foxglove SDK, with its own
//! logging context (so concurrent recorders never see each other's
//! messages). Topics and frames are listed in [`crate::record`].

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use foxglove::schemas::{
    ArrowPrimitive, CameraCalibration, Color, FrameTransform, FrameTransforms, JointState, JointStates,
    PackedElementField, Point3, PointCloud, Pose, Quaternion, RawImage, SceneEntity, SceneUpdate, SpherePrimitive,
    Timestamp, TriangleListPrimitive, Vector3,
};
use foxglove::{Channel, Context, McapWriterHandle};
use nalgebra::{Matrix3, Matrix4, Rotation3, UnitQuaternion};

use super::{WORLD_FRAME, camera_frame};
use crate::error::{Error, Result};
use crate::view::View;

/// A robot link frame: the pose of `child` in `parent`.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkFrame {
    /// Parent frame id (e.g. `world` or `base_link`).
    pub parent: String,
    /// Child frame id (e.g. `panda_link3`).
    pub child: String,
    /// `parent_T_child`, a rigid 4×4 transform.
    pub parent_from_child: Matrix4<f64>,
}

/// A planned push: the end effector moves from `start` to `end` (world
/// frame, metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PushMark {
    /// Start point, world frame, metres.
    pub start_in_world: [f64; 3],
    /// End point, world frame, metres.
    pub end_in_world: [f64; 3],
}

struct CameraChannels {
    color: Channel<RawImage>,
    depth: Channel<RawImage>,
    calibration: Channel<CameraCalibration>,
}

/// Writes an MCAP recording with Foxglove schemas.
pub struct Recorder {
    context: Arc<Context>,
    writer: Option<McapWriterHandle<BufWriter<File>>>,
    path: PathBuf,
    cameras: Vec<CameraChannels>,
    tf: Channel<FrameTransforms>,
    points: Channel<PointCloud>,
    mesh: Channel<SceneUpdate>,
    joints: Channel<JointStates>,
    keypoints: Channel<SceneUpdate>,
    pushes: Channel<SceneUpdate>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder").field("path", &self.path).field("cameras", &self.cameras.len()).finish()
    }
}

fn timestamp(t_ns: u64) -> Option<Timestamp> {
    let sec = u32::try_from(t_ns / 1_000_000_000).ok()?;
    Timestamp::new_checked(sec, (t_ns % 1_000_000_000) as u32)
}

fn check_time(t_ns: u64) -> Result<Option<Timestamp>> {
    match timestamp(t_ns) {
        Some(t) => Ok(Some(t)),
        None => Err(Error::InvalidValue {
            location: String::new(),
            argument: "t_ns",
            reason: format!("{t_ns} ns is beyond the u32 seconds of a Foxglove timestamp"),
        }),
    }
}

/// The pose of a rigid 4×4 transform.
fn pose(m: &Matrix4<f64>) -> Pose {
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r));
    Pose {
        position: Some(Vector3 { x: m[(0, 3)], y: m[(1, 3)], z: m[(2, 3)] }),
        orientation: Some(Quaternion { x: q.i, y: q.j, z: q.k, w: q.w }),
    }
}

fn transform(parent: &str, child: &str, parent_from_child: &Matrix4<f64>, t: Option<Timestamp>) -> FrameTransform {
    let p = pose(parent_from_child);
    FrameTransform {
        timestamp: t,
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: p.position,
        rotation: p.orientation,
    }
}

fn rgba(c: [u8; 3]) -> Color {
    Color { r: c[0] as f64 / 255.0, g: c[1] as f64 / 255.0, b: c[2] as f64 / 255.0, a: 1.0 }
}

/// An error naming `argument` and the first of `values` (flattened rows)
/// that is NaN or infinite: a viewer cannot place such a point, and a file
/// that holds one is not worth writing.
fn check_finite(argument: &'static str, values: impl IntoIterator<Item = f64>) -> Result<()> {
    match values.into_iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((k, v)) => Err(Error::InvalidValue {
            location: String::new(),
            argument,
            reason: format!("element {k} is {v}, not finite"),
        }),
        None => Ok(()),
    }
}

fn flat3(points: &[[f32; 3]]) -> impl Iterator<Item = f64> + '_ {
    points.iter().flatten().map(|&v| f64::from(v))
}

impl Recorder {
    /// Creates (or truncates) the MCAP file at `path`.
    ///
    /// ```
    /// use d3fields_core::record::Recorder;
    /// let path = std::env::temp_dir().join("d3fields_doctest_recorder.mcap");
    /// let mut rec = Recorder::create(&path).unwrap();
    /// rec.log_keypoints(1_000, &[[0.0, 0.0, 0.1]], 0.01, [255, 0, 0]).unwrap();
    /// rec.finish().unwrap();
    /// assert!(std::fs::metadata(&path).unwrap().len() > 0);
    /// ```
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|e| Error::io(path.display(), e))?;
        let context = Context::new();
        let writer = context.mcap_writer().create(BufWriter::new(file)).map_err(|e| Error::io(path.display(), e))?;
        let tf = context.channel_builder("/tf").build();
        let points = context.channel_builder("/field/points").build();
        let mesh = context.channel_builder("/field/mesh").build();
        let joints = context.channel_builder("/robot/joint_states").build();
        let keypoints = context.channel_builder("/keypoints").build();
        let pushes = context.channel_builder("/plan/pushes").build();
        Ok(Self {
            context,
            writer: Some(writer),
            path,
            cameras: Vec::new(),
            tf,
            points,
            mesh,
            joints,
            keypoints,
            pushes,
        })
    }

    fn camera(&mut self, i: usize) -> &CameraChannels {
        while self.cameras.len() <= i {
            let k = self.cameras.len();
            let ctx = &self.context;
            self.cameras.push(CameraChannels {
                color: ctx.channel_builder(format!("/camera_{k}/color/image")).build(),
                depth: ctx.channel_builder(format!("/camera_{k}/depth/image")).build(),
                calibration: ctx.channel_builder(format!("/camera_{k}/calibration")).build(),
            });
        }
        &self.cameras[i]
    }

    /// Logs every view at `t_ns`: colour and depth images, the calibration,
    /// and the `world → camera_<i>_optical` transforms. Every view must have
    /// colour: a frame of [`super::Replay`] is colour and depth, so a
    /// colourless view would be written but never read back (an error here,
    /// before anything of this call is logged).
    pub fn log_views(&mut self, t_ns: u64, views: &[View]) -> Result<()> {
        let t = check_time(t_ns)?;
        if let Some(i) = views.iter().position(|v| v.color().is_none()) {
            return Err(Error::InvalidValue {
                location: format!("view {i}: "),
                argument: "views",
                reason: "has no colour; a recording's frames are colour and depth (Replay reads only those), \
                         so give the view colour (with_color)"
                    .into(),
            });
        }
        let mut tfs = Vec::with_capacity(views.len());
        for (i, view) in views.iter().enumerate() {
            let k = *view.camera().intrinsics();
            let frame = camera_frame(i);
            let (w, h) = (k.width as u32, k.height as u32);
            let ch = self.camera(i);
            if let Some(rgb) = view.color() {
                let data: Vec<u8> = rgb.iter().map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8).collect();
                ch.color.log_with_time(
                    &RawImage {
                        timestamp: t,
                        frame_id: frame.clone(),
                        width: w,
                        height: h,
                        encoding: "rgb8".into(),
                        step: 3 * w,
                        data: data.into(),
                    },
                    t_ns,
                );
            }
            let depth: Vec<u8> = view
                .depth_m()
                .iter()
                .flat_map(|&d| (if d.is_finite() && d > 0.0 { d } else { 0.0 }).to_le_bytes())
                .collect();
            ch.depth.log_with_time(
                &RawImage {
                    timestamp: t,
                    frame_id: frame.clone(),
                    width: w,
                    height: h,
                    encoding: "32FC1".into(),
                    step: 4 * w,
                    data: depth.into(),
                },
                t_ns,
            );
            let kmat = vec![k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0];
            let pmat = vec![k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0];
            let calib = CameraCalibration {
                timestamp: t,
                frame_id: frame.clone(),
                width: w,
                height: h,
                distortion_model: "plumb_bob".into(),
                d: vec![0.0; 5],
                k: kmat,
                r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                p: pmat,
            };
            ch.calibration.log_with_time(&calib, t_ns);
            tfs.push(transform(WORLD_FRAME, &frame, &view.camera().camera_to_world(), t));
        }
        self.tf.log_with_time(&FrameTransforms { transforms: tfs }, t_ns);
        Ok(())
    }

    /// Logs field samples as a point cloud in `world` with 8-bit colours
    /// (e.g. PCA colours).
    pub fn log_point_cloud(&mut self, t_ns: u64, points_in_world: &[[f32; 3]], colors: &[[u8; 3]]) -> Result<()> {
        let t = check_time(t_ns)?;
        check_finite("points_in_world", flat3(points_in_world))?;
        if colors.len() != points_in_world.len() {
            return Err(Error::Shape {
                location: String::new(),
                argument: "colors",
                expected: format!("[{}, 3]", points_in_world.len()),
                actual: format!("[{}, 3]", colors.len()),
            });
        }
        let field = |name: &str, offset: u32, ty: foxglove::schemas::packed_element_field::NumericType| {
            PackedElementField { name: name.into(), offset, r#type: ty as i32 }
        };
        use foxglove::schemas::packed_element_field::NumericType as N;
        let fields = vec![
            field("x", 0, N::Float32),
            field("y", 4, N::Float32),
            field("z", 8, N::Float32),
            field("red", 12, N::Uint8),
            field("green", 13, N::Uint8),
            field("blue", 14, N::Uint8),
            field("alpha", 15, N::Uint8),
        ];
        let mut data = Vec::with_capacity(points_in_world.len() * 16);
        for (p, c) in points_in_world.iter().zip(colors) {
            for v in p {
                data.extend_from_slice(&v.to_le_bytes());
            }
            data.extend_from_slice(&[c[0], c[1], c[2], 255]);
        }
        let msg = PointCloud {
            timestamp: t,
            frame_id: WORLD_FRAME.into(),
            pose: Some(pose(&Matrix4::identity())),
            point_stride: 16,
            fields,
            data: data.into(),
        };
        self.points.log_with_time(&msg, t_ns);
        Ok(())
    }

    /// Logs a mesh (vertex-coloured triangle list) as entity `id` of a scene
    /// update in `world`; a later mesh with the same id replaces it.
    pub fn log_mesh(
        &mut self,
        t_ns: u64,
        id: &str,
        positions_in_world: &[[f32; 3]],
        triangles: &[[u32; 3]],
        colors: &[[u8; 3]],
    ) -> Result<()> {
        let t = check_time(t_ns)?;
        check_finite("positions_in_world", flat3(positions_in_world))?;
        let n = positions_in_world.len();
        crate::error::check_colors(colors, n)?;
        if triangles.iter().any(|tri| tri.iter().any(|&i| i as usize >= n)) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "triangles",
                reason: format!("an index is past {n} vertices"),
            });
        }
        let list = TriangleListPrimitive {
            pose: Some(pose(&Matrix4::identity())),
            points: positions_in_world
                .iter()
                .map(|p| Point3 { x: p[0] as f64, y: p[1] as f64, z: p[2] as f64 })
                .collect(),
            color: None,
            colors: colors.iter().map(|&c| rgba(c)).collect(),
            indices: triangles.iter().flatten().copied().collect(),
        };
        let entity = SceneEntity {
            timestamp: t,
            frame_id: WORLD_FRAME.into(),
            id: id.into(),
            triangles: vec![list],
            ..Default::default()
        };
        self.mesh.log_with_time(&SceneUpdate { deletions: vec![], entities: vec![entity] }, t_ns);
        Ok(())
    }

    /// Logs robot link frames on `/tf`.
    pub fn log_link_frames(&mut self, t_ns: u64, links: &[LinkFrame]) -> Result<()> {
        let t = check_time(t_ns)?;
        for (i, l) in links.iter().enumerate() {
            crate::camera::validate_rigid(&l.parent_from_child, "parent_from_child").map_err(|e| match e {
                Error::InvalidPose { reason, .. } => Error::InvalidPose {
                    argument: "links",
                    reason: format!("link {i} ({} → {}) parent_from_child: {reason}", l.parent, l.child),
                },
                e => e,
            })?;
        }
        let transforms = links.iter().map(|l| transform(&l.parent, &l.child, &l.parent_from_child, t)).collect();
        self.tf.log_with_time(&FrameTransforms { transforms }, t_ns);
        Ok(())
    }

    /// Logs joint positions (radians or metres) by name.
    pub fn log_joint_states(&mut self, t_ns: u64, names: &[&str], positions: &[f64]) -> Result<()> {
        let t = check_time(t_ns)?;
        if names.len() != positions.len() {
            return Err(Error::Shape {
                location: String::new(),
                argument: "positions",
                expected: format!("{} values", names.len()),
                actual: format!("{} values", positions.len()),
            });
        }
        check_finite("positions", positions.iter().copied())?;
        let joints = names
            .iter()
            .zip(positions)
            .map(|(n, &p)| JointState { name: (*n).into(), position: Some(p), ..Default::default() })
            .collect();
        self.joints.log_with_time(&JointStates { timestamp: t, joints }, t_ns);
        Ok(())
    }

    /// Logs keypoints as spheres of `radius_m` in `world` (entity `keypoints`).
    pub fn log_keypoints(
        &mut self,
        t_ns: u64,
        points_in_world: &[[f32; 3]],
        radius_m: f64,
        color: [u8; 3],
    ) -> Result<()> {
        let t = check_time(t_ns)?;
        check_finite("points_in_world", flat3(points_in_world))?;
        if !(radius_m.is_finite() && radius_m > 0.0) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "radius_m",
                reason: format!("{radius_m} is not a positive finite radius"),
            });
        }
        let d = 2.0 * radius_m;
        let spheres = points_in_world
            .iter()
            .map(|p| {
                let mut m = Matrix4::identity();
                m[(0, 3)] = p[0] as f64;
                m[(1, 3)] = p[1] as f64;
                m[(2, 3)] = p[2] as f64;
                SpherePrimitive {
                    pose: Some(pose(&m)),
                    size: Some(Vector3 { x: d, y: d, z: d }),
                    color: Some(rgba(color)),
                }
            })
            .collect();
        let entity = SceneEntity {
            timestamp: t,
            frame_id: WORLD_FRAME.into(),
            id: "keypoints".into(),
            spheres,
            ..Default::default()
        };
        self.keypoints.log_with_time(&SceneUpdate { deletions: vec![], entities: vec![entity] }, t_ns);
        Ok(())
    }

    /// Logs planned pushes as arrows in `world` (entity `pushes`).
    pub fn log_pushes(&mut self, t_ns: u64, pushes: &[PushMark]) -> Result<()> {
        let t = check_time(t_ns)?;
        check_finite("pushes", pushes.iter().flat_map(|p| p.start_in_world.into_iter().chain(p.end_in_world)))?;
        let arrows = pushes
            .iter()
            .filter_map(|p| {
                let (s, e) = (nalgebra::Vector3::from(p.start_in_world), nalgebra::Vector3::from(p.end_in_world));
                let dir = e - s;
                let len = dir.norm();
                // Arrows point along their pose's +x axis.
                let q = UnitQuaternion::rotation_between(&nalgebra::Vector3::x(), &dir).unwrap_or_else(|| {
                    UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), std::f64::consts::PI)
                });
                (len > 0.0).then(|| ArrowPrimitive {
                    pose: Some(Pose {
                        position: Some(Vector3 { x: s.x, y: s.y, z: s.z }),
                        orientation: Some(Quaternion { x: q.i, y: q.j, z: q.k, w: q.w }),
                    }),
                    shaft_length: 0.8 * len,
                    shaft_diameter: 0.01,
                    head_length: 0.2 * len,
                    head_diameter: 0.02,
                    color: Some(rgba([255, 128, 0])),
                })
            })
            .collect();
        let entity = SceneEntity {
            timestamp: t,
            frame_id: WORLD_FRAME.into(),
            id: "pushes".into(),
            arrows,
            ..Default::default()
        };
        self.pushes.log_with_time(&SceneUpdate { deletions: vec![], entities: vec![entity] }, t_ns);
        Ok(())
    }

    /// Finishes the file (summary, index); dropping a recorder also finishes
    /// it, but silently.
    pub fn finish(mut self) -> Result<()> {
        if let Some(w) = self.writer.take() {
            w.close().map_err(|e| Error::io(self.path.display(), e))?;
        }
        Ok(())
    }
}
