//! Goal-image correspondence (paper Eq. 7): where each keypoint's descriptor
//! appears in a 2D goal image.
//!
//! For goal descriptor cells `i` with centres `u_i` (goal-image pixels, see
//! [`crate::view`] for the tiling convention) and keypoint descriptors `f_j`:
//!
//! ```text
//! α_ij = ‖W_goal[u_i] − f_j‖₂
//! β_ij = softmax_i(−s · α_ij)
//! s_goal,j = Σ_i β_ij u_i
//! ```
//!
//! optionally restricted to the cells whose centre pixel carries a given
//! instance label in the goal's mask. The confidence of keypoint j is
//! `max_i β_ij`, and its spread `sqrt(Σ_i β_ij ‖u_i − s_goal,j‖²)` in pixels.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::field::accumulate::dot4;
use crate::simd::SimdLevel;
use crate::view::{DescriptorMap, DescriptorStorage};

/// A goal image's descriptor map, its image size and optional instance labels.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalImage {
    descriptors: DescriptorMap,
    width: usize,
    height: usize,
    labels: Option<Vec<u16>>,
}

impl GoalImage {
    /// A goal from an `h × w × C` descriptor map (f32) tiling a `width × height`
    /// image, with an optional `height × width` label image.
    ///
    /// ```
    /// use d3fields_core::{correspondence::GoalImage, DescriptorMap};
    /// let map = DescriptorMap::new(2, 2, 3, vec![0.0; 12]).unwrap();
    /// let goal = GoalImage::new(map, 28, 28, None).unwrap();
    /// assert_eq!(goal.cell_center_px(1, 1), [20.5, 20.5]);
    /// ```
    pub fn new(descriptors: DescriptorMap, width: usize, height: usize, labels: Option<Vec<u16>>) -> Result<Self> {
        for (argument, size) in [("width", width), ("height", height)] {
            if size == 0 {
                return Err(Error::InvalidValue {
                    location: String::new(),
                    argument,
                    reason: "the goal image must be at least 1 pixel".into(),
                });
            }
        }
        if width < descriptors.cols() || height < descriptors.rows() {
            return Err(Error::Shape {
                location: String::new(),
                argument: "descriptors",
                expected: format!("a grid of at most [{height}, {width}] cells"),
                actual: format!("[{}, {}, {}]", descriptors.rows(), descriptors.cols(), descriptors.channels()),
            });
        }
        if matches!(descriptors.storage(), DescriptorStorage::F16(_)) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "descriptors",
                reason: "goal descriptors must be stored as f32".into(),
            });
        }
        if let Some(l) = &labels
            && l.len() != width * height
        {
            return Err(Error::Shape {
                location: String::new(),
                argument: "labels",
                expected: format!("[{height}, {width}]"),
                actual: format!("{} elements", l.len()),
            });
        }
        Ok(Self { descriptors, width, height, labels })
    }

    /// The descriptor map.
    pub fn descriptors(&self) -> &DescriptorMap {
        &self.descriptors
    }

    /// The label image (`height × width`), if any.
    pub fn labels(&self) -> Option<&[u16]> {
        self.labels.as_deref()
    }

    /// The image's `(width, height)`, pixels.
    pub fn size_px(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Pixel coordinates of cell `(i, j)`'s centre.
    pub fn cell_center_px(&self, i: usize, j: usize) -> [f32; 2] {
        [
            ((j as f64 + 0.5) * self.width as f64 / self.descriptors.cols() as f64 - 0.5) as f32,
            ((i as f64 + 0.5) * self.height as f64 / self.descriptors.rows() as f64 - 0.5) as f32,
        ]
    }

    /// Width of one cell in pixels (the patch width).
    pub fn cell_width_px(&self) -> f32 {
        self.width as f32 / self.descriptors.cols() as f32
    }

    /// The label at cell `(i, j)`'s centre pixel (nearest), if there are labels.
    fn cell_label(&self, i: usize, j: usize) -> Option<u16> {
        let [u, v] = self.cell_center_px(i, j);
        let (pu, pv) =
            (((u + 0.5).floor() as usize).min(self.width - 1), ((v + 0.5).floor() as usize).min(self.height - 1));
        self.labels.as_ref().map(|l| l[pv * self.width + pu])
    }
}

/// Parameters of [`goal_correspondence`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorrespondenceParams {
    /// Softmax sharpness s, per unit of descriptor distance.
    pub scale: f32,
    /// Restrict to goal cells labelled with this instance.
    pub instance: Option<u16>,
}

impl Default for CorrespondenceParams {
    fn default() -> Self {
        Self { scale: 10.0, instance: None }
    }
}

/// Goal-image points of the keypoints.
#[derive(Debug, Clone, PartialEq)]
pub struct Correspondence {
    /// `s_goal,j`, goal-image pixels.
    pub points_px: Vec<[f32; 2]>,
    /// `max_i β_ij`.
    pub confidence: Vec<f32>,
    /// `sqrt(Σ_i β_ij ‖u_i − s_goal,j‖²)`, pixels.
    pub spread_px: Vec<f32>,
}

/// Eq. 7 for `n` keypoints with `n × C` descriptors.
pub fn goal_correspondence(
    goal: &GoalImage,
    keypoint_descriptors: &[f32],
    params: &CorrespondenceParams,
) -> Result<Correspondence> {
    let map = &goal.descriptors;
    let c = map.channels();
    if keypoint_descriptors.is_empty() || !keypoint_descriptors.len().is_multiple_of(c) {
        return Err(Error::Shape {
            location: String::new(),
            argument: "keypoint_descriptors",
            expected: format!("[n, {c}] with n ≥ 1"),
            actual: format!("{} elements", keypoint_descriptors.len()),
        });
    }
    if let Some(k) = keypoint_descriptors.iter().position(|v| !v.is_finite()) {
        return Err(Error::InvalidValue {
            location: format!("keypoint {}: ", k / c),
            argument: "keypoint_descriptors",
            reason: format!("channel {} is {}, not finite", k % c, keypoint_descriptors[k]),
        });
    }
    if !(params.scale.is_finite() && params.scale > 0.0) {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "scale",
            reason: format!("must be positive and finite, got {}", params.scale),
        });
    }
    let DescriptorStorage::F32(data) = map.storage() else {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "descriptors",
            reason: "goal descriptors must be stored as f32".into(),
        });
    };
    let cells: Vec<(usize, [f32; 2])> = (0..map.rows())
        .flat_map(|i| (0..map.cols()).map(move |j| (i, j)))
        .filter(|&(i, j)| params.instance.is_none() || goal.cell_label(i, j) == params.instance)
        .map(|(i, j)| (i * map.cols() + j, goal.cell_center_px(i, j)))
        .collect();
    if cells.is_empty() {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "instance",
            reason: format!("no goal cell carries instance {:?}", params.instance),
        });
    }
    let simd = SimdLevel::detect();
    let sq = |v: &[f32]| v.iter().map(|x| x * x).sum::<f32>();
    let cell_norms: Vec<f32> = cells.iter().map(|&(k, _)| sq(&data[k * c..(k + 1) * c])).collect();
    let cells = &cells;
    // Four keypoints at a time share the loads of each goal cell.
    let results: Vec<([f32; 2], f32, f32)> = keypoint_descriptors
        .par_chunks(4 * c)
        .flat_map_iter(|group| {
            let m = group.len() / c;
            let rows: [&[f32]; 4] = std::array::from_fn(|q| &group[q.min(m - 1) * c..(q.min(m - 1) + 1) * c]);
            let norms = rows.map(sq);
            let mut alpha = vec![[0.0f32; 4]; cells.len()];
            for ((&(k, _), a), &cn) in cells.iter().zip(alpha.iter_mut()).zip(&cell_norms) {
                let dots = dot4(simd, &data[k * c..(k + 1) * c], rows);
                *a = std::array::from_fn(|q| (cn + norms[q] - 2.0 * dots[q]).max(0.0).sqrt());
            }
            (0..m).map(|q| softmax_point(cells, alpha.iter().map(|a| a[q]), params.scale)).collect::<Vec<_>>()
        })
        .collect();
    Ok(Correspondence {
        points_px: results.iter().map(|r| r.0).collect(),
        confidence: results.iter().map(|r| r.1).collect(),
        spread_px: results.iter().map(|r| r.2).collect(),
    })
}

/// `(Σ β u, max β, spread)` for `β = softmax(−s α)`, stabilised by `min α`.
fn softmax_point(
    cells: &[(usize, [f32; 2])],
    alpha: impl Iterator<Item = f32> + Clone,
    scale: f32,
) -> ([f32; 2], f32, f32) {
    let a_min = alpha.clone().fold(f32::INFINITY, f32::min);
    let (mut z, mut su, mut sv, mut wmax) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let weights: Vec<f64> = alpha.map(|a| (-(scale as f64) * (a - a_min) as f64).exp()).collect();
    for (w, (_, uv)) in weights.iter().zip(cells) {
        z += w;
        su += w * uv[0] as f64;
        sv += w * uv[1] as f64;
        wmax = wmax.max(*w);
    }
    let (u, v) = (su / z, sv / z);
    let spread = weights
        .iter()
        .zip(cells)
        .map(|(w, (_, uv))| w * ((uv[0] as f64 - u).powi(2) + (uv[1] as f64 - v).powi(2)))
        .sum::<f64>()
        / z;
    ([u as f32, v as f32], (wmax / z) as f32, spread.sqrt() as f32)
}
