//! The reference implementation's data layout (feature `png` + `npy`):
//!
//! ```text
//! <root>/camera_<i>/color/<t>.png          8-bit colour (written by OpenCV from BGR arrays,
//!                                           so the file itself is ordinary RGB)
//! <root>/camera_<i>/depth/<t>.png          16-bit depth, millimetres (0 = no reading; other
//!                                           units with ReferenceLayout::with_depth_scale)
//! <root>/camera_<i>/camera_extrinsics.npy  float64 4×4 world→camera
//! <root>/camera_<i>/camera_params.npy      float64 (fx, fy, cx, cy)
//! ```
//!
//! [`ReferenceLayout::load_frame`] turns frame `<t>` of all cameras into
//! [`View`]s; [`write_frame`] writes views in the same layout (from the
//! synthetic scene now, the simulator later), so the two round-trip up to the
//! 8-bit colour and 1 mm depth quantisation. Recorded data carries no
//! descriptors: the caller passes a [`DescriptorProvider`];
//! [`color_descriptor`] is a simple stand-in (patch-mean colour), not DINOv2.
//! Loaded views have no segmentation (every pixel background, one instance
//! channel) unless a label provider is given.

use std::path::{Path, PathBuf};

use nalgebra::Matrix4;

use crate::camera::{Camera, Intrinsics};
pub use crate::descriptor_provider::{ColorImage, DescriptorProvider, LabelProvider, color_descriptor};
use crate::error::{Error, Result};
use crate::view::{InstanceMasks, View};

/// Depth units per metre of the reference layout's depth PNGs (millimetres).
pub const DEFAULT_DEPTH_SCALE: f64 = 1000.0;

/// A folder in the reference layout.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceLayout {
    root: PathBuf,
    cameras: usize,
    depth_scale: f64,
}

impl ReferenceLayout {
    /// Opens `root`, counting the cameras `camera_0, camera_1, …` (consecutive
    /// from 0; at least one).
    ///
    /// ```
    /// use d3fields_core::dataset::{color_descriptor, write_frame, ReferenceLayout};
    /// use d3fields_core::synthetic::{corner_cameras, RenderSpec, Tabletop};
    /// let scene = Tabletop::new(3, 0);
    /// let views: Vec<_> = corner_cameras(40, 30, 40.0, 0.8, 0.6).unwrap().iter()
    ///     .map(|c| scene.render(c, &RenderSpec { grid_rows: 3, grid_cols: 4, color: true }).unwrap()).collect();
    /// let dir = std::env::temp_dir().join("d3fields_doctest_layout");
    /// write_frame(&dir, "7", &views).unwrap();
    /// let data = ReferenceLayout::open(&dir).unwrap();
    /// assert_eq!((data.num_cameras(), data.frames().unwrap()), (4, vec!["7".to_string()]));
    /// assert_eq!(data.load_frame("7", &color_descriptor, None).unwrap().len(), 4);
    /// ```
    pub fn open(root: impl AsRef<Path>) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        if !root.is_dir() {
            return Err(Error::io(root.display(), "not a directory"));
        }
        let cameras = (0..).take_while(|i| root.join(format!("camera_{i}")).is_dir()).count();
        if cameras == 0 {
            return Err(Error::format(root.join("camera_0").display(), "no camera_0 folder"));
        }
        Ok(Self { root, cameras, depth_scale: DEFAULT_DEPTH_SCALE })
    }

    /// The same folder with depth PNGs read as `value / depth_scale` metres
    /// (Open3D's `depth_scale`: 1000 for millimetres, the default; 5000 for
    /// the TUM RGB-D benchmark's 0.2 mm units; 1 for metres).
    ///
    /// ```
    /// use d3fields_core::dataset::ReferenceLayout;
    /// # let dir = std::env::temp_dir().join("d3fields_doctest_scale");
    /// # std::fs::create_dir_all(dir.join("camera_0")).unwrap();
    /// let data = ReferenceLayout::open(&dir).unwrap().with_depth_scale(5000.0).unwrap();
    /// assert_eq!(data.depth_scale(), 5000.0);
    /// assert!(ReferenceLayout::open(&dir).unwrap().with_depth_scale(0.0).is_err());
    /// ```
    pub fn with_depth_scale(mut self, depth_scale: f64) -> Result<Self> {
        if !(depth_scale.is_finite() && depth_scale > 0.0) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "depth_scale",
                reason: format!("must be positive and finite (depth units per metre), got {depth_scale}"),
            });
        }
        self.depth_scale = depth_scale;
        Ok(self)
    }

    /// Depth units per metre of the depth PNGs.
    pub fn depth_scale(&self) -> f64 {
        self.depth_scale
    }

    /// Number of cameras.
    pub fn num_cameras(&self) -> usize {
        self.cameras
    }

    /// The root folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The frame names `<t>` of `camera_0/color/*.png`, numerically sorted
    /// where they are numbers.
    pub fn frames(&self) -> Result<Vec<String>> {
        let dir = self.root.join("camera_0").join("color");
        let entries = std::fs::read_dir(&dir).map_err(|e| Error::io(dir.display(), e))?;
        let mut names: Vec<String> = entries
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                let p = e.path();
                (p.extension().and_then(|x| x.to_str()) == Some("png"))
                    .then(|| p.file_stem().and_then(|s| s.to_str()).map(str::to_owned))
                    .flatten()
            })
            .collect();
        names.sort_by(|a, b| match (a.parse::<f64>(), b.parse::<f64>()) {
            (Ok(x), Ok(y)) => x.total_cmp(&y),
            _ => a.cmp(b),
        });
        Ok(names)
    }

    /// The camera of `camera_<i>` from its two `.npy` files; the image size
    /// is `width × height`.
    pub fn camera(&self, i: usize, width: usize, height: usize) -> Result<Camera> {
        let dir = self.root.join(format!("camera_{i}"));
        let ext_path = dir.join("camera_extrinsics.npy");
        let ext = crate::npy::read_f64(&ext_path, &[4, 4])?;
        let par_path = dir.join("camera_params.npy");
        let par = crate::npy::read_f64(&par_path, &[4])?;
        let k = Intrinsics::new(par[0], par[1], par[2], par[3], width, height)
            .map_err(|e| Error::format(par_path.display(), e))?;
        Camera::new(k, Matrix4::from_row_slice(&ext)).map_err(|e| Error::format(ext_path.display(), e))
    }

    /// Frame `t` of every camera as views: colour, depth, camera, descriptors
    /// from `descriptors`, and labels from `labels` (per camera index and
    /// colour image → `(H × W labels, number of instances)`), or all
    /// background when `None`.
    pub fn load_frame(
        &self,
        t: &str,
        descriptors: &DescriptorProvider<'_>,
        labels: Option<&LabelProvider<'_>>,
    ) -> Result<Vec<View>> {
        check_frame_name(t)?;
        (0..self.cameras)
            .map(|i| {
                let dir = self.root.join(format!("camera_{i}"));
                let read = |path: PathBuf| -> Result<(PathBuf, Vec<u8>)> {
                    let bytes = std::fs::read(&path).map_err(|e| Error::io(path.display(), e))?;
                    Ok((path, bytes))
                };
                let files = FrameFiles {
                    color_png: read(dir.join("color").join(format!("{t}.png")))?,
                    depth_png: read(dir.join("depth").join(format!("{t}.png")))?,
                    extrinsics_npy: read(dir.join("camera_extrinsics.npy"))?,
                    params_npy: read(dir.join("camera_params.npy"))?,
                };
                let label_provider = labels.map(|f| move |image: ColorImage<'_>| f(i, image));
                view_from_files(&files, self.depth_scale, descriptors, label_provider.as_ref().map(|f| f as _))
            })
            .collect()
    }
}

/// The four files of one camera at one frame, as `(path, bytes)`: the
/// path only names the file in errors.
#[derive(Debug, Clone)]
pub struct FrameFiles {
    /// `color/<t>.png`.
    pub color_png: (PathBuf, Vec<u8>),
    /// `depth/<t>.png`.
    pub depth_png: (PathBuf, Vec<u8>),
    /// `camera_extrinsics.npy`.
    pub extrinsics_npy: (PathBuf, Vec<u8>),
    /// `camera_params.npy`.
    pub params_npy: (PathBuf, Vec<u8>),
}

/// A label provider of one camera: colour image → `(H × W labels, number of instances)`.
pub type CameraLabelProvider<'a> = dyn Fn(ColorImage<'_>) -> Result<(Vec<u16>, usize)> + 'a;

/// One camera's view from its files' bytes, as [`ReferenceLayout::load_frame`]
/// reads them (the fuzz target `reference_layout` calls this too): the PNGs'
/// sizes are checked against [`crate::limits::MAX_IMAGE_PIXELS`] and against what their
/// bytes can hold before anything is allocated.
pub fn view_from_files(
    files: &FrameFiles,
    depth_scale: f64,
    descriptors: &DescriptorProvider<'_>,
    labels: Option<&CameraLabelProvider<'_>>,
) -> Result<View> {
    let (w, h, rgb) = decode_color_png(&files.color_png.1, &files.color_png.0.display())?;
    let depth = decode_depth_png(&files.depth_png.1, &files.depth_png.0.display(), w, h, depth_scale)?;
    let camera = camera_from_npy(&files.extrinsics_npy, &files.params_npy, w, h)?;
    let image = ColorImage { width: w, height: h, rgb: &rgb };
    let map = descriptors(image)?;
    let masks = match labels {
        Some(f) => {
            let (l, m) = f(image)?;
            InstanceMasks::labels(l, m)?
        }
        None => InstanceMasks::labels(vec![0; w * h], 1)?,
    };
    View::new(camera, depth, map, masks)?.with_color(rgb)
}

/// A camera of image size `width × height` from the bytes of its
/// `camera_extrinsics.npy` (float64 4×4) and `camera_params.npy` (float64
/// `fx, fy, cx, cy`), each given as `(path, bytes)`.
pub fn camera_from_npy(
    extrinsics: &(PathBuf, Vec<u8>),
    params: &(PathBuf, Vec<u8>),
    width: usize,
    height: usize,
) -> Result<Camera> {
    let ext = crate::npy::parse_f64(&extrinsics.1, &extrinsics.0.display(), &[4, 4])?;
    let par = crate::npy::parse_f64(&params.1, &params.0.display(), &[4])?;
    let k = Intrinsics::new(par[0], par[1], par[2], par[3], width, height)
        .map_err(|e| Error::format(params.0.display(), e))?;
    Camera::new(k, Matrix4::from_row_slice(&ext)).map_err(|e| Error::format(extrinsics.0.display(), e))
}

/// Checks a frame name `t` is one plain path component: not empty, not `.`
/// or `..`, and without `/`, `\\` or NUL, so that `<root>/camera_<i>/color/<t>.png`
/// stays inside `root`.
///
/// ```
/// use d3fields_core::dataset::check_frame_name;
/// assert!(check_frame_name("12").is_ok());
/// assert!(check_frame_name("../../escaped").is_err());
/// assert!(check_frame_name("").is_err());
/// ```
pub fn check_frame_name(t: &str) -> Result<()> {
    if t.is_empty() || t == "." || t == ".." || t.contains(['/', '\\', '\0']) {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "frame",
            reason: format!(
                "{t:?} is not a plain file name (it must be non-empty, not `.` or `..`, and hold no `/`, `\\` or NUL)"
            ),
        });
    }
    Ok(())
}

/// Writes frame `t` of `views` in the reference layout under `root`
/// (creating folders; the `.npy` files are rewritten each time). Colour is
/// required; values in \[0, 1\] are stored as 8 bits; depth is rounded to
/// millimetres, missing readings (0 or non-finite) stored as 0. A reading of
/// [`MAX_DEPTH_PNG_M`] or more does not fit the 16-bit millimetre PNG and is
/// an error (checked before any file is written), as is a frame name `t` that is
/// not one plain file name ([`check_frame_name`]).
pub fn write_frame(root: impl AsRef<Path>, t: &str, views: &[View]) -> Result<()> {
    let root = root.as_ref();
    check_frame_name(t)?;
    // Checked for every view before any file is written.
    let depths_mm: Vec<Vec<u16>> =
        views.iter().enumerate().map(|(i, view)| depth_to_mm(view.depth_m(), i)).collect::<Result<_>>()?;
    for (i, (view, mm)) in views.iter().zip(depths_mm).enumerate() {
        let dir = root.join(format!("camera_{i}"));
        for sub in ["color", "depth"] {
            let d = dir.join(sub);
            std::fs::create_dir_all(&d).map_err(|e| Error::io(d.display(), e))?;
        }
        let k = view.camera().intrinsics();
        let (w, h) = (k.width as u32, k.height as u32);
        let rgb = view.color().ok_or(Error::Missing("colour"))?;
        let bytes: Vec<u8> = rgb.iter().map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8).collect();
        let color_path = dir.join("color").join(format!("{t}.png"));
        let img =
            image::RgbImage::from_raw(w, h, bytes).ok_or_else(|| Error::format(color_path.display(), "colour size"))?;
        img.save(&color_path).map_err(|e| Error::io(color_path.display(), e))?;
        let depth_path = dir.join("depth").join(format!("{t}.png"));
        let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(w, h, mm)
            .ok_or_else(|| Error::format(depth_path.display(), "depth size"))?;
        img.save(&depth_path).map_err(|e| Error::io(depth_path.display(), e))?;
        let ext: Vec<f64> = view.camera().world_to_camera().transpose().iter().copied().collect();
        crate::npy::write_f64(dir.join("camera_extrinsics.npy"), &[4, 4], &ext)?;
        crate::npy::write_f64(dir.join("camera_params.npy"), &[4], &[k.fx, k.fy, k.cx, k.cy])?;
    }
    Ok(())
}

/// Depth readings in metres as the 16-bit millimetres of a depth PNG
/// (0 or non-finite → 0, "no reading"); a reading of [`MAX_DEPTH_PNG_M`] or
/// more is an error naming it (view `view`, its pixel).
fn depth_to_mm(depth_m: &[f32], view: usize) -> Result<Vec<u16>> {
    depth_m
        .iter()
        .enumerate()
        .map(|(k, &d)| {
            if !(d.is_finite() && d > 0.0) {
                Ok(0)
            } else if f64::from(d) * 1000.0 < MAX_DEPTH_PNG_M * 1000.0 {
                Ok((d * 1000.0).round() as u16)
            } else {
                Err(Error::InvalidValue {
                    location: format!("view {view}: "),
                    argument: "depth",
                    reason: format!(
                        "pixel {k} is {d} m, beyond the depth PNG's range (0 to 65.535 m in 16-bit millimetres)"
                    ),
                })
            }
        })
        .collect()
}

/// Depth the reference layout's 16-bit millimetre PNGs can hold: readings
/// must be below this (65.5355 m rounds to the largest value, 65 535 mm).
pub const MAX_DEPTH_PNG_M: f64 = 65.5355;

/// The most pixels a PNG of the reference layout may have: the cameras'
/// limit, 8192 × 8192; a header claiming more is an error before anything is
/// allocated.
const MAX_IMAGE_PIXELS: u64 = crate::limits::MAX_IMAGE_PIXELS as u64;

/// DEFLATE expands at most 1032:1, so a PNG of `n` bytes cannot hold more
/// than about `1032 n` bytes of scanlines.
const DEFLATE_MAX_RATIO: u64 = 1032;

/// A PNG decoder for `bytes` after checking the header's size against
/// [`MAX_IMAGE_PIXELS`] and against what the file's bytes can decompress to.
fn png_decoder<'a>(
    bytes: &'a [u8],
    source: &dyn std::fmt::Display,
) -> Result<image::codecs::png::PngDecoder<std::io::Cursor<&'a [u8]>>> {
    use image::ImageDecoder;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(1 << 16);
    limits.max_image_height = Some(1 << 16);
    limits.max_alloc = Some(MAX_IMAGE_PIXELS * 8 + (1 << 20));
    let decoder = image::codecs::png::PngDecoder::with_limits(std::io::Cursor::new(bytes), limits)
        .map_err(|e| Error::format(source, format!("not a PNG image: {e}")))?;
    let (w, h) = decoder.dimensions();
    let pixels = u64::from(w) * u64::from(h);
    if pixels > MAX_IMAGE_PIXELS {
        return Err(Error::format(
            source,
            format!("the PNG header claims {w}×{h} = {pixels} pixels, more than the limit of {MAX_IMAGE_PIXELS}"),
        ));
    }
    let scanline_bytes = u64::from(h) * (1 + u64::from(w) * u64::from(decoder.color_type().bytes_per_pixel()));
    let can_hold = DEFLATE_MAX_RATIO * bytes.len() as u64 + 1024;
    if scanline_bytes > can_hold {
        return Err(Error::format(
            source,
            format!(
                "the PNG header claims {w}×{h} pixels ({scanline_bytes} bytes of scanlines), more than its {} bytes can hold",
                bytes.len()
            ),
        ));
    }
    Ok(decoder)
}

/// An 8-bit colour PNG's bytes as `(W, H, H × W × 3 values in [0, 1])`;
/// `source` names the file in errors.
pub fn decode_color_png(bytes: &[u8], source: &dyn std::fmt::Display) -> Result<(usize, usize, Vec<f32>)> {
    use image::ImageDecoder;
    let decoder = png_decoder(bytes, source)?;
    let color = decoder.color_type();
    if !matches!(color, image::ColorType::Rgb8 | image::ColorType::Rgba8) {
        return Err(Error::format(source, format!("colour type {color:?}, expected 8-bit RGB")));
    }
    let img = image::DynamicImage::from_decoder(decoder).map_err(|e| Error::format(source, e))?;
    let rgb = img.into_rgb8();
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    Ok((w, h, rgb.into_raw().iter().map(|&b| b as f32 / 255.0).collect()))
}

/// A 16-bit depth PNG's bytes, `W × H` in units of `1 / depth_scale` metres,
/// as metres; `source` names the file in errors.
pub fn decode_depth_png(
    bytes: &[u8],
    source: &dyn std::fmt::Display,
    w: usize,
    h: usize,
    depth_scale: f64,
) -> Result<Vec<f32>> {
    use image::ImageDecoder;
    let decoder = png_decoder(bytes, source)?;
    if decoder.color_type() != image::ColorType::L16 {
        return Err(Error::format(
            source,
            format!("colour type {:?}, expected 16-bit grey (depth units)", decoder.color_type()),
        ));
    }
    let (dw, dh) = decoder.dimensions();
    if (dw as usize, dh as usize) != (w, h) {
        return Err(Error::format(source, format!("size {dw}×{dh}, but the colour image is {w}×{h}")));
    }
    let d = image::DynamicImage::from_decoder(decoder).map_err(|e| Error::format(source, e))?.into_luma16();
    // In f32, as `value · (1 / scale)`: for millimetres exactly `mm · 1e-3f32`, as before.
    let per_unit = (1.0 / depth_scale) as f32;
    Ok(d.into_raw().iter().map(|&v| f32::from(v) * per_unit).collect())
}
