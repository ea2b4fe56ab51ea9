//! [`BagWriter`]: writes rosbag2-style MCAP files (`ros2msg` schemas, CDR
//! messages) of the message types the reader takes, for tests, benchmarks
//! and converting recordings. Log and publish times are the header stamps
//! given by the caller.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};

use super::cdr::encode;
use super::messages::{
    self, Bytes, CameraInfo, CompressedImage, Header, Image, Quaternion, RegionOfInterest, TfMessage, Time, Transform,
    TransformStamped, Vector3, schema_text,
};

/// A rosbag2 MCAP file being written.
pub struct BagWriter {
    path: String,
    writer: mcap::Writer<BufWriter<File>>,
    /// schema name → id.
    schemas: HashMap<String, u16>,
    /// topic → (channel id, next sequence).
    channels: HashMap<String, (u16, u32)>,
}

impl BagWriter {
    /// Creates (or truncates) `path`, with uncompressed chunks (rosbag2's
    /// default).
    ///
    /// ```
    /// use d3fields_core::ros2::BagWriter;
    /// let path = std::env::temp_dir().join("d3fields_doctest_bagwriter.mcap");
    /// BagWriter::create(&path).unwrap().finish().unwrap();
    /// assert!(path.exists());
    /// ```
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        Self::create_with(path, None)
    }

    /// [`BagWriter::create`] with zstd-compressed chunks.
    ///
    /// ```
    /// use d3fields_core::ros2::BagWriter;
    /// let path = std::env::temp_dir().join("d3fields_doctest_bagwriter_zstd.mcap");
    /// BagWriter::create_compressed(&path).unwrap().finish().unwrap();
    /// ```
    pub fn create_compressed(path: impl AsRef<Path>) -> Result<Self> {
        Self::create_with(path, Some(mcap::Compression::Zstd))
    }

    fn create_with(path: impl AsRef<Path>, compression: Option<mcap::Compression>) -> Result<Self> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let file = File::create(path).map_err(|e| Error::io(&name, e))?;
        let writer = mcap::WriteOptions::new()
            .compression(compression)
            .profile("ros2")
            .create(BufWriter::new(file))
            .map_err(|e| Error::io(&name, e))?;
        Ok(Self { path: name, writer, schemas: HashMap::new(), channels: HashMap::new() })
    }

    /// Writes `data` (CDR bytes, not checked) on `topic` with the schema
    /// `schema` (one of [`messages`]' names; its text is stored) at `t_ns`.
    /// A topic keeps the schema of its first message.
    pub fn write_raw(&mut self, topic: &str, schema: &str, t_ns: i64, data: &[u8]) -> Result<()> {
        let io = |e: mcap::McapError| Error::io(&self.path, e);
        let schema_id = match self.schemas.get(schema) {
            Some(&id) => id,
            None => {
                let text = match schema {
                    messages::IMAGE => schema_text::image(),
                    messages::COMPRESSED_IMAGE => schema_text::compressed_image(),
                    messages::CAMERA_INFO => schema_text::camera_info(),
                    messages::TF_MESSAGE => schema_text::tf_message(),
                    _ => String::new(),
                };
                let id = self.writer.add_schema(schema, "ros2msg", text.as_bytes()).map_err(io)?;
                self.schemas.insert(schema.to_string(), id);
                id
            }
        };
        let (channel_id, sequence) = match self.channels.get(topic) {
            Some(&c) => c,
            None => {
                let id = self.writer.add_channel(schema_id, topic, "cdr", &BTreeMap::new()).map_err(io)?;
                (id, 0)
            }
        };
        self.channels.insert(topic.to_string(), (channel_id, sequence.wrapping_add(1)));
        let t = u64::try_from(t_ns).map_err(|_| Error::InvalidValue {
            location: String::new(),
            argument: "t_ns",
            reason: format!("a log time must not be negative, got {t_ns}"),
        })?;
        let header = mcap::records::MessageHeader { channel_id, sequence, log_time: t, publish_time: t };
        self.writer.write_to_known_channel(&header, data).map_err(|e| Error::io(&self.path, e))
    }

    /// Encodes `msg` as CDR and writes it (see [`BagWriter::write_raw`]).
    pub fn write<T: Serialize>(&mut self, topic: &str, schema: &str, t_ns: i64, msg: &T) -> Result<()> {
        let data = encode(msg).map_err(|r| Error::format(&self.path, format!("topic `{topic}`: {r}")))?;
        self.write_raw(topic, schema, t_ns, &data)
    }

    /// Writes an `Image` at its header stamp.
    pub fn write_image(&mut self, topic: &str, msg: &Image<'_>) -> Result<()> {
        self.write(topic, messages::IMAGE, msg.header.stamp.to_ns(), msg)
    }

    /// Writes a `CompressedImage` at its header stamp.
    pub fn write_compressed_image(&mut self, topic: &str, msg: &CompressedImage<'_>) -> Result<()> {
        self.write(topic, messages::COMPRESSED_IMAGE, msg.header.stamp.to_ns(), msg)
    }

    /// Writes a `CameraInfo` at its header stamp.
    pub fn write_camera_info(&mut self, topic: &str, msg: &CameraInfo) -> Result<()> {
        self.write(topic, messages::CAMERA_INFO, msg.header.stamp.to_ns(), msg)
    }

    /// Writes a `TFMessage` at `t_ns`.
    pub fn write_tf(&mut self, topic: &str, t_ns: i64, msg: &TfMessage) -> Result<()> {
        self.write(topic, messages::TF_MESSAGE, t_ns, msg)
    }

    /// Finishes the file (summary, index and footer).
    pub fn finish(mut self) -> Result<()> {
        self.writer.finish().map_err(|e| Error::io(&self.path, e))?;
        Ok(())
    }

    /// Writes a tiny example bag to `path`: one 4 × 3 camera `/cam` at
    /// 1 s (colour `rgb8`, depth `16UC1` of 1 m, no distortion) whose optical
    /// frame `cam_optical` hangs 1 m in front of `base_link` looking along
    /// its x axis, via `/tf_static`.
    pub fn write_example(path: impl AsRef<Path>) -> Result<()> {
        let (w, h) = (4u32, 3u32);
        let stamp = Time { sec: 1, nanosec: 0 };
        let header = Header { stamp, frame_id: "cam_optical".into() };
        let mut bag = Self::create(path)?;
        // base_link x forward, z up → optical z forward, x right (−y), y down (−z).
        let rotation = Quaternion { x: -0.5, y: 0.5, z: -0.5, w: 0.5 };
        let tf = TfMessage {
            transforms: vec![TransformStamped {
                header: Header { stamp, frame_id: "base_link".into() },
                child_frame_id: "cam_optical".into(),
                transform: Transform { translation: Vector3 { x: -1.0, y: 0.0, z: 0.0 }, rotation },
            }],
        };
        bag.write_tf("/tf_static", stamp.to_ns(), &tf)?;
        bag.write_camera_info(
            "/cam/color/camera_info",
            &CameraInfo {
                header: header.clone(),
                height: h,
                width: w,
                distortion_model: "plumb_bob".into(),
                d: vec![0.0; 5],
                k: [4.0, 0.0, 1.5, 0.0, 4.0, 1.0, 0.0, 0.0, 1.0],
                r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                p: [4.0, 0.0, 1.5, 0.0, 0.0, 4.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
                binning_x: 0,
                binning_y: 0,
                roi: RegionOfInterest::default(),
            },
        )?;
        let rgb = vec![128u8; (w * h * 3) as usize];
        let depth: Vec<u8> = (0..w * h).flat_map(|_| 1000u16.to_le_bytes()).collect();
        let image = |encoding: &str, step: u32| Image {
            header: header.clone(),
            height: h,
            width: w,
            encoding: encoding.into(),
            is_bigendian: 0,
            step,
            data: Bytes(&[]),
        };
        bag.write_image("/cam/color/image_raw", &Image { data: Bytes(&rgb), ..image("rgb8", w * 3) })?;
        bag.write_image(
            "/cam/aligned_depth_to_color/image_raw",
            &Image { data: Bytes(&depth), ..image("16UC1", w * 2) },
        )?;
        bag.finish()
    }
}
