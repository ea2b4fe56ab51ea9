//! The two pushers of the data sets: the Gen3's round rod for objects and the
//! debris task's paddle.

use d3fields_mppi::PusherShape;
use sim_rapier::{Category, GEN3_PUSHER_RADIUS_M};

use crate::rearrange::{DEBRIS_PUSHER_RADIUS_M, DEBRIS_PUSHER_WIDTH_M};

/// The pusher a data set is recorded with.
///
/// Both are a rod of radius `r` swept along a segment of half-length `h`
/// across the push (a stadium in plan view): `h = 0` for the round rod,
/// `h = w/2 − r` for the paddle of width `w`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PusherKind {
    /// The simulator URDF's round rod ([`GEN3_PUSHER_RADIUS_M`]), for the objects.
    Rod,
    /// The debris task's paddle: [`DEBRIS_PUSHER_WIDTH_M`] wide,
    /// `2 ·` [`DEBRIS_PUSHER_RADIUS_M`] thick, held across the push.
    Paddle,
}

impl PusherKind {
    /// The pusher a scene of `category` is pushed with: the paddle for
    /// [`Category::Debris`], the rod for every object.
    ///
    /// ```
    /// use d3fields::push_data::PusherKind;
    /// use d3fields::sim::Category;
    /// assert_eq!(PusherKind::for_category(Category::Debris), PusherKind::Paddle);
    /// assert_eq!(PusherKind::for_category(Category::Mug), PusherKind::Rod);
    /// ```
    pub fn for_category(category: Category) -> Self {
        if category == Category::Debris { Self::Paddle } else { Self::Rod }
    }

    /// The rod's radius `r` (m): the URDF's for the rod, the paddle's half thickness.
    pub fn radius_m(self) -> f64 {
        match self {
            Self::Rod => GEN3_PUSHER_RADIUS_M,
            Self::Paddle => DEBRIS_PUSHER_RADIUS_M,
        }
    }

    /// The paddle's width `w` (m), 0 for the round rod.
    pub fn width_m(self) -> f64 {
        match self {
            Self::Rod => 0.0,
            Self::Paddle => DEBRIS_PUSHER_WIDTH_M,
        }
    }

    /// Half the length of the paddle's centre line, `h = max(w/2 − r, 0)` (m),
    /// 0 for the rod (`PusherShape::paddle_half_width` in f64: the pushes of
    /// both shipped models were drawn with these f64 dimensions).
    pub fn half_width_m(self) -> f64 {
        (0.5 * self.width_m() - self.radius_m()).max(0.0)
    }

    /// The pusher's shape in the dynamics graph: the rod's circle (8 nodes,
    /// 0.8 cm apart), or the paddle's outline (20 nodes, about 1.3 cm apart).
    pub fn graph_shape(self) -> PusherShape {
        match self {
            Self::Rod => PusherShape::rod(GEN3_PUSHER_RADIUS_M as f32, 8),
            Self::Paddle => PusherShape::paddle(DEBRIS_PUSHER_RADIUS_M as f32, DEBRIS_PUSHER_WIDTH_M as f32, 20),
        }
    }
}

/// How far ahead of the pusher's centre its front reaches at lateral offset
/// `lateral_m` from the push line (m), for a rod of radius `r` round a segment
/// of half-length `h` across the push: with `e = max(|lateral| − h, 0)`,
/// `√(r² − e²)` when `e < r`, `None` when the offset passes beside it.
pub(crate) fn front_reach_m(lateral_m: f64, radius_m: f64, half_width_m: f64) -> Option<f64> {
    let e = (lateral_m.abs() - half_width_m).max(0.0);
    (e < radius_m).then(|| (radius_m * radius_m - e * e).sqrt())
}
