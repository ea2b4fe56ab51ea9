//! [`Bag`]: a rosbag2 MCAP recording of RGB-D cameras, read into views.
//!
//! Opening reads the file once: it keeps the messages of the cameras'
//! topics (see [`super::topics`]), decodes every image's header for its
//! stamp, the cameras' `CameraInfo` (the first valid one per topic) and all
//! transforms into a [`TfBuffer`]. [`Bag::frames`] then decodes one
//! synchronised frame ([`super::sync`]) at a time: for camera `i`, the
//! colour and depth pixels ([`super::image`]), undistorted if its lens
//! needs it ([`super::calibration`]), and the extrinsics
//! `camera_T_world = (world_T_camera)⁻¹` with `world_T_camera` looked up in
//! the tf tree at the colour image's `header.stamp`, in its
//! `header.frame_id` (the optical frame: z forward, x right, y down).
//!
//! The file is read into memory once. When no chunk is compressed
//! (rosbag2's default) messages stay where they are in it ([`super::scan`]);
//! otherwise the `mcap` crate's reader decompresses them and the messages of
//! the cameras' and tf topics are kept. Either way about the recording's
//! size is held while the bag is open.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use rayon::prelude::*;

use crate::camera::{Camera, Intrinsics};
use crate::descriptor_provider::{ColorImage, DescriptorProvider, LabelProvider};
use crate::error::{Error, Result};
use crate::view::{InstanceMasks, View};

use super::calibration::Calibration;
use super::cdr::decode;
use super::image::{Pixels, color_rgb, compressed_rgb, depth_m};
use super::messages::{self, CameraInfo, CompressedImage, Image, TfMessage};
use super::sync::{SyncParams, SyncedFrame, synchronise};
use super::tf::TfBuffer;
use super::topics::{CameraTopics, TopicLayout};

/// The largest record (a message, or a chunk's records) read from a file
/// smaller than this (128 MiB); larger files allow their own size.
pub const MAX_RECORD_BYTES: usize = 1 << 27;

/// Where a kept message's CDR bytes are.
#[derive(Debug, Clone)]
enum Payload {
    /// Decompressed out of a chunk.
    Owned(Vec<u8>),
    /// A range of the bag's file bytes.
    InFile(std::ops::Range<usize>),
}

/// One kept message: its index in its topic and its bytes.
#[derive(Debug, Clone)]
struct Raw {
    index: usize,
    data: Payload,
}

/// A topic's kept messages with its schema.
#[derive(Debug, Clone, Default)]
struct Topic {
    schema: String,
    encoding: String,
    messages: Vec<Raw>,
}

/// An image message ready to decode: where it is and its header.
#[derive(Debug, Clone)]
struct Stamped {
    /// Position in its topic's kept messages.
    at: usize,
    /// Index in its topic.
    index: usize,
    stamp_ns: i64,
}

/// A camera's streams, each sorted by stamp.
#[derive(Debug, Clone)]
struct CameraStreams {
    topics: CameraTopics,
    color: Vec<Stamped>,
    depth: Vec<Stamped>,
    /// The calibration, or the error of its CameraInfo.
    calibration: std::result::Result<Calibration, Error>,
}

/// What [`Bag::open`] found about one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSummary {
    /// Its topics.
    pub topics: CameraTopics,
    /// Colour and depth messages read.
    pub color_messages: usize,
    /// See `color_messages`.
    pub depth_messages: usize,
    /// Its intrinsics, when its `CameraInfo` is usable.
    pub intrinsics: Option<Intrinsics>,
    /// Whether its lens has distortion (undistorted when decoding).
    pub distorted: bool,
}

/// A recording opened for reading frames.
#[derive(Clone)]
pub struct Bag {
    path: String,
    /// The file, when messages point into it.
    file: Vec<u8>,
    topics: HashMap<String, Topic>,
    cameras: Vec<CameraStreams>,
    tf: TfBuffer,
    /// Messages that could not be read while opening.
    bad: Vec<Error>,
}

impl std::fmt::Debug for Bag {
    // Not derived: the file bytes and messages would be printed in full.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bag")
            .field("path", &self.path)
            .field("cameras", &self.cameras.iter().map(|c| &c.topics.name).collect::<Vec<_>>())
            .field("file_bytes", &self.file.len())
            .field("bad_messages", &self.bad.len())
            .finish_non_exhaustive()
    }
}

/// The views of one frame before descriptors and masks: per camera its
/// camera, depth (metres) and colour (RGB in \[0, 1\]).
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedView {
    /// Intrinsics and world→camera extrinsics.
    pub camera: Camera,
    /// `H × W` metres, 0 = no reading.
    pub depth_m: Vec<f32>,
    /// `H × W × 3` in \[0, 1\].
    pub rgb: Vec<f32>,
}

impl Bag {
    /// Opens the recording at `path` with the default [`TopicLayout`].
    ///
    /// ```no_run
    /// use d3fields_core::ros2::Bag;
    /// let bag = Bag::open("rig.mcap").unwrap();
    /// println!("{} cameras, {} frames", bag.cameras().len(), bag.num_frames());
    /// ```
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        Self::open_with(path, &TopicLayout::default())
    }

    /// Opens the recording at `path`, finding cameras by `layout`. Errors:
    /// the file cannot be read, is not MCAP or is truncated or corrupt, or
    /// holds no camera.
    pub fn open_with(path: impl AsRef<Path>, layout: &TopicLayout) -> Result<Self> {
        let path = path.as_ref();
        let file = std::fs::read(path).map_err(|e| Error::io(path.display(), e))?;
        Self::from_vec(file, &path.display().to_string(), layout)
    }

    /// [`Bag::open_with`] on an MCAP held in memory; `source` names it in
    /// errors.
    ///
    /// ```
    /// use d3fields_core::ros2::{Bag, TopicLayout};
    /// let err = Bag::from_bytes(b"not an mcap", "x.mcap", &TopicLayout::default()).unwrap_err();
    /// assert!(err.to_string().starts_with("x.mcap: "));
    /// ```
    pub fn from_bytes(bytes: &[u8], source: &str, layout: &TopicLayout) -> Result<Self> {
        Self::from_vec(bytes.to_vec(), source, layout)
    }

    /// [`Bag::from_bytes`] owning the bytes: messages in place when no chunk
    /// is compressed, else through the `mcap` crate's reader.
    fn from_vec(file: Vec<u8>, source: &str, layout: &TopicLayout) -> Result<Self> {
        // The `mcap` crate trusts the file's lengths; refuse those that do not fit first.
        crate::mcap_check::check(&file)
            .map_err(|e| Error::format(source, format!("corrupt or truncated MCAP: {e}")))?;
        let Some(scan) = super::scan::scan(&file) else {
            return Self::read(std::io::Cursor::new(&file), file.len(), source, layout);
        };
        let mut topics: HashMap<String, Topic> = HashMap::new();
        let mut counts: HashMap<u16, usize> = HashMap::new();
        for (channel, range) in scan.messages {
            let Some(info) = scan.channels.get(&channel) else { continue };
            let n = counts.entry(channel).or_default();
            let index = *n;
            *n += 1;
            if !layout.is_relevant(&info.topic) {
                continue;
            }
            let entry = topics.entry(info.topic.clone()).or_insert_with(|| Topic {
                schema: info.schema.clone(),
                encoding: info.encoding.clone(),
                messages: Vec::new(),
            });
            entry.messages.push(Raw { index, data: Payload::InFile(range) });
        }
        Self::index(file, topics, source, layout)
    }

    /// Reads an MCAP stream of `len` bytes with the `mcap` crate.
    fn read(input: impl std::io::Read, len: usize, source: &str, layout: &TopicLayout) -> Result<Self> {
        let mut topics: HashMap<String, Topic> = HashMap::new();
        let mut counts: HashMap<String, usize> = HashMap::new();
        // A record length is checked against this before anything is
        // allocated for it (the reader's default has no limit, and a length
        // near 2^64 overflows inside it).
        let limit = len.max(MAX_RECORD_BYTES);
        let options = mcap::sans_io::LinearReaderOptions::default().with_record_length_limit(limit);
        let stream = mcap::io::MessageReader::new_with_options(input, options);
        for msg in stream {
            let msg = msg.map_err(|e| Error::format(source, format!("corrupt or truncated MCAP: {e}")))?;
            let topic = msg.channel.topic.as_str();
            let n = counts.entry(topic.to_string()).or_default();
            let index = *n;
            *n += 1;
            if !layout.is_relevant(topic) {
                continue;
            }
            let entry = topics.entry(topic.to_string()).or_insert_with(|| Topic {
                schema: msg.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                encoding: msg.channel.message_encoding.clone(),
                messages: Vec::new(),
            });
            entry.messages.push(Raw { index, data: Payload::Owned(msg.data.into_owned()) });
        }
        Self::index(Vec::new(), topics, source, layout)
    }

    /// Decodes tf, stamps and calibrations of the kept messages.
    fn index(file: Vec<u8>, topics: HashMap<String, Topic>, source: &str, layout: &TopicLayout) -> Result<Self> {
        let mut bag =
            Self { path: source.into(), file, topics, cameras: Vec::new(), tf: TfBuffer::new(), bad: Vec::new() };
        bag.read_tf(&layout.tf, false);
        bag.read_tf(&layout.tf_static, true);
        let found = layout.discover(bag.topics.keys().map(String::as_str));
        if found.is_empty() {
            return Err(Error::format(
                source,
                format!(
                    "no camera found: none of the topics has a colour ({}), depth ({}) and `*{}` topic",
                    layout.color_suffixes.join(", "),
                    layout.depth_suffixes.join(", "),
                    layout.info_suffix
                ),
            ));
        }
        for topics in found {
            let color = bag.stamps(&topics.color, true);
            let depth = bag.stamps(&topics.depth, false);
            let calibration = bag.calibration(&topics.info);
            bag.cameras.push(CameraStreams { topics, color, depth, calibration });
        }
        Ok(bag)
    }

    /// A kept message's bytes.
    fn bytes<'a>(&'a self, raw: &'a Raw) -> &'a [u8] {
        match &raw.data {
            Payload::Owned(v) => v,
            Payload::InFile(r) => self.file.get(r.clone()).unwrap_or(&[]),
        }
    }

    fn message_error(&self, topic: &str, index: usize, reason: impl Into<String>) -> Error {
        Error::Message { path: self.path.clone(), topic: topic.into(), index, reason: reason.into() }
    }

    /// Whether `topic` has schema `expected` with CDR messages, as an error reason.
    fn check_schema(&self, topic: &Topic, expected: &[&str]) -> std::result::Result<(), String> {
        if topic.encoding != "cdr" || !expected.contains(&topic.schema.as_str()) {
            return Err(format!(
                "schema `{}` with message encoding `{}`, expected {} with `cdr`",
                topic.schema,
                topic.encoding,
                expected.join(" or ")
            ));
        }
        Ok(())
    }

    fn read_tf(&mut self, name: &str, is_static: bool) {
        let Some(topic) = self.topics.get(name) else { return };
        let mut bad = Vec::new();
        let mut tf = std::mem::take(&mut self.tf);
        for raw in &topic.messages {
            let result = self.check_schema(topic, &[messages::TF_MESSAGE]).and_then(|()| {
                let msg: TfMessage = decode(self.bytes(raw))?;
                msg.transforms.iter().try_for_each(|t| tf.insert(t, is_static))
            });
            if let Err(reason) = result {
                bad.push(self.message_error(name, raw.index, reason));
            }
        }
        self.tf = tf;
        self.bad.extend(bad);
    }

    /// The decodable images of `name`, sorted by stamp (bad ones recorded).
    fn stamps(&mut self, name: &str, color: bool) -> Vec<Stamped> {
        let Some(topic) = self.topics.get(name) else { return Vec::new() };
        let expected: &[&str] = if color { &[messages::IMAGE, messages::COMPRESSED_IMAGE] } else { &[messages::IMAGE] };
        let mut out = Vec::with_capacity(topic.messages.len());
        let mut bad = Vec::new();
        for (at, raw) in topic.messages.iter().enumerate() {
            let header = self.check_schema(topic, expected).and_then(|()| {
                if topic.schema == messages::IMAGE {
                    decode::<Image<'_>>(self.bytes(raw)).map(|m| m.header)
                } else {
                    decode::<CompressedImage<'_>>(self.bytes(raw)).map(|m| m.header)
                }
            });
            match header {
                Ok(h) => out.push(Stamped { at, index: raw.index, stamp_ns: h.stamp.to_ns() }),
                Err(reason) => bad.push(self.message_error(name, raw.index, reason)),
            }
        }
        out.sort_by_key(|s| (s.stamp_ns, s.index));
        self.bad.extend(bad);
        out
    }

    /// The calibration of the first usable `CameraInfo` of `name`.
    fn calibration(&mut self, name: &str) -> std::result::Result<Calibration, Error> {
        let Some(topic) = self.topics.get(name) else {
            return Err(self.message_error(name, 0, "no CameraInfo message"));
        };
        let mut first_error = None;
        for raw in &topic.messages {
            let result = self.check_schema(topic, &[messages::CAMERA_INFO]).and_then(|()| {
                let info: CameraInfo = decode(self.bytes(raw))?;
                Calibration::from_camera_info(&info)
            });
            match result {
                Ok(c) => return Ok(c),
                Err(reason) => {
                    first_error.get_or_insert_with(|| self.message_error(name, raw.index, reason));
                }
            }
        }
        Err(first_error.unwrap_or_else(|| self.message_error(name, 0, "no CameraInfo message")))
    }

    /// The file (or stream name).
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The cameras found, sorted by name (camera `i` is view `i` of a frame).
    pub fn cameras(&self) -> Vec<CameraSummary> {
        self.cameras
            .iter()
            .map(|c| CameraSummary {
                topics: c.topics.clone(),
                color_messages: c.color.len(),
                depth_messages: c.depth.len(),
                intrinsics: c.calibration.as_ref().ok().map(|k| k.intrinsics),
                distorted: c.calibration.as_ref().is_ok_and(Calibration::is_distorted),
            })
            .collect()
    }

    /// The synchronised frames with `tolerance_ns` (see [`super::sync`]).
    pub fn synced_frames(&self, tolerance_ns: i64) -> Vec<SyncedFrame> {
        let streams: Vec<(Vec<i64>, Vec<i64>)> = self
            .cameras
            .iter()
            .map(|c| (c.color.iter().map(|s| s.stamp_ns).collect(), c.depth.iter().map(|s| s.stamp_ns).collect()))
            .collect();
        synchronise(&streams, tolerance_ns)
    }

    /// The number of synchronised frames at the default 20 ms tolerance.
    pub fn num_frames(&self) -> usize {
        self.synced_frames(SyncParams::default().tolerance_ns).len()
    }

    /// The first and last image stamp of any camera, ns.
    pub fn time_span_ns(&self) -> Option<(i64, i64)> {
        let stamps = self.cameras.iter().flat_map(|c| c.color.iter().chain(&c.depth)).map(|s| s.stamp_ns);
        stamps.fold(None, |acc, t| match acc {
            None => Some((t, t)),
            Some((a, b)) => Some((a.min(t), b.max(t))),
        })
    }

    /// Messages of the cameras' and tf topics that could not be read while
    /// opening (each an [`Error::Message`]).
    pub fn bad_messages(&self) -> &[Error] {
        &self.bad
    }

    /// The transform tree.
    pub fn tf(&self) -> &TfBuffer {
        &self.tf
    }

    /// The pixels and cameras of `frame` (from [`Bag::synced_frames`]),
    /// decoded in parallel over cameras. Errors name the topic and message;
    /// of several, the one of the lowest camera index.
    pub fn decode_frame(&self, frame: &SyncedFrame, params: &SyncParams) -> Result<Vec<DecodedView>> {
        if frame.messages.len() != self.cameras.len() {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "frame",
                reason: format!("has {} cameras, the bag {}", frame.messages.len(), self.cameras.len()),
            });
        }
        // Every camera decodes in parallel; the error reported is the lowest
        // camera's, whichever thread finished first (rayon's own `collect`
        // into a `Result` keeps the first error to arrive).
        let decoded: Vec<Result<DecodedView>> = self
            .cameras
            .par_iter()
            .zip(&frame.messages)
            .map(|(cam, &(ci, di))| self.decode_camera(cam, ci, di, params))
            .collect();
        decoded.into_iter().collect()
    }

    fn decode_camera(&self, cam: &CameraStreams, ci: usize, di: usize, params: &SyncParams) -> Result<DecodedView> {
        let t = &cam.topics;
        let (Some(c), Some(d)) = (cam.color.get(ci), cam.depth.get(di)) else {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "frame",
                reason: format!("camera `{}` has no image ({ci}, {di})", t.name),
            });
        };
        let color_err = |r: String| self.message_error(&t.color, c.index, r);
        let depth_err = |r: String| self.message_error(&t.depth, d.index, r);
        let calib = cam.calibration.clone()?;
        let color_topic = self.topics.get(&t.color).ok_or_else(|| color_err("topic missing".into()))?;
        let color_raw = color_topic.messages.get(c.at).ok_or_else(|| color_err("message missing".into()))?;
        let (frame_id, color) = if color_topic.schema == messages::IMAGE {
            let img: Image<'_> = decode(self.bytes(color_raw)).map_err(color_err)?;
            (img.header.frame_id.clone(), color_rgb(&img).map_err(color_err)?)
        } else {
            let img: CompressedImage<'_> = decode(self.bytes(color_raw)).map_err(color_err)?;
            (img.header.frame_id.clone(), compressed_rgb(&img).map_err(color_err)?)
        };
        let depth_topic = self.topics.get(&t.depth).ok_or_else(|| depth_err("topic missing".into()))?;
        let depth_raw = depth_topic.messages.get(d.at).ok_or_else(|| depth_err("message missing".into()))?;
        let depth_img: Image<'_> = decode(self.bytes(depth_raw)).map_err(depth_err)?;
        // Depth in another optical frame (e.g. the RealSense driver's unaligned
        // `depth/image_rect_raw`) would be fused as if seen from the colour
        // camera: wrong geometry. Registration is not done here, so refuse it.
        let depth_frame = depth_img.header.frame_id.trim_start_matches('/');
        if !depth_frame.is_empty() && !frame_id.is_empty() && depth_frame != frame_id.trim_start_matches('/') {
            return Err(depth_err(format!(
                "depth is in frame `{depth_frame}` but colour `{}` is in `{frame_id}`: depth must be registered to \
                 the colour camera (record the driver's aligned depth, e.g. `aligned_depth_to_color/image_raw`)",
                t.color
            )));
        }
        let depth = depth_m(&depth_img).map_err(depth_err)?;
        let k = calib.intrinsics;
        if (color.width, color.height) != (k.width, k.height) {
            return Err(color_err(format!(
                "colour image is {}×{} but its camera_info `{}` is {}×{}",
                color.width, color.height, t.info, k.width, k.height
            )));
        }
        let depth = if (depth.width, depth.height) == (color.width, color.height) {
            depth
        } else if params.resample_depth {
            resample_nearest(&depth, color.width, color.height)
        } else {
            return Err(depth_err(format!(
                "depth image is {}×{} but colour image `{}` is {}×{} (set resample_depth to resample)",
                depth.width, depth.height, t.color, color.width, color.height
            )));
        };
        let (depth_m, rgb) = if calib.is_distorted() {
            if !params.undistort {
                return Err(self.message_error(
                    &t.info,
                    0,
                    format!("camera `{}` has lens distortion {:?} and undistort is off", t.name, calib.distortion),
                ));
            }
            (calib.undistort_depth(&depth.values), calib.undistort_rgb(&color.values))
        } else {
            (depth.values, color.values)
        };
        let world_t_cam = self.tf.lookup(&params.world_frame, &frame_id, c.stamp_ns).map_err(color_err)?;
        let camera = Camera::new(k, world_t_cam.inverse().to_homogeneous())
            .map_err(|e| color_err(format!("extrinsics from tf: {e}")))?;
        Ok(DecodedView { camera, depth_m, rgb })
    }

    /// The views of `frame`: [`Bag::decode_frame`], then descriptors from
    /// `descriptors` and masks from `labels` (camera index and colour →
    /// labels and instance count), or all background (one channel).
    pub fn frame_views(
        &self,
        frame: &SyncedFrame,
        params: &SyncParams,
        descriptors: &DescriptorProvider<'_>,
        labels: Option<&LabelProvider<'_>>,
    ) -> Result<Vec<View>> {
        let decoded = self.decode_frame(frame, params)?;
        decoded
            .into_iter()
            .enumerate()
            .map(|(i, d)| {
                let k = *d.camera.intrinsics();
                let image = ColorImage { width: k.width, height: k.height, rgb: &d.rgb };
                let map = descriptors(image)?;
                let masks = match labels {
                    Some(f) => {
                        let (l, m) = f(i, image)?;
                        InstanceMasks::labels(l, m)?
                    }
                    None => InstanceMasks::labels(vec![0; k.width * k.height], 1)?,
                };
                View::new(d.camera, d.depth_m, map, masks)?.with_color(d.rgb)
            })
            .collect()
    }

    /// The synchronised frames as views, in time order (see [`Frames`]).
    ///
    /// ```
    /// # use d3fields_core::ros2::{Bag, BagWriter, SyncParams};
    /// # use d3fields_core::descriptor_provider::color_descriptor;
    /// # let path = std::env::temp_dir().join("d3fields_doctest_ros2_frames.mcap");
    /// # BagWriter::write_example(&path).unwrap();
    /// let bag = Bag::open(&path).unwrap();
    /// let params = SyncParams { world_frame: "base_link".into(), ..SyncParams::default() };
    /// let mut frames = bag.frames(&params, &color_descriptor, None);
    /// let (stamp_ns, views) = frames.next().unwrap().unwrap();
    /// assert_eq!((stamp_ns, views.len()), (1_000_000_000, 1));
    /// ```
    pub fn frames<'a>(
        &'a self,
        params: &SyncParams,
        descriptors: &'a DescriptorProvider<'a>,
        labels: Option<&'a LabelProvider<'a>>,
    ) -> Frames<'a> {
        Frames { bag: self, cursor: FrameCursor::new(self, params), descriptors, labels }
    }
}

/// `H × W` depth resampled to `W' × H'`, nearest pixel centre:
/// `u = round((u' + ½) · W / W' − ½)`.
fn resample_nearest(depth: &Pixels, width: usize, height: usize) -> Pixels {
    let (w, h) = (depth.width, depth.height);
    let map = |i: usize, n_out: usize, n_in: usize| {
        (((i as f64 + 0.5) * n_in as f64 / n_out as f64 - 0.5).round().max(0.0) as usize).min(n_in - 1)
    };
    let cols: Vec<usize> = (0..width).map(|u| map(u, width, w)).collect();
    let mut values = Vec::with_capacity(width * height);
    for v in 0..height {
        let row = map(v, height, h) * w;
        values.extend(cols.iter().map(|&u| depth.values.get(row + u).copied().unwrap_or(0.0)));
    }
    Pixels { width, height, values }
}

/// Where a walk through a [`Bag`]'s frames stands, without borrowing the
/// bag (for callers that hold the bag elsewhere, e.g. the Python binding;
/// [`Frames`] is the iterator over it). Without `skip_bad` the first bad
/// message ends the walk with its error; with it, frames holding a bad
/// message (and messages unreadable at open) are left out and listed in
/// [`FrameCursor::skipped`]. Errors of the providers always end it.
#[derive(Debug, Clone)]
pub struct FrameCursor {
    params: SyncParams,
    frames: std::vec::IntoIter<SyncedFrame>,
    skipped: Vec<Error>,
    pending: Option<Error>,
    done: bool,
}

impl FrameCursor {
    /// A walk through `bag`'s frames synchronised with `params`.
    ///
    /// ```
    /// # use d3fields_core::ros2::{Bag, BagWriter, FrameCursor, SyncParams};
    /// # use d3fields_core::descriptor_provider::color_descriptor;
    /// # let path = std::env::temp_dir().join("d3fields_doctest_ros2_cursor.mcap");
    /// # BagWriter::write_example(&path).unwrap();
    /// let bag = Bag::open(&path).unwrap();
    /// let params = SyncParams { world_frame: "base_link".into(), ..SyncParams::default() };
    /// let mut cursor = FrameCursor::new(&bag, &params);
    /// assert_eq!(cursor.remaining(), 1);
    /// let (_, views) = cursor.next_frame(&bag, &color_descriptor, None).unwrap().unwrap();
    /// assert_eq!(views[0].depth_m()[0], 1.0);
    /// assert!(cursor.next_frame(&bag, &color_descriptor, None).is_none());
    /// ```
    pub fn new(bag: &Bag, params: &SyncParams) -> Self {
        let (skipped, pending) =
            if params.skip_bad { (bag.bad.clone(), None) } else { (Vec::new(), bag.bad.first().cloned()) };
        Self {
            params: params.clone(),
            frames: bag.synced_frames(params.tolerance_ns).into_iter(),
            skipped,
            pending,
            done: false,
        }
    }

    /// The next frame of `bag` (the bag this cursor was made for) as
    /// `(stamp_ns, views)`, or `None` at the end.
    pub fn next_frame(
        &mut self,
        bag: &Bag,
        descriptors: &DescriptorProvider<'_>,
        labels: Option<&LabelProvider<'_>>,
    ) -> Option<Result<(i64, Vec<View>)>> {
        if self.done {
            return None;
        }
        if let Some(e) = self.pending.take() {
            self.done = true;
            return Some(Err(e));
        }
        for frame in self.frames.by_ref() {
            match bag.frame_views(&frame, &self.params, descriptors, labels) {
                Ok(views) => return Some(Ok((frame.stamp_ns, views))),
                Err(e @ Error::Message { .. }) if self.params.skip_bad => self.skipped.push(e),
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
        None
    }

    /// The bad messages skipped so far.
    pub fn skipped(&self) -> &[Error] {
        &self.skipped
    }

    /// Frames not yet decoded.
    pub fn remaining(&self) -> usize {
        self.frames.len()
    }
}

/// The frames of a [`Bag`] as `(stamp_ns, views)` (see [`FrameCursor`] for
/// bad messages).
pub struct Frames<'a> {
    bag: &'a Bag,
    cursor: FrameCursor,
    descriptors: &'a DescriptorProvider<'a>,
    labels: Option<&'a LabelProvider<'a>>,
}

impl Frames<'_> {
    /// The bad messages skipped so far.
    pub fn skipped(&self) -> &[Error] {
        self.cursor.skipped()
    }

    /// Frames not yet decoded.
    pub fn remaining(&self) -> usize {
        self.cursor.remaining()
    }
}

impl Iterator for Frames<'_> {
    type Item = Result<(i64, Vec<View>)>;

    fn next(&mut self) -> Option<Self::Item> {
        self.cursor.next_frame(self.bag, self.descriptors, self.labels)
    }
}

impl Bag {
    /// Messages kept per topic (the cameras' and tf topics).
    pub fn topic_counts(&self) -> BTreeMap<String, usize> {
        self.topics.iter().map(|(k, v)| (k.clone(), v.messages.len())).collect()
    }
}
