//! Axis-aligned bounds of a scene, given or taken from the data.
//!
//! [`Bounds::from_views`] back-projects every valid depth reading of every
//! view within a depth range,
//!
//! ```text
//! x_world = T⁻¹ · ( (u − c_x)·z / f_x,  (v − c_y)·z / f_y,  z )      z = depth(u, v)
//! ```
//!
//! and returns their box grown by a margin on every side, so a lab's own
//! recording needs no hand-measured workspace. The margin should be at least
//! the truncation μ: the field is defined up to μ behind each reading.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::grid::Grid;
use crate::view::View;

/// An axis-aligned box `[min, max)` in the world frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Lower corner, metres.
    pub min_m: [f32; 3],
    /// Upper corner, metres.
    pub max_m: [f32; 3],
}

/// Parameters of [`Bounds::from_views`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundsParams {
    /// Readings nearer than this are ignored, metres.
    pub min_depth_m: f64,
    /// Readings farther than this are ignored, metres (+∞: none).
    pub max_depth_m: f64,
    /// Added on every side of the readings' box, metres.
    pub margin_m: f64,
}

impl Default for BoundsParams {
    /// No depth limits and a margin of the default truncation (0.02 m).
    fn default() -> Self {
        Self { min_depth_m: 0.0, max_depth_m: f64::INFINITY, margin_m: crate::FieldParams::default().mu }
    }
}

impl Bounds {
    /// The box `[min_m, max_m)`; every coordinate finite and `min < max`.
    ///
    /// ```
    /// use d3fields_core::Bounds;
    /// let b = Bounds::new([-0.4, -0.4, -0.2], [0.4, 0.3, 0.02]).unwrap();
    /// assert_eq!(b.grid(0.004).unwrap().dims, [200, 175, 55]);
    /// assert!(Bounds::new([0.0; 3], [0.0, 1.0, 1.0]).is_err());
    /// ```
    pub fn new(min_m: [f32; 3], max_m: [f32; 3]) -> Result<Self> {
        for a in 0..3 {
            if !(min_m[a].is_finite() && max_m[a].is_finite() && max_m[a] > min_m[a]) {
                return Err(Error::InvalidValue {
                    location: String::new(),
                    argument: "bounds",
                    reason: format!("axis {a}: need finite min < max, got [{}, {})", min_m[a], max_m[a]),
                });
            }
        }
        Ok(Self { min_m, max_m })
    }

    /// The box of the back-projected readings of `views` within the depth
    /// range, grown by `margin_m` on every side. An error if no view has a
    /// reading in range.
    ///
    /// ```
    /// use d3fields_core::{Bounds, BoundsParams};
    /// use d3fields_core::synthetic::w1_views;
    /// let views = w1_views(4, 0).unwrap();
    /// // W1's table is an endless plane at z = −0.15 m: cap the depth at 1.5 m.
    /// let params = BoundsParams { max_depth_m: 1.5, margin_m: 0.0, ..Default::default() };
    /// let b = Bounds::from_views(&views, &params).unwrap();
    /// // 1 mm of padding below the table; the tallest box's top is at z = −0.03 m.
    /// assert!((b.min_m[2] + 0.151).abs() < 1e-4 && (b.max_m[2] + 0.029).abs() < 1e-4);
    /// assert!(b.size_m()[0] > 1.0);
    /// ```
    pub fn from_views(views: &[View], params: &BoundsParams) -> Result<Self> {
        let BoundsParams { min_depth_m, max_depth_m, margin_m } = *params;
        crate::params::check_depth_range(min_depth_m, max_depth_m)?;
        if !(margin_m.is_finite() && margin_m >= 0.0) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "margin_m",
                reason: format!("must be finite and ≥ 0, got {margin_m}"),
            });
        }
        let boxes: Vec<Option<([f64; 3], [f64; 3])>> =
            views.par_iter().map(|v| readings_box(v, min_depth_m, max_depth_m)).collect();
        let mut acc: Option<([f64; 3], [f64; 3])> = None;
        for (lo, hi) in boxes.into_iter().flatten() {
            acc = Some(match acc {
                None => (lo, hi),
                Some((a, b)) => (std::array::from_fn(|k| a[k].min(lo[k])), std::array::from_fn(|k| b[k].max(hi[k]))),
            });
        }
        let (lo, hi) = acc.ok_or_else(|| Error::InvalidValue {
            location: String::new(),
            argument: "views",
            reason: format!(
                "no depth readings within [{min_depth_m}, {max_depth_m}] m in any of the {} views",
                views.len()
            ),
        })?;
        // At least 1 mm on every side, so a single flat wall still gives a box.
        let pad = margin_m.max(1e-3);
        let min_m = std::array::from_fn(|k| (lo[k] - pad) as f32);
        let max_m = std::array::from_fn(|k| (hi[k] + pad) as f32);
        Self::new(min_m, max_m)
    }

    /// The dense [`Grid`] of these bounds at `step` metres (capped at
    /// [`crate::grid::MAX_DENSE_NODES`] nodes).
    pub fn grid(&self, step_m: f32) -> Result<Grid> {
        Grid::new(self.min_m, self.max_m, step_m)
    }

    /// The lattice of these bounds at `step` metres, without the dense node
    /// cap (for [`crate::BlockGrid`]).
    pub fn lattice(&self, step_m: f32) -> Result<Grid> {
        Grid::lattice(self.min_m, self.max_m, step_m)
    }

    /// Size per axis, metres.
    pub fn size_m(&self) -> [f32; 3] {
        std::array::from_fn(|k| self.max_m[k] - self.min_m[k])
    }

    /// Whether `p` lies in `[min, max)`.
    pub fn contains(&self, p: [f32; 3]) -> bool {
        (0..3).all(|k| p[k] >= self.min_m[k] && p[k] < self.max_m[k])
    }
}

/// The box of one view's back-projected readings in `[min_depth, max_depth]`.
fn readings_box(view: &View, min_depth_m: f64, max_depth_m: f64) -> Option<([f64; 3], [f64; 3])> {
    let cam = view.camera();
    let width = cam.intrinsics().width;
    let to_world = cam.pixel_to_world();
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    let mut any = false;
    for (row, depths) in view.depth_m().chunks(width).enumerate() {
        for (col, &z) in depths.iter().enumerate() {
            if !crate::params::is_reading_in(z, min_depth_m, max_depth_m) {
                continue;
            }
            let p = to_world(col as f64, row as f64, f64::from(z));
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
            any = true;
        }
    }
    any.then_some((lo, hi))
}
