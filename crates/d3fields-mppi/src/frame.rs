//! The frame the graph's planar vector features are expressed in.
//!
//! **[`GraphFrame::World`]** (the default): relative positions and the
//! pusher's displacement are given in world coordinates, and the network has
//! to learn from data (yaw augmentation) that a push turned about the table
//! normal gives a turned outcome.
//!
//! **[`GraphFrame::Push`]**: each scene's features are turned about `z` into
//! the frame of the step's push. With the pusher's planar displacement
//! `(Δp_x, Δp_y)` at heading `φ = atan2(Δp_y, Δp_x)`, every edge's relative
//! position `x_r − x_s` and the pusher nodes' displacement input are turned
//! by `R(−φ)`, so the pusher always moves along `+x`; a rod's pusher nodes
//! turn with the heading (a paddle's already do), and the network's decoded
//! rows are turned back by `R(φ)` (their `x, y` columns; `z` and, for the
//! planar rigid head, a root's turn are unchanged by a turn about `z`):
//!
//! `R(φ) = [[cos φ, −sin φ], [sin φ, cos φ]]`.
//!
//! Features are otherwise invariant to translation, so the network is then
//! exactly equivariant to rigid motions of the whole scene in the plane:
//! turning keypoints and push by `ψ` turns the predicted displacements by
//! `ψ`, whatever the weights. Its capacity goes to the pushes themselves,
//! not to their headings. A step without planar pusher motion
//! (`|Δp_xy| ≤ 1e-9` m) keeps `φ = 0`.
//!
//! A graph batch holds `(cos φ, sin φ)` per scene
//! ([`crate::graph::GraphBatch::scene_heading`]); an empty vector means every
//! scene is in the world frame. The functions below take a batch's
//! `scene_heading` and `scene_start` (the first node of each scene) as
//! slices, so this module does not depend on the graph's.

use crate::error::{Error, Result};

/// The frame of the graph's planar features (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum GraphFrame {
    /// World coordinates.
    #[default]
    World,
    /// Each step's push heading along `+x`.
    Push,
}

/// The heading `(cos φ, sin φ)` of the world frame.
pub(crate) const IDENTITY: [f32; 2] = [1.0, 0.0];

impl GraphFrame {
    /// The name stored in model files.
    pub fn name(self) -> &'static str {
        match self {
            GraphFrame::World => "world",
            GraphFrame::Push => "push",
        }
    }

    /// The frame called `name` ([`GraphFrame::name`]).
    ///
    /// ```
    /// use d3fields_mppi::GraphFrame;
    /// assert_eq!(GraphFrame::from_name("push"), Some(GraphFrame::Push));
    /// assert_eq!(GraphFrame::from_name(GraphFrame::World.name()), Some(GraphFrame::World));
    /// assert_eq!(GraphFrame::from_name("camera"), None);
    /// ```
    pub fn from_name(name: &str) -> Option<Self> {
        [GraphFrame::World, GraphFrame::Push].into_iter().find(|f| f.name() == name)
    }

    /// The frame's heading `(cos φ, sin φ)` for a step in which the pusher
    /// moves by `pusher_displacement`: `(1, 0)` in the world frame.
    ///
    /// ```
    /// use d3fields_mppi::GraphFrame;
    /// let [c, s] = GraphFrame::Push.heading([0.0, 0.02, 0.0]);
    /// assert!(c.abs() < 1e-7 && (s - 1.0).abs() < 1e-7);
    /// assert_eq!(GraphFrame::World.heading([0.0, 0.02, 0.0]), [1.0, 0.0]);
    /// ```
    pub fn heading(self, pusher_displacement: [f32; 3]) -> [f32; 2] {
        let [dx, dy, _] = pusher_displacement;
        let norm = f64::from(dx).hypot(f64::from(dy));
        match self {
            GraphFrame::Push if norm > 1e-9 => [(f64::from(dx) / norm) as f32, (f64::from(dy) / norm) as f32],
            _ => IDENTITY,
        }
    }
}

/// `R(φ) v` for the heading `cs = (cos φ, sin φ)`.
pub(crate) fn turn(v: [f32; 2], cs: [f32; 2]) -> [f32; 2] {
    [cs[0] * v[0] - cs[1] * v[1], cs[1] * v[0] + cs[0] * v[1]]
}

/// `R(−φ) v = R(φ)ᵀ v`.
pub(crate) fn turn_back(v: [f32; 2], cs: [f32; 2]) -> [f32; 2] {
    [cs[0] * v[0] + cs[1] * v[1], -cs[1] * v[0] + cs[0] * v[1]]
}

/// Which way [`turn_rows`] turns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Direction {
    /// From each scene's frame to the world, `R(φ)`.
    ToWorld,
    /// From the world into each scene's frame, `R(−φ)`.
    ToFrame,
}

/// Turns the `x, y` columns of each node's row (`N × 3`) by its scene's
/// heading; `headings` and `scene_start` (a batch's) have passed
/// [`check_frames`].
pub(crate) fn turn_rows(headings: &[[f32; 2]], scene_start: &[usize], rows: &mut [f32], direction: Direction) {
    for (s, &cs) in headings.iter().enumerate() {
        if cs == IDENTITY {
            continue;
        }
        for row in rows[scene_start[s] * 3..scene_start[s + 1] * 3].chunks_exact_mut(3) {
            let v = [row[0], row[1]];
            let t = match direction {
                Direction::ToWorld => turn(v, cs),
                Direction::ToFrame => turn_back(v, cs),
            };
            row[0] = t[0];
            row[1] = t[1];
        }
    }
}

/// The heading of node `i`'s scene; `headings` and `scene_start` have passed
/// [`check_frames`] and `i` is a node.
pub(crate) fn heading_of_node(headings: &[[f32; 2]], scene_start: &[usize], i: usize) -> [f32; 2] {
    if headings.is_empty() {
        return IDENTITY;
    }
    let s = scene_start.partition_point(|&start| start <= i).saturating_sub(1);
    headings.get(s).copied().unwrap_or(IDENTITY)
}

/// The headings are empty (all world) or one finite pair per scene, with
/// `scene_start` rising from 0 to the `n` nodes.
pub(crate) fn check_frames(headings: &[[f32; 2]], starts: &[usize], n: usize) -> Result<()> {
    if headings.is_empty() {
        return Ok(());
    }
    let bad = |reason: &str| Err(Error::InvalidParameter { name: "scene_heading", reason: reason.into() });
    if starts.len() != headings.len() + 1
        || starts.first() != Some(&0)
        || starts.last() != Some(&n)
        || starts.windows(2).any(|w| w[0] > w[1])
    {
        return bad("needs one heading per scene and scene_start rising from 0 to the number of nodes");
    }
    if headings.iter().flatten().any(|v| !v.is_finite()) {
        return bad("headings must be finite");
    }
    Ok(())
}
