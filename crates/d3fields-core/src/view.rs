//! One observation: a camera with its depth image, descriptor map, instance
//! masks and optional colour.
//!
//! # Grids that tile the image
//! A descriptor map (or probability mask) of `h × w` cells over an `H × W`
//! image puts the centre of cell `(i, j)` at image pixel
//!
//! ```text
//! ( (j + 0.5)·W/w − 0.5 ,  (i + 0.5)·H/h − 0.5 )
//! ```
//!
//! so pixel `(u, v)` has the continuous cell coordinates
//! `j = (u + 0.5)·w/W − 0.5`, `i = (v + 0.5)·h/H − 0.5`. Lookups are bilinear
//! between cell centres and clamp to the edge cells outside the outermost
//! centres. (The reference implementation samples DINOv2's patch grid with
//! `align_corners=True`, which shifts features by up to half a patch at the
//! borders; this is the unshifted mapping.) A full-resolution grid (`h = H`,
//! `w = W`) puts cell centres on pixel centres, which is how label images and
//! colour are sampled.

use std::sync::Arc;

use half::f16;

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::limits;

/// Element storage of a [`DescriptorMap`]: f32, or f16 to halve memory traffic
/// (converted to f32 on the fly; accumulation is always f32).
#[derive(Debug, Clone, PartialEq)]
pub enum DescriptorStorage {
    /// Full precision.
    F32(Vec<f32>),
    /// Half precision.
    F16(Vec<f16>),
}

/// A dense `h × w × C` descriptor map (row-major, channels last) on a grid
/// that tiles its view's image.
#[derive(Debug, Clone, PartialEq)]
pub struct DescriptorMap {
    rows: usize,
    cols: usize,
    channels: usize,
    data: DescriptorStorage,
}

impl DescriptorMap {
    /// A map of `rows × cols` cells with `channels` f32 values each, row-major
    /// `(i, j, c)`. All values must be finite.
    ///
    /// ```
    /// use d3fields_core::DescriptorMap;
    /// let map = DescriptorMap::new(2, 3, 4, vec![0.5; 2 * 3 * 4]).unwrap();
    /// assert_eq!(map.channels(), 4);
    /// assert!(DescriptorMap::new(2, 3, 4, vec![0.5; 5]).is_err());
    /// ```
    pub fn new(rows: usize, cols: usize, channels: usize, data: Vec<f32>) -> Result<Self> {
        check_grid("descriptors", rows, cols, channels, data.len())?;
        limits::check_count("descriptors", channels, limits::MAX_CHANNELS, "MAX_CHANNELS descriptor channels")?;
        if let Some(k) = data.iter().position(|v| !v.is_finite()) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "descriptors",
                reason: format!("element {k} is not finite"),
            });
        }
        Ok(Self { rows, cols, channels, data: DescriptorStorage::F32(data) })
    }

    /// The same map stored as f16 (values rounded to the nearest f16).
    pub fn to_f16(&self) -> Self {
        let data = match &self.data {
            DescriptorStorage::F32(v) => DescriptorStorage::F16(v.iter().map(|&x| f16::from_f32(x)).collect()),
            DescriptorStorage::F16(v) => DescriptorStorage::F16(v.clone()),
        };
        Self { rows: self.rows, cols: self.cols, channels: self.channels, data }
    }

    /// Number of cell rows `h`.
    pub fn rows(&self) -> usize {
        self.rows
    }
    /// Number of cell columns `w`.
    pub fn cols(&self) -> usize {
        self.cols
    }
    /// Number of channels `C`.
    pub fn channels(&self) -> usize {
        self.channels
    }
    /// The stored values.
    pub fn storage(&self) -> &DescriptorStorage {
        &self.data
    }
    /// Every value as f32, row-major `(i, j, c)`: borrowed from f32 storage,
    /// widened once from f16 storage.
    ///
    /// ```
    /// use d3fields_core::DescriptorMap;
    /// let map = DescriptorMap::new(1, 2, 1, vec![0.5, -2.0]).unwrap();
    /// assert_eq!(&*map.values_f32(), &[0.5, -2.0]);
    /// assert_eq!(&*map.to_f16().values_f32(), &[0.5, -2.0]);
    /// ```
    pub fn values_f32(&self) -> std::borrow::Cow<'_, [f32]> {
        match &self.data {
            DescriptorStorage::F32(v) => std::borrow::Cow::Borrowed(v),
            DescriptorStorage::F16(v) => std::borrow::Cow::Owned(v.iter().map(|x| x.to_f32()).collect()),
        }
    }
    /// Value at cell `(i, j)`, channel `c`, as f32 (no bounds promise beyond
    /// slice indexing; for tests and slow paths).
    pub fn get(&self, i: usize, j: usize, c: usize) -> f32 {
        let k = (i * self.cols + j) * self.channels + c;
        match &self.data {
            DescriptorStorage::F32(v) => v[k],
            DescriptorStorage::F16(v) => v[k].to_f32(),
        }
    }
}

/// Per-view instance segmentation.
#[derive(Debug, Clone, PartialEq)]
pub enum InstanceMasks {
    /// An `H × W` label image: 0 is background, ids are consistent across
    /// views, every label `< num_instances`. It is sampled as the one-hot
    /// image of `num_instances` channels, bilinearly between pixel centres.
    Labels {
        /// Row-major labels.
        labels: Vec<u16>,
        /// Number of channels M of the instance probability (background included).
        num_instances: usize,
    },
    /// An `h × w × M` probability map on a grid that tiles the image.
    Probabilities {
        /// Cell rows h.
        rows: usize,
        /// Cell columns w.
        cols: usize,
        /// Channels M.
        num_instances: usize,
        /// Row-major `(i, j, m)` probabilities.
        data: Vec<f32>,
    },
}

impl InstanceMasks {
    /// A label image for `num_instances` channels (labels must be smaller).
    ///
    /// ```
    /// use d3fields_core::InstanceMasks;
    /// let m = InstanceMasks::labels(vec![0, 1, 2, 1], 3).unwrap();
    /// assert_eq!(m.num_instances(), 3);
    /// assert!(InstanceMasks::labels(vec![0, 5], 3).is_err());
    /// // More than `limits::MAX_INSTANCES` channels:
    /// assert!(InstanceMasks::labels(vec![0, 5], 1_000_000_000).is_err());
    /// ```
    pub fn labels(labels: Vec<u16>, num_instances: usize) -> Result<Self> {
        if num_instances == 0 {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "num_instances",
                reason: "must be ≥ 1".into(),
            });
        }
        limits::check_count("num_instances", num_instances, limits::MAX_INSTANCES, "MAX_INSTANCES")?;
        if let Some(k) = labels.iter().position(|&l| l as usize >= num_instances) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "masks",
                reason: format!("label {} at element {k} is not below num_instances = {num_instances}", labels[k]),
            });
        }
        Ok(Self::Labels { labels, num_instances })
    }

    /// A label image whose channel count is its largest label + 1; an
    /// error if that is more than [`limits::MAX_INSTANCES`] (a label such as
    /// 65535 used as "ignore" would mean 65 536 instance channels).
    ///
    /// ```
    /// use d3fields_core::InstanceMasks;
    /// assert_eq!(InstanceMasks::labels_auto(vec![0, 3]).unwrap().num_instances(), 4);
    /// assert!(InstanceMasks::labels_auto(vec![0, 65535]).is_err());
    /// ```
    pub fn labels_auto(labels: Vec<u16>) -> Result<Self> {
        let num_instances = labels.iter().copied().max().map_or(1, |m| m as usize + 1);
        if num_instances > limits::MAX_INSTANCES {
            return Err(Error::TooLarge {
                argument: "masks",
                reason: format!(
                    "the largest label {} means {num_instances} instance channels, more than the limit {} \
                     (MAX_INSTANCES): number the instances 1, 2, … (0 = background)",
                    num_instances - 1,
                    limits::MAX_INSTANCES
                ),
            });
        }
        Ok(Self::Labels { labels, num_instances })
    }

    /// An `h × w × M` probability map; values must be finite.
    ///
    /// ```
    /// use d3fields_core::InstanceMasks;
    /// let m = InstanceMasks::probabilities(1, 2, 2, vec![1.0, 0.0, 0.2, 0.8]).unwrap();
    /// assert_eq!(m.num_instances(), 2);
    /// ```
    pub fn probabilities(rows: usize, cols: usize, num_instances: usize, data: Vec<f32>) -> Result<Self> {
        check_grid("masks", rows, cols, num_instances, data.len())?;
        limits::check_count("num_instances", num_instances, limits::MAX_INSTANCES, "MAX_INSTANCES")?;
        if let Some(k) = data.iter().position(|v| !v.is_finite()) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "masks",
                reason: format!("element {k} is not finite"),
            });
        }
        Ok(Self::Probabilities { rows, cols, num_instances, data })
    }

    /// Number of channels M.
    pub fn num_instances(&self) -> usize {
        match self {
            Self::Labels { num_instances, .. } | Self::Probabilities { num_instances, .. } => *num_instances,
        }
    }
}

/// One camera's observation. Depth and colour are shared between clones
/// (and between a view and its [projected](crate::Field::project) copies).
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    camera: Camera,
    depth_m: Arc<Vec<f32>>,
    descriptors: DescriptorMap,
    masks: InstanceMasks,
    color: Option<Arc<Vec<f32>>>,
}

impl View {
    /// A view from its camera, an `H × W` z-depth image in metres (0, negative
    /// or non-finite = no reading), a descriptor map on a grid that tiles the
    /// image, and instance masks (an `H × W` label image or a probability grid).
    ///
    /// ```
    /// use d3fields_core::{Camera, DescriptorMap, InstanceMasks, Intrinsics, View};
    /// use nalgebra::Matrix4;
    /// let k = Intrinsics::new(4.0, 4.0, 1.5, 1.5, 4, 4).unwrap();
    /// let cam = Camera::new(k, Matrix4::identity()).unwrap();
    /// let view = View::new(
    ///     cam,
    ///     vec![1.0; 16],
    ///     DescriptorMap::new(2, 2, 3, vec![0.0; 12]).unwrap(),
    ///     InstanceMasks::labels(vec![0; 16], 1).unwrap(),
    /// ).unwrap();
    /// assert_eq!(view.depth_m().len(), 16);
    /// ```
    pub fn new(camera: Camera, depth_m: Vec<f32>, descriptors: DescriptorMap, masks: InstanceMasks) -> Result<Self> {
        let (h, w) = (camera.intrinsics().height, camera.intrinsics().width);
        check_depth_len(&camera, depth_m.len())?;
        check_descriptor_grid(&descriptors, h, w)?;
        match &masks {
            InstanceMasks::Labels { labels, .. } if labels.len() != h * w => {
                return Err(Error::Shape {
                    location: String::new(),
                    argument: "masks",
                    expected: format!("[{h}, {w}] labels"),
                    actual: format!("{} elements", labels.len()),
                });
            }
            InstanceMasks::Probabilities { rows, cols, num_instances, .. } if *rows > h || *cols > w => {
                return Err(Error::Shape {
                    location: String::new(),
                    argument: "masks",
                    expected: format!("a grid of at most [{h}, {w}] cells"),
                    actual: format!("[{rows}, {cols}, {num_instances}]"),
                });
            }
            _ => {}
        }
        Ok(Self { camera, depth_m: Arc::new(depth_m), descriptors, masks, color: None })
    }

    /// This view with another descriptor map (e.g. a
    /// [projected](crate::projection::Projection::project_map) one), sharing
    /// the camera, depth, masks and colour.
    ///
    /// ```
    /// use d3fields_core::{Camera, DescriptorMap, InstanceMasks, Intrinsics, View};
    /// use nalgebra::Matrix4;
    /// let k = Intrinsics::new(4.0, 4.0, 1.5, 1.5, 4, 4).unwrap();
    /// let view = View::new(Camera::new(k, Matrix4::identity()).unwrap(), vec![1.0; 16],
    ///     DescriptorMap::new(2, 2, 3, vec![0.0; 12]).unwrap(), InstanceMasks::labels(vec![0; 16], 1).unwrap()).unwrap();
    /// let narrow = view.with_descriptor_map(DescriptorMap::new(1, 1, 1, vec![2.0]).unwrap()).unwrap();
    /// assert_eq!(narrow.descriptors().channels(), 1);
    /// assert_eq!(narrow.depth_m(), view.depth_m());
    /// ```
    pub fn with_descriptor_map(&self, descriptors: DescriptorMap) -> Result<Self> {
        let k = self.camera.intrinsics();
        check_descriptor_grid(&descriptors, k.height, k.width)?;
        Ok(Self {
            camera: self.camera.clone(),
            depth_m: Arc::clone(&self.depth_m),
            descriptors,
            masks: self.masks.clone(),
            color: self.color.clone(),
        })
    }

    /// This view with another `H × W` depth image (metres; e.g. a smoothed
    /// one, [`crate::depth_smoothing`]), sharing the camera, descriptors,
    /// masks and colour.
    pub fn with_depth_m(&self, depth_m: Vec<f32>) -> Result<Self> {
        check_depth_len(&self.camera, depth_m.len())?;
        Ok(Self { depth_m: Arc::new(depth_m), ..self.clone() })
    }

    /// Attaches an `H × W × 3` colour image, f32 RGB (any finite range; \[0, 1\]
    /// by convention).
    pub fn with_color(mut self, rgb: Vec<f32>) -> Result<Self> {
        let (h, w) = (self.camera.intrinsics().height, self.camera.intrinsics().width);
        if rgb.len() != h * w * 3 {
            return Err(Error::Shape {
                location: String::new(),
                argument: "color",
                expected: format!("[{h}, {w}, 3]"),
                actual: format!("{} elements", rgb.len()),
            });
        }
        if let Some(k) = rgb.iter().position(|v| !v.is_finite()) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "color",
                reason: format!("element {k} is not finite"),
            });
        }
        self.color = Some(Arc::new(rgb));
        Ok(self)
    }

    /// Stores the descriptor map as f16.
    pub fn with_f16_descriptors(mut self) -> Self {
        self.descriptors = self.descriptors.to_f16();
        self
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }
    /// The `H × W` depth image, metres.
    pub fn depth_m(&self) -> &[f32] {
        &self.depth_m
    }
    /// The descriptor map.
    pub fn descriptors(&self) -> &DescriptorMap {
        &self.descriptors
    }
    /// The instance masks.
    pub fn masks(&self) -> &InstanceMasks {
        &self.masks
    }
    /// The colour image, if any.
    pub fn color(&self) -> Option<&[f32]> {
        self.color.as_deref().map(Vec::as_slice)
    }
}

/// An error naming `depth` unless `len` is the camera's `H × W`.
fn check_depth_len(camera: &Camera, len: usize) -> Result<()> {
    let (h, w) = (camera.intrinsics().height, camera.intrinsics().width);
    if len == h * w {
        return Ok(());
    }
    Err(Error::Shape {
        location: String::new(),
        argument: "depth",
        expected: format!("[{h}, {w}]"),
        actual: format!("{len} elements"),
    })
}

/// A descriptor grid must have channels and tile (at most) the `h × w` image.
fn check_descriptor_grid(descriptors: &DescriptorMap, h: usize, w: usize) -> Result<()> {
    if descriptors.channels == 0 {
        return Err(Error::Shape {
            location: String::new(),
            argument: "descriptors",
            expected: "[h, w, C] with C ≥ 1".into(),
            actual: format!("[{}, {}, 0]", descriptors.rows, descriptors.cols),
        });
    }
    if descriptors.rows > h || descriptors.cols > w {
        return Err(Error::Shape {
            location: String::new(),
            argument: "descriptors",
            expected: format!("a grid of at most [{h}, {w}] cells"),
            actual: format!("[{}, {}, {}]", descriptors.rows, descriptors.cols, descriptors.channels),
        });
    }
    Ok(())
}

fn check_grid(argument: &'static str, rows: usize, cols: usize, channels: usize, len: usize) -> Result<()> {
    if rows == 0
        || cols == 0
        || channels == 0
        || rows.checked_mul(cols).and_then(|n| n.checked_mul(channels)) != Some(len)
    {
        return Err(Error::Shape {
            location: String::new(),
            argument,
            expected: format!(
                "[{rows}, {cols}, {channels}] with every size ≥ 1 ({} elements)",
                rows.saturating_mul(cols).saturating_mul(channels)
            ),
            actual: format!("{len} elements"),
        });
    }
    Ok(())
}
