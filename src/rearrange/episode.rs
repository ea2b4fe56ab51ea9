//! The rearrangement loop of the object tasks (paper Sec. 3.4, Fig. 2c) in
//! the simulator.
//!
//! 1. Render the 4 corner views, build the field, sample keypoints on every
//!    task object (first frame) and track them on every later frame.
//! 2. Match the keypoints' descriptors to the goal image(s) (Eq. 7) and build
//!    the reference-camera cost (Eq. 8).
//! 3. Plan one push ([`plan_push`]) through the chosen dynamics.
//! 4. Execute it with the Gen3 arm in rapier, re-observe, and repeat until the
//!    goal cost's RMS pixel error falls below `stop_rms_px`, no push is
//!    predicted to improve the cost by `min_improvement` in `patience + 1`
//!    successive plans (each with wider noise), `no_progress_pushes` executed
//!    pushes in a row have not lowered the measured cost by it, or
//!    `push_budget` pushes are spent (the steps shared with the debris task
//!    are in [`super::step`]).
//!
//! Success is measured with the simulator's ground truth: the mean distance
//! between each object's canonical surface points (100 per object) at its
//! current pose and at its goal pose, in 3D, ≤ `success_m` (2 cm).

use std::ops::ControlFlow;

use d3fields_core::Field;
use d3fields_core::QueryOutputs;
use d3fields_core::keypoints::{KeypointParams, Keypoints, sample_keypoints};
use d3fields_core::record::Recorder;
use d3fields_core::tracking::Tracker;
use d3fields_mppi::{PropNet, PushDynamics, RolloutParams};
use nalgebra::Point3;
use sim_rapier::{Push, PushReport, Scene, SimError};

use super::avoidance::Avoidance;
use super::goal::{Goal, GoalView, goal_cost};
use super::goal_assignment::{GoalInstance, GoalPlan, goal_instances};
use super::log::{log_frame, log_goal_points};
use super::model::object_network;
use super::oracle::SimDynamics;
use super::params::RearrangeParams;
use super::perception::Perception;
use super::planner::{PlannedPush, PlannerParams, plan_push, proposals};
use super::report::{EpisodeReport, StopReason};
use super::start::EpisodeStart;
use super::step::{AfterPush, LoopOutcome, TaskLoop, run_pushes};
use super::task::TaskSpec;
use super::truth::{Truth, in_object_frames, mean, tracking_error_m};
use crate::error::{Error, Result};

/// Runs one rearrangement of the object task `task` (see the module
/// documentation); called by [`super::run_episode`].
pub(super) fn run_object_episode(
    task: &TaskSpec,
    params: &RearrangeParams,
    goal_views: Option<Vec<GoalView>>,
    mut recorder: Option<&mut Recorder>,
) -> Result<EpisodeReport> {
    let EpisodeStart { started, mut scene, reference, views, goal_renderings, reference_before } =
        EpisodeStart::new(task, &task.scene_spec(), params, goal_views)?;
    let truth = Truth::new(task, &scene)?;
    let instances = goal_instances(task, &views);

    // First frame: keypoints per object.
    let (perception, first) = Perception::first(task, &scene, params)?;
    let (field, field_views) = (first.field, first.views);
    let mut tracker = Tracker::new(params.tracker);
    let mut keypoints: Vec<Keypoints> = Vec::new();
    for i in 0..perception.len() {
        let kp = sample_keypoints(
            &field,
            i + 1,
            params.keypoint_bounds_m,
            &KeypointParams { seed: params.keypoints.seed + i as u64, ..params.keypoints },
        )?;
        tracker.add(kp.clone())?;
        keypoints.push(kp);
    }
    let goal = object_goal(&views, &instances, &keypoints, &perception, params)?;
    let instance_of = instance_of_keypoints(&keypoints);
    let sim_of = perception.simulator_instances(&instance_of);
    let state = tracked_points(&tracker);
    let keypoints_in_object = in_object_frames(&scene, &state, &sim_of)?;
    let goal_points: Vec<[f32; 3]> =
        goal.targets_xy.iter().zip(state.chunks_exact(3)).filter_map(|(g, p)| g.map(|g| [g[0], g[1], p[2]])).collect();
    log_goal_points(&mut recorder, &scene, &goal_points)?;
    log_frame(
        &mut recorder,
        &scene,
        &field_views,
        &tracker.tracks().iter().flat_map(|t| t.points_in_world.clone()).collect::<Vec<_>>(),
    )?;

    let net = object_network(&params.dynamics)?;
    let learned = learned_dynamics(&net, &instance_of, params)?;
    let initial_cost = goal.cost.cost(state.as_chunks::<3>().0)?;
    let initial_error_m = truth.error_m(&scene)?;
    let mut objects = ObjectLoop {
        task,
        params,
        views: &views,
        instances: &instances,
        perception,
        sim_of,
        truth,
        net,
        tracker,
        keypoints,
        goal,
        instance_of,
        state,
        keypoints_in_object,
        learned,
        redetections: 0,
    };
    let LoopOutcome { pushes, stop, final_cost, avoid } =
        run_pushes(&mut objects, &mut scene, initial_cost, params, &mut recorder)?;

    let per_object = objects.truth.errors_m(&scene)?;
    let final_planar_error = objects.truth.planar_errors(&scene)?;
    let final_error_m = mean(&per_object);
    Ok(EpisodeReport {
        task: task.task,
        seed: task.seed,
        dynamics: params.dynamics.name(),
        initial_error_m,
        final_error_m,
        final_error_per_object_m: per_object,
        final_planar_error,
        redetections: objects.redetections,
        unreachable_attempts: avoid.unreachable_xy.len(),
        success: final_error_m <= params.success_m,
        initial_fraction_inside: None,
        final_fraction_inside: None,
        initial_cost,
        final_cost,
        pushes,
        stop,
        wall_s: started.elapsed().as_secs_f64(),
        reference_before,
        reference_after: scene.render(&reference, &params.render)?,
        goal_renderings,
    })
}

/// The object tasks' part of the loop: keypoints tracked on every object,
/// matched to the goal views, re-detected when a track is lost.
struct ObjectLoop<'a> {
    task: &'a TaskSpec,
    params: &'a RearrangeParams,
    /// The goal views the keypoints are matched to.
    views: &'a [GoalView],
    /// The goal instances they show, for the assignment.
    instances: &'a [GoalInstance],
    perception: Perception,
    /// For each keypoint of `state`, the simulator object it is on (for
    /// judging and for the oracle only).
    sim_of: Vec<usize>,
    truth: Truth,
    /// The learned network (`None`: the simulator oracle plans).
    net: Option<PropNet>,
    tracker: Tracker,
    /// Each object's keypoints (as last tracked or re-detected).
    keypoints: Vec<Keypoints>,
    goal: Goal,
    /// For each keypoint of `state`, its object's index.
    instance_of: Vec<usize>,
    /// The tracked keypoints, flattened `N × 3`, world, metres.
    state: Vec<f32>,
    /// Each keypoint in its object's frame at the first frame (or the last
    /// re-detection), for the ground-truth tracking error.
    keypoints_in_object: Vec<Point3<f64>>,
    /// The learned dynamics over `instance_of` (`None`: the oracle).
    learned: Option<PushDynamics>,
    redetections: usize,
}

impl TaskLoop for ObjectLoop<'_> {
    // The goal matches put every object within 5 mm and 2° of its goal (or
    // too few keypoints matched).
    const NOTHING_TO_PROPOSE: StopReason = StopReason::NoImprovement;
    const STOPS_WITHOUT_PROGRESS: bool = true;

    fn cost(&self) -> Result<f32> {
        Ok(self.goal.cost.cost(self.state.as_chunks::<3>().0)?)
    }

    fn error_m(&self, scene: &Scene) -> Result<f64> {
        self.truth.error_m(scene)
    }

    fn plan(&mut self, scene: &Scene, planner: PlannerParams, avoid: &Avoidance) -> Result<Option<PlannedPush>> {
        let candidates = proposals(&self.state, &self.instance_of, &self.goal.targets_xy, &planner);
        if candidates.is_empty() {
            return Ok(None);
        }
        let (state, instance_of, cost) = (&self.state, &self.instance_of, &self.goal.cost);
        Ok(Some(match &self.learned {
            Some(model) => plan_push(model, cost, state, instance_of, candidates, avoid, &planner)?,
            None => {
                let poses = (0..self.task.objects.len())
                    .map(|i| Ok(((i + 1) as u16, scene.pose_in_world((i + 1) as u16)?)))
                    .collect::<Result<Vec<_>>>()?;
                let oracle =
                    SimDynamics::new(self.task.scene_spec(), poses, self.sim_of.clone(), self.params.push.clone());
                plan_push(&oracle, cost, state, instance_of, candidates, avoid, &planner)?
            }
        }))
    }

    fn execute(&mut self, scene: &mut Scene, push: &Push) -> Result<std::result::Result<PushReport, SimError>> {
        // Track part-way along the push too: the tracker follows small
        // inter-frame motions, not a whole push at once.
        let params = self.params;
        let tracker = &mut self.tracker;
        let perception = &self.perception;
        let mut next_mark = params.track_every_m;
        let mut failure: Option<Error> = None;
        let pushed = scene.execute_push_observed(push, &params.push, |scene, step| {
            if step.push_progress_m.is_some_and(|s| s >= next_mark) {
                next_mark += params.track_every_m;
                let known = tracks_of(tracker);
                let tracked = perception.observe(scene, params, &known).and_then(|obs| Ok(tracker.step(&obs.field)?));
                if let Err(e) = tracked {
                    failure = Some(e);
                    return ControlFlow::Break(());
                }
            }
            ControlFlow::Continue(())
        });
        match failure {
            Some(e) => Err(e),
            None => Ok(pushed),
        }
    }

    fn observe_after_push(
        &mut self,
        scene: &Scene,
        executed: bool,
        pushes_done: usize,
        recorder: &mut Option<&mut Recorder>,
    ) -> Result<AfterPush> {
        if !executed {
            let tracking_error_m = tracking_error_m(scene, &self.state, &self.sim_of, &self.keypoints_in_object)?;
            return Ok(AfterPush { tracking_error_m, redetected: false });
        }
        let params = self.params;
        let obs = self.perception.observe(scene, params, &tracks_of(&self.tracker))?;
        let (field, field_views) = (obs.field, obs.views);
        self.tracker.step(&field)?;
        let tracking_error_m =
            tracking_error_m(scene, &tracked_points(&self.tracker), &self.sim_of, &self.keypoints_in_object)?;
        // A track whose keypoints no longer sit on their object's observed
        // surface is lost (a fast turn can leave the tracker's local
        // optimum): sample that object's keypoints afresh and match them to
        // the goal again.
        let mut lost = false;
        for (i, track) in self.tracker.tracks().iter().enumerate() {
            let frac = on_instance_fraction(&field, &track.points_in_world, track.instance)?;
            if frac < params.redetect_below {
                let seed = params.keypoints.seed + i as u64 + 1000 * (pushes_done as u64 + 1);
                self.keypoints[i] = sample_keypoints(
                    &field,
                    track.instance,
                    params.keypoint_bounds_m,
                    &KeypointParams { seed, ..params.keypoints },
                )?;
                lost = true;
            } else {
                self.keypoints[i] =
                    Keypoints { points_in_world: track.points_in_world.clone(), ..self.keypoints[i].clone() };
            }
        }
        if lost {
            self.redetections += 1;
            self.tracker = Tracker::new(params.tracker);
            for k in &self.keypoints {
                self.tracker.add(k.clone())?;
            }
            self.goal = object_goal(self.views, self.instances, &self.keypoints, &self.perception, params)?;
            self.instance_of = instance_of_keypoints(&self.keypoints);
            self.sim_of = self.perception.simulator_instances(&self.instance_of);
            self.learned = learned_dynamics(&self.net, &self.instance_of, params)?;
            self.keypoints_in_object = in_object_frames(scene, &tracked_points(&self.tracker), &self.sim_of)?;
        }
        self.state = tracked_points(&self.tracker);
        log_frame(recorder, scene, &field_views, self.state.as_chunks::<3>().0)?;
        Ok(AfterPush { tracking_error_m, redetected: lost })
    }
}

/// The learned dynamics of `net` over keypoints on objects `instance_of`
/// (`None` when the oracle plans).
fn learned_dynamics(
    net: &Option<PropNet>,
    instance_of: &[usize],
    params: &RearrangeParams,
) -> Result<Option<PushDynamics>> {
    Ok(net
        .clone()
        .map(|net| {
            PushDynamics::new(
                net,
                instance_of.iter().map(|&i| i as u32).collect(),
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

/// The goal of the object tasks: with the simulator's ids, the goal views'
/// own `(label, object)` pairs; with a segmenter's, the assignment of the
/// loop's objects to the goal instances ([`GoalPlan`]).
fn object_goal(
    views: &[GoalView],
    instances: &[GoalInstance],
    keypoints: &[Keypoints],
    perception: &Perception,
    params: &RearrangeParams,
) -> Result<Goal> {
    if params.segmenter.is_some() {
        Ok(GoalPlan::solve(views, instances, keypoints, perception, params)?.all)
    } else {
        goal_cost(views, keypoints, &params.correspondence)
    }
}

/// Each track's keypoints, for keeping ids across frames.
fn tracks_of(tracker: &Tracker) -> Vec<Vec<[f32; 3]>> {
    tracker.tracks().iter().map(|t| t.points_in_world.clone()).collect()
}

/// The tracked keypoints, concatenated over objects, flattened `N × 3`.
fn tracked_points(tracker: &Tracker) -> Vec<f32> {
    tracker.tracks().iter().flat_map(|t| t.points_in_world.iter().flatten().copied()).collect()
}

/// For each keypoint (concatenated over objects), its object's index.
fn instance_of_keypoints(keypoints: &[Keypoints]) -> Vec<usize> {
    keypoints.iter().enumerate().flat_map(|(i, k)| std::iter::repeat_n(i, k.points_in_world.len())).collect()
}

/// Fraction of `points` the field sees on `instance`'s surface: valid,
/// `|d| < 1 cm` and normalised instance probability above ½.
pub(super) fn on_instance_fraction(field: &Field, points: &[[f32; 3]], instance: usize) -> Result<f32> {
    let s = field.query(points, None, QueryOutputs { features: false, masks: true, color: false })?;
    let m = field.instances();
    let p = s.masks.unwrap_or_default();
    let on = (0..points.len())
        .filter(|&k| {
            let row = &p[k * m..(k + 1) * m];
            let total: f32 = row.iter().sum();
            s.valid[k] && s.d[k].abs() < 0.01 && total > 0.0 && row.get(instance).is_some_and(|&q| q / total > 0.5)
        })
        .count();
    Ok(on as f32 / points.len().max(1) as f32)
}
