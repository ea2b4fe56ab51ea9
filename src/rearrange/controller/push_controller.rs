//! The rearrangement loop as a controller (paper Sec. 3.4, Fig. 2c) that
//! needs no simulator: given a frame's views it answers what the robot
//! should do now.
//!
//! 1. First call: build the field of the views, sample keypoints on every
//!    object, match them to the goal images (Eq. 7) and build the
//!    reference-camera cost (Eq. 8); with several instances of a class, the
//!    objects are assigned to goal instances first.
//! 2. Every call: plan one push through the dynamics ([`plan_push`]), judged
//!    by the loop's shared steps ([`LoopState`]): stalls re-plan wider, the
//!    goal, the budget and pushes that make no measured progress stop it.
//! 3. The next call brings the report of that push and the views streamed
//!    during it: the keypoints are tracked through them, and a track whose
//!    keypoints left their object's observed surface is re-detected and
//!    matched to the goal again.
//!
//! The controller never sees ground truth: judging success belongs to
//! whoever runs the robot ([`super::super::run_episode`] does it for the
//! simulator).

use d3fields_core::keypoints::{KeypointParams, Keypoints, sample_keypoints};
use d3fields_core::tracking::Tracker;
use d3fields_core::{Field, View};
use d3fields_mppi::{PropNet, PushDynamics, RolloutParams};

use super::super::contact::{Footprints, Pusher};
use super::super::goal::{Goal, GoalView, goal_cost};
use super::super::goal_assignment::{GoalInstance, GoalPlan, goal_instances};
use super::super::goal_floor::cost_floor;
use super::super::model::object_network;
use super::super::oracle::SimDynamics;
use super::super::params::RearrangeParams;
use super::super::perception::{Perception, on_instance_fraction};
use super::super::planner::{PlannedPush, PlannerParams, plan_push, proposals};
use super::super::report::StopReason;
use super::super::step::{LoopState, Next, Pushed, moved_m};
use super::super::task::Skill;
use super::decision::{Decision, awaiting_report, not_observed};
use super::history::{ControllerStep, Observed};
use super::keypoint_sets::{object_of_keypoints, tracked_points};
use super::observation::{CameraView, Ids, Observation, Outcome, check_views, match_report};
use super::pick_place_controller::{PlaceLoop, placed_in};
use super::workspace::WorkspaceBox;
use crate::error::{Error, Result};

/// The goal: goal images and the class of each goal object.
#[derive(Debug, Clone)]
pub struct ControllerGoal {
    /// The goal images, each with the camera it is seen from; `objects`
    /// pairs a goal label with a goal object (an index into `classes`).
    pub views: Vec<GoalView>,
    /// Per goal object, its class (category code). With [`Ids::Consistent`]
    /// goal object `k − 1` is the views' id `k`; with [`Ids::PerView`] the
    /// scene's objects are assigned to the goal objects of their class.
    pub classes: Vec<u32>,
}

/// How a controller is built besides its goal.
#[derive(Debug, Clone)]
pub struct ControllerSettings {
    /// The loop, the planner, the field, the tracker and the dynamics (the
    /// simulator-only fields — rendering, ground-truth success, segmenter
    /// simulation — are not read). The planner's push area is the
    /// workspace's.
    pub params: RearrangeParams,
    /// How the views' instance ids are read.
    pub ids: Ids,
    /// The box the arm reaches (robot base frame).
    pub workspace: WorkspaceBox,
    /// How the arm moves the objects: pushes with the pusher of
    /// `params.planner` at `params.push.tip_height_m`, or pick-and-place
    /// with the gripper of `params.pick_place` (its stroke, its place box
    /// the workspace's).
    pub skill: Skill,
}

/// The oracle dynamics for keypoints on loop objects `object_of` (a
/// simulator hands one in, see [`Controller::decide`]).
pub type Oracle<'a> = &'a dyn Fn(&[usize]) -> Result<SimDynamics>;

/// The rearrangement loop as a controller (see the module documentation).
pub struct Controller {
    settings: ControllerSettings,
    goal_views: Vec<GoalView>,
    /// The goal images' descriptor channel count, which every view must have.
    goal_channels: usize,
    goal_classes: Vec<u32>,
    instances: Vec<GoalInstance>,
    net: Option<PropNet>,
    tracking: Option<Tracking>,
    loop_state: LoopState,
    pending: Option<PlannedPush>,
    next_id: u64,
    stopped: Option<StopReason>,
    history: Vec<ControllerStep>,
    redetections: usize,
    /// The pick-and-place loop, which answers instead when the skill is
    /// [`Skill::PickPlace`].
    places: PlaceLoop,
}

/// What the loop keeps of the objects between calls.
struct Tracking {
    perception: Perception,
    tracker: Tracker,
    /// Each object's keypoints (as last tracked or re-detected).
    keypoints: Vec<Keypoints>,
    goal: Goal,
    /// For each keypoint of `state`, its object's index.
    object_of: Vec<usize>,
    /// The tracked keypoints, flattened `N × 3`, base frame, metres.
    state: Vec<f32>,
    /// The learned dynamics over `object_of` (`None`: the oracle).
    learned: Option<PushDynamics>,
    /// The field of the last frame taken in.
    last_field: Field,
}

impl Controller {
    /// A controller for `goal`. The planner's push area (or, for
    /// pick-and-place, the places' box) becomes the workspace's `x`–`y`
    /// rectangle; the pusher's height must lie in its `z` range, and the
    /// goal images must share one descriptor channel count.
    pub fn new(goal: ControllerGoal, mut settings: ControllerSettings) -> Result<Self> {
        let params = &settings.params;
        params.check_counts()?;
        let [.., z0] = settings.workspace.min_m;
        let [.., z1] = settings.workspace.max_m;
        let h = params.push.tip_height_m;
        if settings.skill == Skill::Push && !(z0..=z1).contains(&h) {
            return Err(Error::InvalidArgument {
                argument: "workspace",
                reason: format!("the pusher's height {h} m lies outside the box's z range [{z0}, {z1}] m"),
            });
        }
        let channels = goal_channels(&goal.views)?;
        for (v, view) in goal.views.iter().enumerate() {
            if let Some(&(label, object)) = view.objects.iter().find(|(_, o)| *o >= goal.classes.len()) {
                return Err(Error::InvalidArgument {
                    argument: "classes",
                    reason: format!(
                        "goal view {v} names goal object {object} for label {label}, but there are {} classes",
                        goal.classes.len()
                    ),
                });
            }
        }
        let net = match settings.skill {
            Skill::Push => {
                settings.params.planner.push_area_m = settings.workspace.push_area_m();
                object_network(&settings.params.dynamics)?
            }
            Skill::PickPlace => {
                placed_in(&mut settings.params.pick_place, &settings.workspace);
                None
            }
        };
        let instances = goal_instances(&goal.views, &goal.classes);
        Ok(Self {
            settings,
            goal_views: goal.views,
            goal_channels: channels,
            goal_classes: goal.classes,
            instances,
            net,
            tracking: None,
            loop_state: LoopState::new(0.0, 0.0),
            pending: None,
            next_id: 0,
            stopped: None,
            history: Vec::new(),
            redetections: 0,
            places: PlaceLoop::new(),
        })
    }

    /// What the robot should do now, after `observation`
    /// ([`Self::observe`], then [`Self::decide`] without an oracle).
    pub fn act(&mut self, observation: Observation) -> Result<Decision> {
        self.observe(observation)?;
        self.decide(None)
    }

    /// Takes in an observation (its images move into the field, uncopied):
    /// on the first call, the objects, their keypoints and the goal; on
    /// later calls, the report of the last decision and the views during
    /// and after it.
    pub fn observe(&mut self, observation: Observation) -> Result<Observed> {
        let channels = self.goal_channels;
        check_views("views", &observation.views, channels)?;
        for (k, during) in observation.during.iter().enumerate() {
            check_views(if k == 0 { "during" } else { "during (later frames)" }, during, channels)?;
        }
        if let Some(report) = observation.last
            && let Outcome::Unreachable { at_m } = report.outcome
            && !at_m.iter().all(|c| c.is_finite())
        {
            return Err(Error::InvalidArgument {
                argument: "last",
                reason: format!("the unreachable point {at_m:?} is not finite"),
            });
        }
        if self.settings.skill == Skill::PickPlace {
            let goal = (self.goal_views.as_slice(), self.instances.as_slice(), self.goal_classes.as_slice());
            return self.places.observe(observation, goal, self.settings.ids, &self.settings.params);
        }
        let Some(tracking) = self.tracking.as_mut() else {
            if let Some(report) = observation.last {
                return Err(Error::InvalidArgument {
                    argument: "last",
                    reason: format!("a report for decision {}, but no decision was made yet", report.decision),
                });
            }
            return self.first(observation.views);
        };
        let pending_id = self.pending.as_ref().map(|_| self.next_id - 1);
        let Some(report) = match_report(pending_id, observation.last)? else {
            let (labels, tracked, _) = tracking.follow(observation.views, &self.settings.params, None)?;
            return Ok(Observed { labels, tracked_in_world: tracked, step: None });
        };
        let Some(planned) = self.pending.take() else {
            return Err(Error::InvalidArgument { argument: "last", reason: "no decision awaits a report".into() });
        };
        let params = &self.settings.params;
        let u = planned.push;
        let executed = match report.outcome {
            Outcome::Executed => true,
            Outcome::GraspMissed | Outcome::Dropped => {
                self.pending = Some(planned);
                return Err(Error::InvalidArgument {
                    argument: "last",
                    reason: format!(
                        "decision {} was a push: it cannot miss a grasp or drop an object (report \"executed\" or \"unreachable\")",
                        report.decision
                    ),
                });
            }
            Outcome::Unreachable { at_m } => {
                if self.loop_state.unreachable(u, [at_m[0] as f32, at_m[1] as f32], params.push_budget) {
                    let tracked_in_world = tracking.state.clone();
                    return Ok(Observed { labels: Vec::new(), tracked_in_world, step: None });
                }
                false
            }
        };
        let before = tracking.state.clone();
        let (labels, tracked_in_world, redetected) = if executed {
            for frame in observation.during {
                tracking.track(frame)?;
            }
            tracking.follow(observation.views, params, Some(self.history.len()))?
        } else {
            (Vec::new(), tracking.state.clone(), false)
        };
        // Before a re-detection gives the keypoints their objects anew: both
        // sets are the tracked keypoints of the objects as they were.
        let moved_m = if executed { moved_m(&before, &tracked_in_world, &tracking.object_of) } else { 0.0 };
        if redetected {
            self.redetections += 1;
            tracking.regoal(&self.goal_views, &self.instances, &self.net, self.settings.ids, params)?;
        }
        let cost_before = self.loop_state.cost_now();
        let cost_after = tracking.cost()?;
        let cost_floor = tracking.floor()?;
        let pushed = Pushed { executed, redetected, cost_after, floor_after: cost_floor, moved_m: Some(moved_m) };
        let stop = self.loop_state.after_push(u, pushed, true, params);
        let step = ControllerStep {
            push: u,
            cost_before,
            predicted_cost: planned.predicted_cost,
            cost_after,
            moved_m,
            cost_floor,
            redetected,
            executed,
            planning_s: planned.planning_s,
        };
        self.history.push(step.clone());
        if let Some(stop) = stop {
            self.stopped = Some(stop);
        }
        Ok(Observed { labels, tracked_in_world, step: Some(step) })
    }

    /// Plans the next decision from what was observed; `oracle` gives the
    /// simulator's dynamics when the settings ask for the oracle
    /// ([`super::super::DynamicsChoice::Simulator`]).
    pub fn decide(&mut self, oracle: Option<Oracle<'_>>) -> Result<Decision> {
        if self.settings.skill == Skill::PickPlace {
            return self.places.decide(&self.settings.params, &self.settings.workspace);
        }
        if let Some(reason) = self.stopped {
            return Ok(Decision::Done { reason });
        }
        let Some(tracking) = self.tracking.as_ref() else { return Err(not_observed()) };
        if self.pending.is_some() {
            return Err(awaiting_report(self.next_id - 1));
        }
        let params = &self.settings.params;
        let footprints = Footprints::new(&tracking.state, &tracking.object_of);
        let pusher =
            Pusher { radius_m: params.planner.pusher_radius_m, half_width_m: params.planner.pusher_half_width_m };
        let next = self.loop_state.next(
            params,
            self.history.len(),
            StopReason::NoImprovement,
            |planner, avoid| tracking.plan(planner, avoid, oracle),
            |u| footprints.deepest_contact_m(u, pusher),
        )?;
        match next {
            Next::Stop(reason) => {
                self.stopped = Some(reason);
                Ok(Decision::Done { reason })
            }
            Next::Push(planned) => {
                let u = planned.push;
                let (start_m, end_m) = ([u[0] as f64, u[1] as f64], [u[2] as f64, u[3] as f64]);
                let ws = &self.settings.workspace;
                if !(ws.contains_xy(start_m) && ws.contains_xy(end_m)) {
                    return Err(Error::InvalidArgument {
                        argument: "workspace",
                        reason: format!("the planner left the box: push {u:?} (a bug; please report it)"),
                    });
                }
                let id = self.next_id;
                self.next_id += 1;
                let decision = Decision::Push {
                    id,
                    start_m,
                    end_m,
                    height_m: params.push.tip_height_m,
                    cost: self.loop_state.cost_now(),
                    predicted_cost: planned.predicted_cost,
                    planning_s: planned.planning_s,
                };
                self.pending = Some(planned);
                Ok(decision)
            }
        }
    }

    fn first(&mut self, views: Vec<CameraView>) -> Result<Observed> {
        let params = &self.settings.params;
        let (perception, first) =
            Perception::first(views, self.settings.ids, &self.goal_classes, params.association, params.field)?;
        let labels = first.labels.clone();
        if !perception.classes.iter().any(|c| self.goal_classes.contains(c)) {
            self.stopped = Some(StopReason::NothingToRearrange);
            return Ok(Observed { labels, tracked_in_world: Vec::new(), step: None });
        }
        let mut tracker = Tracker::new(params.tracker);
        let mut keypoints: Vec<Keypoints> = Vec::new();
        for i in 0..perception.len() {
            let kp = sample_keypoints(
                &first.field,
                i + 1,
                params.keypoint_bounds_m,
                &KeypointParams { seed: params.keypoints.seed + i as u64, ..params.keypoints },
            )?;
            tracker.add(kp.clone())?;
            keypoints.push(kp);
        }
        let goal = object_goal(&self.goal_views, &self.instances, &keypoints, &perception, self.settings.ids, params)?;
        let object_of = object_of_keypoints(&keypoints);
        let state = tracked_points(&tracker);
        let learned = learned_dynamics(&self.net, &object_of, params)?;
        let tracking =
            Tracking { perception, tracker, keypoints, goal, object_of, state, learned, last_field: first.field };
        let initial_cost = tracking.cost()?;
        self.loop_state = LoopState::new(initial_cost, tracking.floor()?);
        let tracked_in_world = tracking.state.clone();
        self.tracking = Some(tracking);
        Ok(Observed { labels, tracked_in_world, step: None })
    }

    /// The views of the last frame taken in, as the field fused them (the
    /// loop's labels; empty before the first).
    pub fn last_views(&self) -> &[View] {
        if self.settings.skill == Skill::PickPlace {
            return self.places.last_views();
        }
        self.tracking.as_ref().map_or(&[], |t| t.last_field.views())
    }

    /// The number of objects the loop found on the first frame.
    pub fn objects(&self) -> usize {
        if self.settings.skill == Skill::PickPlace {
            return self.places.objects();
        }
        self.tracking.as_ref().map_or(0, |t| t.perception.len())
    }

    /// The tracked keypoints now, flattened `N × 3`, base frame, metres.
    pub fn keypoints_in_world(&self) -> &[f32] {
        if self.settings.skill == Skill::PickPlace {
            return self.places.tracking_state();
        }
        self.tracking.as_ref().map_or(&[], |t| &t.state)
    }

    /// For each keypoint, the index of its object.
    pub fn object_of_keypoints(&self) -> &[usize] {
        if self.settings.skill == Skill::PickPlace {
            return self.places.object_of();
        }
        self.tracking.as_ref().map_or(&[], |t| &t.object_of)
    }

    /// Per keypoint, its goal position `(x, y)` (base frame, metres), if a
    /// goal image constrains it.
    pub fn goal_targets_xy(&self) -> &[Option<[f32; 2]>] {
        self.goal().map_or(&[], |g| &g.targets_xy)
    }

    /// Each keypoint that has a goal point, at it: the goal `(x, y)` at the
    /// keypoint's height (base frame, metres).
    pub fn goal_points_in_world(&self) -> Vec<[f32; 3]> {
        self.goal_targets_xy()
            .iter()
            .zip(self.keypoints_in_world().chunks_exact(3))
            .filter_map(|(g, p)| g.map(|g| [g[0], g[1], p[2]]))
            .collect()
    }

    /// The goal the keypoints are matched to (Eq. 7–8), once the first frame
    /// is taken in.
    pub fn goal(&self) -> Option<&Goal> {
        if self.settings.skill == Skill::PickPlace {
            return self.places.goal();
        }
        self.tracking.as_ref().map(|t| &t.goal)
    }

    /// The goal cost now (pixels², mean over keypoints).
    pub fn cost(&self) -> f32 {
        if self.settings.skill == Skill::PickPlace {
            return self.places.cost();
        }
        self.loop_state.cost_now()
    }

    /// The floor of the goal cost now, what perception alone leaves
    /// (pixels²; `goal_floor.rs`): the loop stops within
    /// `floor_margin_px²` of it (0 for pick-and-place, which stops per
    /// object at `done_rms_px`).
    pub fn cost_floor(&self) -> f32 {
        self.loop_state.floor_now()
    }

    /// How many plans were rejected before the arm moved because the pusher
    /// would touch no object.
    pub fn rejected_plans(&self) -> usize {
        self.loop_state.rejected_plans()
    }

    /// The push the last decision planned, with every push it considered.
    pub fn last_plan(&self) -> Option<&PlannedPush> {
        self.pending.as_ref()
    }

    /// The recorded steps so far (for pick-and-place, `push` is the grasp's
    /// and the place's `[x, y]`).
    pub fn history(&self) -> &[ControllerStep] {
        if self.settings.skill == Skill::PickPlace {
            return self.places.history();
        }
        &self.history
    }

    /// How many times a lost track was re-detected.
    pub fn redetections(&self) -> usize {
        if self.settings.skill == Skill::PickPlace {
            return self.places.redetections();
        }
        self.redetections
    }

    /// How many decisions the arm reported unreachable.
    pub fn unreachable_attempts(&self) -> usize {
        if self.settings.skill == Skill::PickPlace {
            return self.places.unreachable_attempts();
        }
        self.loop_state.avoid.unreachable_xy.len()
    }

    /// The places the arm failed to reach so far with a push (base frame,
    /// metres).
    pub fn unreachable_xy_m(&self) -> &[[f32; 2]] {
        &self.loop_state.avoid.unreachable_xy
    }

    /// The pusher travel between the frames a robot should stream during a
    /// push (see [`Observation::during`]), metres.
    pub fn track_every_m(&self) -> f64 {
        self.settings.params.track_every_m
    }
}

impl Tracking {
    /// The goal cost of the current keypoints (pixels², mean over keypoints).
    fn cost(&self) -> Result<f32> {
        Ok(self.goal.cost.cost(self.state.as_chunks::<3>().0)?)
    }

    /// The floor of the goal cost of the current keypoints (pixels²).
    fn floor(&self) -> Result<f32> {
        cost_floor(&self.goal, &self.state, &self.object_of)
    }

    /// Plans one push with `planner`, avoiding `avoid`; `None` when there is
    /// nothing to propose.
    fn plan(
        &self,
        planner: PlannerParams,
        avoid: &super::super::avoidance::Avoidance,
        oracle: Option<Oracle<'_>>,
    ) -> Result<Option<PlannedPush>> {
        let candidates = proposals(&self.state, &self.object_of, &self.goal.targets_xy, &planner);
        if candidates.is_empty() {
            return Ok(None);
        }
        let (state, object_of, cost) = (&self.state, &self.object_of, &self.goal.cost);
        Ok(Some(match (&self.learned, oracle) {
            (Some(model), _) => plan_push(model, cost, state, object_of, candidates, avoid, &planner)?,
            (None, Some(oracle)) => {
                plan_push(&oracle(object_of)?, cost, state, object_of, candidates, avoid, &planner)?
            }
            (None, None) => {
                return Err(Error::InvalidArgument {
                    argument: "dynamics",
                    reason: "the simulator oracle plans only inside the simulator (run_episode); use the learned \
                             dynamics"
                        .into(),
                });
            }
        }))
    }

    /// Tracks the keypoints into a frame seen part-way along a push.
    fn track(&mut self, views: Vec<CameraView>) -> Result<()> {
        let obs = self.perception.observe(views, &tracks_of(&self.tracker))?;
        self.tracker.step(&obs.field)?;
        Ok(())
    }

    /// Tracks the keypoints into the frame after a push (`pushes_done`
    /// recorded before it; `None`: no push, no re-detection). A track whose
    /// keypoints no longer sit on their object's observed surface is lost (a
    /// fast turn can leave the tracker's local optimum): that object's
    /// keypoints are sampled afresh. Returns the labels read, the
    /// tracked keypoints before any re-detection, and whether one happened
    /// (then [`Self::regoal`] must follow).
    fn follow(
        &mut self,
        views: Vec<CameraView>,
        params: &RearrangeParams,
        pushes_done: Option<usize>,
    ) -> Result<(Vec<Vec<u16>>, Vec<f32>, bool)> {
        let obs = self.perception.observe(views, &tracks_of(&self.tracker))?;
        self.tracker.step(&obs.field)?;
        let tracked = tracked_points(&self.tracker);
        let mut lost = false;
        for (i, track) in self.tracker.tracks().iter().enumerate() {
            let lost_here = match pushes_done {
                Some(_) => {
                    on_instance_fraction(&obs.field, &track.points_in_world, track.instance)? < params.redetect_below
                }
                None => false,
            };
            match pushes_done {
                Some(done) if lost_here => {
                    let seed = params.keypoints.seed + i as u64 + 1000 * (done as u64 + 1);
                    self.keypoints[i] = sample_keypoints(
                        &obs.field,
                        track.instance,
                        params.keypoint_bounds_m,
                        &KeypointParams { seed, ..params.keypoints },
                    )?;
                    lost = true;
                }
                _ => {
                    self.keypoints[i] =
                        Keypoints { points_in_world: track.points_in_world.clone(), ..self.keypoints[i].clone() };
                }
            }
        }
        if lost {
            self.tracker = Tracker::new(params.tracker);
            for k in &self.keypoints {
                self.tracker.add(k.clone())?;
            }
        }
        self.state = tracked_points(&self.tracker);
        self.last_field = obs.field;
        Ok((obs.labels, tracked, lost))
    }

    /// After a re-detection: the goal, the objects of the keypoints and the
    /// learned dynamics over them anew.
    fn regoal(
        &mut self,
        views: &[GoalView],
        instances: &[GoalInstance],
        net: &Option<PropNet>,
        ids: Ids,
        params: &RearrangeParams,
    ) -> Result<()> {
        self.goal = object_goal(views, instances, &self.keypoints, &self.perception, ids, params)?;
        self.object_of = object_of_keypoints(&self.keypoints);
        self.learned = learned_dynamics(net, &self.object_of, params)?;
        Ok(())
    }
}

/// The descriptor channel count of the goal images (one for all).
fn goal_channels(views: &[GoalView]) -> Result<usize> {
    let Some(first) = views.first() else {
        return Err(Error::InvalidArgument { argument: "goal", reason: "no goal images".into() });
    };
    let c = first.image.descriptors().channels();
    if let Some((v, other)) = views.iter().enumerate().find(|(_, v)| v.image.descriptors().channels() != c) {
        return Err(Error::InvalidArgument {
            argument: "goal",
            reason: format!(
                "goal view {v} has {} descriptor channels, but goal view 0 has {c}",
                other.image.descriptors().channels()
            ),
        });
    }
    Ok(c)
}

/// The learned dynamics of `net` over keypoints on objects `object_of`
/// (`None` when the oracle plans).
fn learned_dynamics(
    net: &Option<PropNet>,
    object_of: &[usize],
    params: &RearrangeParams,
) -> Result<Option<PushDynamics>> {
    Ok(net
        .clone()
        .map(|net| {
            PushDynamics::new(
                net,
                object_of.iter().map(|&i| i as u32).collect(),
                RolloutParams {
                    step_length: 0.02,
                    pusher_height: 0.0,
                    rigid: params.rigid_projection,
                    ..RolloutParams::default()
                },
            )
        })
        .transpose()?)
}

/// The goal: with consistent ids, the goal views' own `(label, object)`
/// pairs; with a segmenter's, the assignment of the loop's objects to the
/// goal instances ([`GoalPlan`]).
fn object_goal(
    views: &[GoalView],
    instances: &[GoalInstance],
    keypoints: &[Keypoints],
    perception: &Perception,
    ids: Ids,
    params: &RearrangeParams,
) -> Result<Goal> {
    match ids {
        Ids::PerView => Ok(GoalPlan::solve(views, instances, keypoints, perception, params)?.all),
        Ids::Consistent => goal_cost(views, keypoints, &params.correspondence, params.robust_goal.as_ref()),
    }
}

/// Each track's keypoints, for keeping ids across frames.
fn tracks_of(tracker: &Tracker) -> Vec<Vec<[f32; 3]>> {
    tracker.tracks().iter().map(|t| t.points_in_world.clone()).collect()
}
