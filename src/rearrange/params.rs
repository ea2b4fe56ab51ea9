//! The settings of one rearrangement: [`RearrangeParams`] (with the debris
//! task's own settings in [`DebrisParams`]) and the dynamics the planner
//! rolls pushes out with ([`DynamicsChoice`]).

use d3fields_core::FieldParams;
use d3fields_core::association::AssociationParams;
use d3fields_core::correspondence::CorrespondenceParams;
use d3fields_core::keypoints::KeypointParams;
use d3fields_core::tracking::TrackerParams;
use d3fields_mppi::{PropNet, RigidProjection};
use sim_rapier::{PickPlaceParams, PushParams, RenderParams, SegmenterIds};

use super::planar_fit::RobustGoal;
use super::planner::PlannerParams;
use super::task::PICK_PLACE_WORKSPACE_M;
use crate::error::{Error, Result};

/// Which dynamics the planner rolls pushes out with.
#[derive(Debug, Clone, Default)]
pub enum DynamicsChoice {
    /// The learned propagation network (the shipped model when `None`).
    #[default]
    Learned,
    /// A given network.
    Network(Box<PropNet>),
    /// The oracle: copies of the simulator ([`super::SimDynamics`]).
    Simulator,
}

impl DynamicsChoice {
    /// `gnn` or `sim`, as the command line spells it.
    pub fn name(&self) -> &'static str {
        match self {
            DynamicsChoice::Learned | DynamicsChoice::Network(_) => "gnn",
            DynamicsChoice::Simulator => "sim",
        }
    }
}

impl std::str::FromStr for DynamicsChoice {
    type Err = Error;
    /// `gnn` (the shipped model) or `sim` (the oracle).
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "gnn" => Ok(DynamicsChoice::Learned),
            "sim" => Ok(DynamicsChoice::Simulator),
            other => Err(Error::InvalidArgument {
                argument: "dynamics",
                reason: format!("expected \"gnn\" or \"sim\", got {other:?}"),
            }),
        }
    }
}

/// Finer pushes near the goal (issue 39): when what is left of the goal
/// cost above its floor is at most `within_px` RMS, `c − c_floor ≤
/// within_px²`, the planner searches with its noise `σ · sigma_scale`.
/// There the learned model's own error (7–9 mm median after a 10 cm push)
/// is as large as what is left, and the full σ mostly samples pushes that
/// overshoot. (A shorter longest push was measured too and dropped:
/// clipped proposals stop short of the object, and the contact check
/// rejects them; `docs/every_push.md`.)
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FinePushes {
    /// The RMS error above the floor below which pushes are fine, pixels
    /// (0: never).
    pub within_px: f32,
    /// The factor on the planner's noise σ.
    pub sigma_scale: f32,
}

impl Default for FinePushes {
    fn default() -> Self {
        Self { within_px: 16.0, sigma_scale: 0.5 }
    }
}

impl FinePushes {
    /// Whether a goal cost `cost` over a floor `floor` (pixels²) is near
    /// enough to the goal for fine pushes.
    ///
    /// ```
    /// let fine = d3fields::rearrange::FinePushes::default();
    /// assert!(fine.applies(300.0, 100.0) && !fine.applies(400.0, 100.0));
    /// ```
    pub fn applies(&self, cost: f32, floor: f32) -> bool {
        cost - floor.max(0.0) <= self.within_px * self.within_px
    }
}

/// Settings of one rearrangement.
#[derive(Debug, Clone)]
pub struct RearrangeParams {
    /// The dynamics the planner uses.
    pub dynamics: DynamicsChoice,
    /// At most this many pushes.
    pub push_budget: usize,
    /// Stop when the goal cost's RMS error is below this, pixels.
    pub stop_rms_px: f32,
    /// Stop, too, when the goal cost is within this RMS error of the floor
    /// that perception leaves (`c − c_floor ≤ floor_margin_px²`,
    /// `goal_floor.rs`), pixels: about the tracker's own error seen from
    /// the goal camera (5 mm at 0.75 m is 4 px).
    pub floor_margin_px: f32,
    /// Finer pushes near the goal ([`FinePushes`]).
    pub fine: FinePushes,
    /// A planned push whose pusher would overlap no object's footprint by at
    /// least this much is not executed but planned again (a rejected plan;
    /// `contact.rs`), metres. Negative turns the check off.
    pub min_contact_m: f32,
    /// Plans rejected for no contact allowed in a row before stopping
    /// ([`super::StopReason::NoImprovement`]). A rejection widens the next
    /// search as a stall does, but does not spend [`Self::patience`].
    pub contact_replans: usize,
    /// Stop when the best push is predicted to lower the cost by less than
    /// this fraction.
    pub min_improvement: f32,
    /// Re-plans (with `σ` widened by one more multiple each time) allowed
    /// after a plan predicted too little improvement, before stopping.
    pub patience: usize,
    /// Stop when this many executed pushes in a row have not lowered the
    /// measured goal cost (from the tracked keypoints) below `1 −
    /// min_improvement` times the lowest one so far: the model keeps
    /// promising what the scene does not do. 0 = never; objects only (the
    /// debris loop stops on predictions). Default 3.
    pub no_progress_pushes: usize,
    /// During a push, the keypoints are tracked every this much pusher
    /// travel, metres.
    pub track_every_m: f64,
    /// After a push, an object whose tracked keypoints lie on its observed
    /// surface (valid, `|d| < 1 cm`, its label) less often than this
    /// fraction is re-detected: fresh keypoints, matched to the goal again.
    /// 0 turns re-detection off.
    pub redetect_below: f32,
    /// Whether the learned model's predictions are projected onto rigid
    /// motions per object (default: yes; every task object is rigid).
    pub rigid_projection: RigidProjection,
    /// Success threshold of the ground-truth mean keypoint error, metres.
    pub success_m: f64,
    /// The planner.
    pub planner: PlannerParams,
    /// Rendering of the corner views and the goal images.
    pub render: RenderParams,
    /// The field.
    pub field: FieldParams,
    /// Keypoint sampling (the seed is offset by the object index).
    pub keypoints: KeypointParams,
    /// Tracking.
    pub tracker: TrackerParams,
    /// Goal correspondence (the instance is set per object).
    pub correspondence: CorrespondenceParams,
    /// Weight each object's goal matches by their agreement with its rigid
    /// motion (an M-estimator, [`RobustGoal`]); `None` (the default): Eq. 7's
    /// weights alone.
    pub robust_goal: Option<RobustGoal>,
    /// The arm's push skill.
    pub push: PushParams,
    /// The region keypoints are sampled in, `(min, max)` corners, world, metres.
    pub keypoint_bounds_m: ([f32; 3], [f32; 3]),
    /// The debris task's own settings.
    pub debris: DebrisParams,
    /// Instance ids as a per-view segmenter gives them (`None`: the
    /// simulator's, the same in every view and frame); the loop then
    /// associates them across views and keeps them across frames
    /// (`rearrange/perception.rs`).
    pub segmenter: Option<SegmenterIds>,
    /// The instance association across views (with `segmenter`).
    pub association: AssociationParams,
    /// The pick-and-place tasks' own settings.
    pub pick_place: PickPlaceTaskParams,
}

impl RearrangeParams {
    /// An error unless the push budget, the MPPI samples and iterations are
    /// each at least 1 (0 samples or iterations would skip MPPI without a
    /// word: the best proposal only).
    pub(super) fn check_counts(&self) -> Result<()> {
        for (argument, n) in [
            ("push_budget", self.push_budget),
            ("samples", self.planner.samples),
            ("iterations", self.planner.iterations),
        ] {
            if n == 0 {
                return Err(Error::InvalidArgument { argument, reason: "must be at least 1".into() });
            }
        }
        Ok(())
    }

    /// Whether a goal cost (pixels², mean over keypoints) has reached the
    /// goal, given the floor perception leaves (`floor`, pixels²; see
    /// `goal_floor.rs`): its RMS error is at most [`Self::stop_rms_px`], or
    /// what is left above the floor is at most [`Self::floor_margin_px`]²,
    /// `c − c_floor ≤ floor_margin_px²`.
    pub(super) fn goal_reached(&self, cost: f32, floor: f32) -> bool {
        cost <= self.stop_rms_px * self.stop_rms_px
            || cost - floor.max(0.0) <= self.floor_margin_px * self.floor_margin_px
    }

    /// These settings planning with `dynamics`; the oracle, whose every
    /// rollout is a full simulated push, also gets
    /// [`PlannerParams::for_simulator`].
    ///
    /// ```
    /// use d3fields::rearrange::{DynamicsChoice, RearrangeParams};
    /// let p = RearrangeParams::default().with_dynamics("sim".parse().unwrap());
    /// assert_eq!((p.dynamics.name(), p.planner.samples), ("sim", 8));
    /// ```
    pub fn with_dynamics(self, dynamics: DynamicsChoice) -> Self {
        let planner =
            if matches!(dynamics, DynamicsChoice::Simulator) { self.planner.for_simulator() } else { self.planner };
        Self { dynamics, planner, ..self }
    }
}

impl Default for RearrangeParams {
    fn default() -> Self {
        Self {
            dynamics: DynamicsChoice::Learned,
            push_budget: 15,
            stop_rms_px: 8.0,
            floor_margin_px: 6.0,
            fine: FinePushes::default(),
            min_contact_m: 0.003,
            contact_replans: 4,
            min_improvement: 0.01,
            patience: 2,
            no_progress_pushes: 3,
            track_every_m: 0.01,
            redetect_below: 0.5,
            rigid_projection: RigidProjection::PerInstance,
            success_m: 0.02,
            planner: PlannerParams::default(),
            render: RenderParams::default(),
            field: FieldParams::default(),
            keypoints: KeypointParams::default(),
            tracker: TrackerParams::default(),
            correspondence: CorrespondenceParams { scale: 20.0, ..CorrespondenceParams::default() },
            robust_goal: None,
            push: PushParams::default(),
            keypoint_bounds_m: ([-0.45, -0.38, 0.0], [0.42, 0.38, 0.2]),
            debris: DebrisParams::default(),
            segmenter: None,
            association: AssociationParams::default(),
            pick_place: PickPlaceTaskParams::default(),
        }
    }
}

/// Settings of the debris task only ([`RearrangeParams::debris`]).
///
/// ```
/// use d3fields::rearrange::{DebrisParams, RearrangeParams};
/// let p = RearrangeParams { debris: DebrisParams { anchors: 6, ..DebrisParams::default() }, ..RearrangeParams::default() };
/// assert_eq!((p.debris.anchors, p.debris.success_fraction), (6, 0.8));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct DebrisParams {
    /// The pusher's bottom height above the table, metres (below the 6 mm
    /// pieces' tops; [`RearrangeParams::push`]'s `tip_height_m` is for
    /// objects).
    pub tip_height_m: f64,
    /// Success when at least this fraction of the pieces lies in the goal
    /// region (ground truth).
    pub success_fraction: f64,
    /// Proposal sweeps start at up to this many outlying keypoints.
    pub anchors: usize,
    /// The region cost's margin, pixels of the reference camera
    /// ([`d3fields_core::goal_region::GoalRegion::with_margin_px`]): the plan
    /// aims at the region eroded by this much, so pieces end inside, not on
    /// the border (12 px = 1.5 cm on the table).
    pub margin_px: f32,
    /// The longest push, metres (replaces `planner.max_push_m`: a sweep
    /// crosses the patch and the region).
    pub max_push_m: f32,
}

impl Default for DebrisParams {
    fn default() -> Self {
        Self { tip_height_m: 0.003, success_fraction: 0.8, anchors: 12, margin_px: 12.0, max_push_m: 0.3 }
    }
}

/// Settings of the pick-and-place tasks only ([`RearrangeParams::pick_place`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PickPlaceTaskParams {
    /// The arm's pick-and-place skill.
    pub skill: PickPlaceParams,
    /// At most this many pick-and-places (replaces `push_budget`).
    pub budget: usize,
    /// An object is left alone once its own goal cost's RMS error is below
    /// this, pixels.
    pub done_rms_px: f32,
    /// The TCP closes this far below the object's top keypoint, metres.
    pub grasp_depth_m: f64,
    /// The object is let go this far above where its support would hold it, metres.
    pub release_clearance_m: f64,
    /// A planned place that moves none of the object's keypoints this far
    /// on the table (its shift and its turn together), or whose gripper
    /// moves less than this and turns less than `min_turn_rad`, is not
    /// executed: the object is where the plan wants it (issue 39: "no place
    /// within 1 cm of where the object already is"), metres.
    pub min_move_m: f64,
    /// See `min_move_m`, radians.
    pub min_turn_rad: f64,
    /// Samples per MPPI iteration over the place pose.
    pub samples: usize,
    /// MPPI iterations over the place pose.
    pub iterations: usize,
    /// Noise of the place pose `(x, y, yaw)`: metres, metres, radians.
    pub sigma: [f32; 3],
    /// A place whose support under the footprint varies by more than this
    /// (the object would rest on another, tilted) is penalised, metres.
    pub max_support_step_m: f32,
    /// Success for mugs: upright within this angle, radians.
    pub upright_within_rad: f64,
    /// The gripper's stroke (its widest opening), metres: a pick-and-place
    /// decision's opening is at most this.
    pub stroke_m: f64,
    /// The box `[[x0, x1], [y0, y1]]` the place TCP must stay in (where the
    /// gripper reaches pointing down at carrying height), world, metres; by
    /// default the box the tasks draw object centres in,
    /// [`PICK_PLACE_WORKSPACE_M`](super::PICK_PLACE_WORKSPACE_M).
    pub reach_xy_m: [[f32; 2]; 2],
}

impl Default for PickPlaceTaskParams {
    fn default() -> Self {
        Self {
            skill: PickPlaceParams::default(),
            budget: 6,
            done_rms_px: 6.0,
            grasp_depth_m: 0.025,
            release_clearance_m: 0.004,
            min_move_m: 0.01,
            min_turn_rad: 0.05,
            samples: 256,
            iterations: 6,
            sigma: [0.03, 0.03, 0.4],
            max_support_step_m: 0.012,
            upright_within_rad: 15f64.to_radians(),
            stroke_m: sim_rapier::GripperGeometry::default().max_opening_m,
            reach_xy_m: PICK_PLACE_WORKSPACE_M.map(|axis| axis.map(|v| v as f32)),
        }
    }
}
