//! [`Replay`]: RGB-D frames loaded back from an MCAP recording into views.
//!
//! Any MCAP with protobuf `foxglove.RawImage`, `foxglove.CameraCalibration`
//! and `foxglove.FrameTransform(s)` channels works, not only those of
//! [`super::Recorder`]: images are grouped by their `frame_id`; an image with
//! encoding `32FC1` (metres) or `16UC1` (millimetres) is depth, `rgb8`,
//! `bgr8`, `rgba8`, `bgra8` or `mono8` is colour. A camera's intrinsics come
//! from the latest calibration of its frame id (its `K`), and its pose from
//! chaining the latest transforms from the frame up to a root frame (one that
//! is no transform's child, normally `world`). A frame at time `t` is every
//! camera with both a colour and a depth image stamped `t` (log time, ns).

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use foxglove::Decode;
use foxglove::schemas::{CameraCalibration, FrameTransform, FrameTransforms, RawImage};
use nalgebra::{Matrix4, Quaternion, Translation3, UnitQuaternion};

use crate::camera::{Camera, Intrinsics};
use crate::descriptor_provider::{ColorImage, DescriptorProvider};
use crate::error::{Error, Result};
use crate::view::{InstanceMasks, View};

/// A camera's colour and depth images at one time.
type ImagePair = (Option<RawImage>, Option<RawImage>);

/// The RGB-D content of a recording, indexed for loading frames.
#[derive(Debug, Clone, Default)]
pub struct Replay {
    source: String,
    calibrations: HashMap<String, CameraCalibration>,
    /// child → (parent, parent_T_child).
    transforms: HashMap<String, (String, Matrix4<f64>)>,
    /// t_ns → frame id → (colour, depth).
    images: BTreeMap<u64, BTreeMap<String, ImagePair>>,
}

fn decode<T: Decode>(data: &[u8], what: &str, source: &str) -> Result<T> {
    T::decode(data).map_err(|e| Error::format(source, format!("cannot decode a {what} message: {e}")))
}

impl Replay {
    /// Reads and indexes the MCAP file at `path`.
    ///
    /// ```no_run
    /// use d3fields_core::record::Replay;
    /// let replay = Replay::open("out/scene.mcap").unwrap();
    /// println!("{} RGB-D frames", replay.times_ns().len());
    /// ```
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| Error::io(path.display(), e))?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }

    /// Indexes an MCAP held in memory; `source` names it in errors.
    ///
    /// ```
    /// use d3fields_core::descriptor_provider::color_descriptor;
    /// use d3fields_core::record::{Recorder, Replay};
    /// use d3fields_core::synthetic::{corner_cameras, RenderSpec, Tabletop};
    /// let cam = &corner_cameras(40, 30, 40.0, 0.8, 0.6).unwrap()[0];
    /// let view = Tabletop::new(3, 0).render(cam, &RenderSpec { grid_rows: 3, grid_cols: 4, color: true }).unwrap();
    /// let path = std::env::temp_dir().join("d3fields_doctest_replay.mcap");
    /// let mut rec = Recorder::create(&path).unwrap();
    /// rec.log_views(5, &[view.clone()]).unwrap();
    /// rec.finish().unwrap();
    /// let replay = Replay::from_bytes(&std::fs::read(&path).unwrap(), "doctest").unwrap();
    /// assert_eq!(replay.times_ns(), vec![5]);
    /// let views = replay.load(5, &color_descriptor).unwrap();
    /// assert_eq!(views[0].depth_m(), view.depth_m());
    /// ```
    pub fn from_bytes(bytes: &[u8], source: &str) -> Result<Self> {
        let mut out = Self { source: source.into(), ..Self::default() };
        // The `mcap` crate trusts the file's lengths; refuse those that do not fit first.
        crate::mcap_check::check(bytes).map_err(|e| Error::format(source, format!("corrupt MCAP: {e}")))?;
        let stream = mcap::MessageStream::new(bytes).map_err(|e| Error::format(source, e))?;
        for msg in stream {
            let msg = msg.map_err(|e| Error::format(source, e))?;
            let Some(schema) = msg.channel.schema.as_ref() else { continue };
            if schema.encoding != "protobuf" {
                continue;
            }
            match schema.name.as_str() {
                "foxglove.RawImage" => {
                    let img: RawImage = decode(&msg.data, "RawImage", source)?;
                    let slot = out.images.entry(msg.log_time).or_default().entry(img.frame_id.clone()).or_default();
                    match img.encoding.as_str() {
                        "32FC1" | "16UC1" => slot.1 = Some(img),
                        "rgb8" | "bgr8" | "rgba8" | "bgra8" | "mono8" => slot.0 = Some(img),
                        _ => {}
                    }
                }
                "foxglove.CameraCalibration" => {
                    let c: CameraCalibration = decode(&msg.data, "CameraCalibration", source)?;
                    out.calibrations.insert(c.frame_id.clone(), c);
                }
                "foxglove.FrameTransform" => {
                    let t: FrameTransform = decode(&msg.data, "FrameTransform", source)?;
                    out.add_transform(&t);
                }
                "foxglove.FrameTransforms" => {
                    let ts: FrameTransforms = decode(&msg.data, "FrameTransforms", source)?;
                    ts.transforms.iter().for_each(|t| out.add_transform(t));
                }
                _ => {}
            }
        }
        Ok(out)
    }

    fn add_transform(&mut self, t: &FrameTransform) {
        let tr = t.translation.unwrap_or_default();
        let q = t.rotation.map_or(UnitQuaternion::identity(), |q| {
            UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z))
        });
        let m = Translation3::new(tr.x, tr.y, tr.z).to_homogeneous() * q.to_homogeneous();
        self.transforms.insert(t.child_frame_id.clone(), (t.parent_frame_id.clone(), m));
    }

    /// Log times (ns) at which at least one camera has both colour and depth.
    pub fn times_ns(&self) -> Vec<u64> {
        self.images
            .iter()
            .filter(|(_, cams)| cams.values().any(|(c, d)| c.is_some() && d.is_some()))
            .map(|(&t, _)| t)
            .collect()
    }

    /// `root_T_frame` by chaining transforms up from `frame`.
    fn root_from(&self, frame: &str) -> Result<Matrix4<f64>> {
        let mut m = Matrix4::identity();
        let mut cur = frame.to_string();
        for _ in 0..64 {
            match self.transforms.get(&cur) {
                Some((parent, t)) => {
                    m = t * m;
                    cur = parent.clone();
                }
                None if cur == frame => {
                    return Err(Error::format(&self.source, format!("no transform to frame `{frame}`")));
                }
                None => return Ok(m),
            }
        }
        Err(Error::format(&self.source, format!("transform chain from `{frame}` is cyclic or deeper than 64")))
    }

    /// The views of every camera with colour and depth at `t_ns` (sorted by
    /// frame id), with descriptors from `descriptors` and all-background
    /// masks.
    pub fn load(&self, t_ns: u64, descriptors: &DescriptorProvider<'_>) -> Result<Vec<View>> {
        let cams =
            self.images.get(&t_ns).ok_or_else(|| Error::format(&self.source, format!("no images at t = {t_ns} ns")))?;
        let mut views = Vec::new();
        for (frame, (color, depth)) in cams {
            let (Some(color), Some(depth)) = (color, depth) else { continue };
            let ctx = |what: &str| format!("{} (frame `{frame}`, t = {t_ns} ns): {what}", self.source);
            let calib =
                self.calibrations.get(frame).ok_or_else(|| Error::format(ctx("no CameraCalibration"), "missing"))?;
            if calib.k.len() != 9 {
                return Err(Error::format(
                    ctx("CameraCalibration"),
                    format!("K has {} values, expected 9", calib.k.len()),
                ));
            }
            let (w, h) = (color.width as usize, color.height as usize);
            if (depth.width as usize, depth.height as usize) != (w, h) {
                return Err(Error::format(
                    ctx("depth"),
                    format!("{}×{} but colour is {w}×{h}", depth.width, depth.height),
                ));
            }
            let k = Intrinsics::new(calib.k[0], calib.k[4], calib.k[2], calib.k[5], w, h)
                .map_err(|e| Error::format(ctx("CameraCalibration"), e))?;
            let world_from_cam = self.root_from(frame)?;
            let world_to_cam =
                world_from_cam.try_inverse().ok_or_else(|| Error::format(ctx("transform"), "not invertible"))?;
            let camera = Camera::new(k, world_to_cam).map_err(|e| Error::format(ctx("transform"), e))?;
            let rgb = color_to_f32(color, w, h).map_err(|r| Error::format(ctx("colour image"), r))?;
            let depth_m = depth_to_m(depth, w, h).map_err(|r| Error::format(ctx("depth image"), r))?;
            let map = descriptors(ColorImage { width: w, height: h, rgb: &rgb })?;
            views.push(View::new(camera, depth_m, map, InstanceMasks::labels(vec![0; w * h], 1)?)?.with_color(rgb)?);
        }
        Ok(views)
    }
}

fn rows(img: &RawImage, bpp: usize, w: usize, h: usize) -> std::result::Result<impl Iterator<Item = &[u8]>, String> {
    let step = img.step as usize;
    // At most `limits::MAX_IMAGE_PIXELS`, and the message's data must hold them.
    crate::limits::check_image_pixels(w, h)?;
    // In u128: `step × (h − 1) + w × bpp` of u32 fields overflows u64.
    let needed = (step as u128) * (h.saturating_sub(1) as u128) + (w * bpp) as u128;
    if step < w * bpp || (img.data.len() as u128) < needed {
        return Err(format!("{} bytes with step {step} for {w}×{h}×{bpp}", img.data.len()));
    }
    Ok((0..h).map(move |v| &img.data[v * step..v * step + w * bpp]))
}

fn color_to_f32(img: &RawImage, w: usize, h: usize) -> std::result::Result<Vec<f32>, String> {
    let (bpp, order) = crate::pixel_format::color_layout(&img.encoding)
        .ok_or_else(|| format!("unsupported colour encoding {}", img.encoding))?;
    // Reserved once the rows are known to be in the data.
    let rows = rows(img, bpp, w, h)?;
    let mut out = Vec::with_capacity(w * h * 3);
    for row in rows {
        for px in row.chunks_exact(bpp) {
            out.extend(order.iter().map(|&c| px[c] as f32 / 255.0));
        }
    }
    Ok(out)
}

fn depth_to_m(img: &RawImage, w: usize, h: usize) -> std::result::Result<Vec<f32>, String> {
    let mut out = Vec::new();
    match img.encoding.as_str() {
        "32FC1" => {
            let rows = rows(img, 4, w, h)?;
            out.reserve_exact(w * h);
            for row in rows {
                out.extend(row.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])));
            }
        }
        "16UC1" => {
            let rows = rows(img, 2, w, h)?;
            out.reserve_exact(w * h);
            for row in rows {
                out.extend(row.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]]) as f32 * 1e-3));
            }
        }
        e => return Err(format!("unsupported depth encoding {e}")),
    }
    Ok(out)
}
