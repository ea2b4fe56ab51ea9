//! The box the arm reaches, in the robot base frame: every decision lies in
//! it (a grasp up to `GRASP_SLACK_M` outside its `x`–`y` rectangle).

use super::super::params::RearrangeParams;
use crate::error::{Error, Result};

/// An axis-aligned box, robot base frame, metres: the pushes' start and end
/// points lie in its `x`–`y` rectangle and the pusher's height in its `z`
/// range; so do the places of a pick-and-place, and its grasps within
/// [`super::GRASP_SLACK_M`] of the rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorkspaceBox {
    /// The lower corner `[x, y, z]`, metres.
    pub min_m: [f64; 3],
    /// The upper corner `[x, y, z]`, metres.
    pub max_m: [f64; 3],
}

impl WorkspaceBox {
    /// The box between `min_m` and `max_m`; an error unless every corner
    /// coordinate is finite and each `min < max`.
    ///
    /// ```
    /// use d3fields::rearrange::WorkspaceBox;
    /// let reach = WorkspaceBox::new([-0.4, -0.3, 0.0], [0.2, 0.3, 0.3]).unwrap();
    /// assert!(reach.contains_xy([0.0, 0.0]) && !reach.contains_xy([0.5, 0.0]));
    /// assert!(WorkspaceBox::new([0.0, 0.0, 0.0], [0.0, 1.0, 1.0]).is_err());
    /// assert!(WorkspaceBox::new([f64::NAN, 0.0, 0.0], [1.0, 1.0, 1.0]).is_err());
    /// ```
    pub fn new(min_m: [f64; 3], max_m: [f64; 3]) -> Result<Self> {
        for (axis, (lo, hi)) in ["x", "y", "z"].iter().zip(min_m.iter().zip(&max_m)) {
            if !(lo.is_finite() && hi.is_finite()) {
                return Err(Error::InvalidArgument {
                    argument: "workspace",
                    reason: format!("the {axis} range [{lo}, {hi}] is not finite"),
                });
            }
            if lo >= hi {
                return Err(Error::InvalidArgument {
                    argument: "workspace",
                    reason: format!("the {axis} range [{lo}, {hi}] is empty: min must be below max"),
                });
            }
        }
        Ok(Self { min_m, max_m })
    }

    /// The simulator's box: the planner's push area of `params`, and
    /// pusher heights from the table to 30 cm.
    pub fn simulator(params: &RearrangeParams) -> Result<Self> {
        let [[x0, x1], [y0, y1]] = params.planner.push_area_m.map(|a| a.map(f64::from));
        Self::new([x0, y0, 0.0], [x1, y1, 0.3])
    }

    /// The simulator's box for pick-and-place: the places' box of `params`
    /// (`pick_place.reach_xy_m`, where the gripper reaches pointing down at
    /// carrying height), and TCP heights from the table to 50 cm.
    pub fn simulator_pick_place(params: &RearrangeParams) -> Result<Self> {
        let [[x0, x1], [y0, y1]] = params.pick_place.reach_xy_m.map(|a| a.map(f64::from));
        Self::new([x0, y0, 0.0], [x1, y1, 0.5])
    }

    /// Whether `[x, y]` lies in the box's `x`–`y` rectangle.
    pub fn contains_xy(&self, xy_m: [f64; 2]) -> bool {
        (self.min_m[0]..=self.max_m[0]).contains(&xy_m[0]) && (self.min_m[1]..=self.max_m[1]).contains(&xy_m[1])
    }

    /// The `x`–`y` rectangle as the planners take it, `[[x_min, x_max], [y_min, y_max]]`.
    pub(super) fn push_area_m(&self) -> [[f32; 2]; 2] {
        [[self.min_m[0] as f32, self.max_m[0] as f32], [self.min_m[1] as f32, self.max_m[1] as f32]]
    }
}
