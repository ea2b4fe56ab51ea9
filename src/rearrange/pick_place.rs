//! The rearrangement loop of the pick-and-place tasks.
//!
//! 1. Observe ([`super::perception`]: the simulator's ids, or a segmenter's
//!    associated across views), sample keypoints on every object.
//! 2. Assign objects to goal instances: for every object and every goal
//!    instance of its class, the Eq. 7/8 cost of the object's keypoints
//!    against that instance alone; the minimum-cost assignment
//!    ([`d3fields_core::assignment`]) decides (objects of a class with no
//!    goal instance left stay where they are). The goal cost of every object
//!    is then Eq. 8 against its assigned instance.
//! 3. Take, among the objects of the first goal image that still has one
//!    (a task given as several images is done image by image), the object
//!    with the largest goal error above `done_rms_px`;
//!    plan its grasp and its place pose ([`super::placement`]), execute the
//!    pick-and-place. An unreachable plan is tried once with the gripper
//!    turned half a turn (the same grasp), then the object is skipped this
//!    round and counted.
//! 4. Re-observe: the moved object's keypoints are predicted by the rigid
//!    motion the plan made, then tracked into the new frame; a track that no
//!    longer sits on its object is re-detected and the assignment re-solved.
//! 5. Repeat until every object is done, none can be planned, or the budget
//!    is spent.
//!
//! Success: every object's mean ground-truth keypoint error ≤ `success_m`
//! against its assigned goal (the best assignment of interchangeable
//! objects to their slots), and objects whose goal rests on a pad upright
//! within `upright_within_rad` and centred on it.

use std::time::Instant;

use d3fields_core::keypoints::{KeypointParams, Keypoints, sample_keypoints};
use d3fields_core::record::Recorder;
use d3fields_core::tracking::Tracker;
use sim_rapier::{GraspOutcome, PickPlace, SimError};

use super::goal::{Goal, GoalView};
use super::goal_assignment::{GoalPlan, goal_instances};
use super::log::{log_frame, log_goal_points};
use super::params::RearrangeParams;
use super::perception::{Perceived, Perception};
use super::placement::{SupportMap, grasp_from_keypoints, plan_placement};
use super::report::{EpisodeReport, PushRecord, StopReason};
use super::sim_views::{ids_of, sim_views, simulator_objects, task_classes, truth_instances};
use super::start::EpisodeStart;
use super::task::{MUG_PAD_RADIUS_M, TaskSpec};
use super::truth::{Truth, in_object_frames, mean, tracking_error_m};
use crate::error::Result;

/// Runs one pick-and-place rearrangement of `task`; called by
/// [`super::run_episode`].
pub(super) fn run_pick_place_episode(
    task: &TaskSpec,
    params: &RearrangeParams,
    goal_views: Option<Vec<GoalView>>,
    mut recorder: Option<&mut Recorder>,
) -> Result<EpisodeReport> {
    let pp = &params.pick_place;
    let EpisodeStart { started, mut scene, reference, views, goal_renderings, reference_before } =
        EpisodeStart::new(task, &task.scene_spec(), params, goal_views)?;
    let instances = goal_instances(&views, &task_classes(task));
    let truth = Truth::new(task, &scene)?;

    let (first_views, first_renderings) = sim_views(&scene, params)?;
    let ids = ids_of(params);
    let (perception, mut obs) =
        Perception::first(first_views, ids, &task_classes(task), params.association, params.field)?;
    let n = perception.len();
    let truth_instance = truth_instances(ids, &obs.labels, &first_renderings, n, scene.objects().len());
    let mut keypoints = (0..n).map(|j| sample(&obs, j, params, 0)).collect::<Result<Vec<_>>>()?;
    let mut state = concat(&keypoints);
    let mut plan = GoalPlan::solve(&views, &instances, &keypoints, &perception, params)?;
    let instance_of_sim = |keypoints: &[Keypoints]| -> Vec<usize> {
        let object_of = keypoints.iter().enumerate().flat_map(|(j, k)| std::iter::repeat_n(j, k.points_in_world.len()));
        simulator_objects(&truth_instance, object_of)
    };
    let mut sim_of = instance_of_sim(&keypoints);
    let mut keypoints_in_object = in_object_frames(&scene, &state, &sim_of)?;
    log_goal_points(&mut recorder, &scene, &goal_points(&plan.all, &state))?;
    log_frame(&mut recorder, &scene, obs.field.views(), state.as_chunks::<3>().0)?;

    let initial_cost = plan.all.cost.cost(state.as_chunks::<3>().0)?;
    let initial_error_m = truth.error_m(&scene)?;
    let mut records = Vec::new();
    let (mut unreachable, mut redetections) = (0usize, 0usize);
    let mut stop = StopReason::BudgetSpent;
    let mut skipped = vec![false; n];
    let mut cost_now = initial_cost;
    while records.len() < pp.budget {
        let plan_started = Instant::now();
        let errors = plan.per_object_rms_px(&state)?;
        // Goal images in order (the desk's second image after its first),
        // and within one, the object furthest from its goal.
        let open: Vec<usize> =
            (0..n).filter(|&j| !skipped[j] && errors[j].is_some_and(|e| e > pp.done_rms_px)).collect();
        let first_view = open.iter().filter_map(|&j| plan.view_of[j]).min();
        let next = open
            .into_iter()
            .filter(|&j| plan.view_of[j] == first_view)
            .max_by(|&a, &b| errors[a].partial_cmp(&errors[b]).unwrap_or(std::cmp::Ordering::Equal));
        let Some(j) = next else {
            // Every object is within `done_rms_px`, or its best plan
            // promised no improvement (or it could not be planned).
            stop = if skipped.iter().any(|s| *s) { StopReason::NoImprovement } else { StopReason::GoalReached };
            break;
        };
        let range = offset(&keypoints, j)..offset(&keypoints, j) + keypoints[j].points_in_world.len();
        let Some(grasp) = grasp_from_keypoints(&keypoints[j].points_in_world, pp) else {
            skipped[j] = true;
            continue;
        };
        // A grasp beyond the box the gripper reaches (by more than 3 cm) is
        // not tried: near the base the arm folds into the object.
        let [[x0, x1], [y0, y1]] = pp.reach_xy_m.map(|[lo, hi]| [lo as f64 - 0.03, hi as f64 + 0.03]);
        if !((x0..=x1).contains(&grasp.tcp_m[0]) && (y0..=y1).contains(&grasp.tcp_m[1])) {
            unreachable += 1;
            skipped[j] = true;
            continue;
        }
        // The support map covers the reach box and the footprints around it.
        let bounds = pp.reach_xy_m.map(|[lo, hi]| [lo - 0.15, hi + 0.15]);
        let support = SupportMap::from_observation(&obs, j as u16 + 1, n as u16 + 1, bounds);
        let goal_j = plan.per_object[j].as_ref().unwrap_or(&plan.all);
        let seed = params.keypoints.seed ^ ((records.len() as u64 + 1) | (j as u64) << 32);
        let Some(placement) = plan_placement(&state, range.clone(), &grasp, goal_j, &support, pp, seed)? else {
            skipped[j] = true;
            continue;
        };
        // A plan that moves no keypoint of the object by `min_move_m`, or
        // is predicted to do no better than leaving it (the goal cost's
        // floor), is not executed: the object is done.
        let cost_j = goal_j.cost.cost(state.as_chunks::<3>().0)?;
        let u = placement.action;
        let placed = placement.predict(&state, range.clone());
        let tcp_moves_m = (u[0] as f64 - grasp.tcp_m[0]).hypot(u[1] as f64 - grasp.tcp_m[1]);
        let small = largest_planar_move_m(&state, &placed, range.clone()) < pp.min_move_m
            || (tcp_moves_m < pp.min_move_m && (u[2] as f64).abs() < pp.min_turn_rad);
        if small || placement.predicted_cost >= (1.0 - params.min_improvement) * cost_j {
            skipped[j] = true;
            continue;
        }
        let error_before_m = truth.error_m(&scene)?;
        let mut outcome = None;
        for turn in [0.0, std::f64::consts::PI] {
            let pick = PickPlace::new(
                grasp.tcp_m,
                grasp.yaw_rad + turn,
                [u[0] as f64, u[1] as f64, placement.tcp_z_m],
                grasp.yaw_rad + turn + u[2] as f64,
            );
            match scene.execute_pick_place(&pick, &pp.skill) {
                Ok(report) => {
                    outcome = Some(report.outcome);
                    break;
                }
                Err(SimError::Unreachable { .. }) => unreachable += 1,
                Err(e) => return Err(e.into()),
            }
        }
        let planning_s = plan_started.elapsed().as_secs_f64();
        let Some(outcome) = outcome else {
            skipped[j] = true;
            continue;
        };
        // Where the plan put the keypoints (a miss leaves them).
        let predicted = if matches!(outcome, GraspOutcome::Placed { .. } | GraspOutcome::Dropped { .. }) {
            placed
        } else {
            state.clone()
        };
        let mut at = 0;
        for k in keypoints.iter_mut() {
            let len = k.points_in_world.len();
            k.points_in_world = predicted[3 * at..3 * (at + len)].chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            at += len;
        }
        obs = perception.observe(
            sim_views(&scene, params)?.0,
            &keypoints.iter().map(|k| k.points_in_world.clone()).collect::<Vec<_>>(),
        )?;
        let mut tracker = Tracker::new(params.tracker);
        for k in &keypoints {
            tracker.add(k.clone())?;
        }
        tracker.step(&obs.field)?;
        let mut lost = false;
        for (i, track) in tracker.tracks().iter().enumerate() {
            keypoints[i].points_in_world = track.points_in_world.clone();
            let frac = super::controller::on_instance_fraction(&obs.field, &track.points_in_world, i + 1)?;
            // A lost track is sampled afresh; an object the views no longer
            // show (hidden, e.g. under the parked arm) keeps its tracked keypoints.
            if frac < params.redetect_below
                && let Ok(fresh) = sample(&obs, i, params, 1000 * (records.len() as u64 + 1))
            {
                keypoints[i] = fresh;
                lost = true;
            }
        }
        state = concat(&keypoints);
        if lost {
            redetections += 1;
            plan = GoalPlan::solve(&views, &instances, &keypoints, &perception, params)?;
            sim_of = instance_of_sim(&keypoints);
            keypoints_in_object = in_object_frames(&scene, &state, &sim_of)?;
        }
        let tracking_error_m = tracking_error_m(&scene, &state, &sim_of, &keypoints_in_object)?;
        let cost_after = plan.all.cost.cost(state.as_chunks::<3>().0)?;
        log_frame(&mut recorder, &scene, obs.field.views(), state.as_chunks::<3>().0)?;
        records.push(PushRecord {
            push: [grasp.tcp_m[0] as f32, grasp.tcp_m[1] as f32, u[0], u[1]],
            cost_before: cost_now,
            predicted_cost: placement.predicted_cost,
            cost_after,
            error_before_m,
            error_after_m: truth.error_m(&scene)?,
            tracking_error_m,
            moved_m: None,
            cost_floor: 0.0,
            redetected: lost,
            executed: !matches!(outcome, GraspOutcome::Missed),
            planning_s,
        });
        cost_now = cost_after;
    }

    let per_object = truth.errors_m(&scene)?;
    let final_error_m = mean(&per_object);
    let final_planar_error = truth.planar_errors(&scene)?;
    let tilts = truth.tilts_rad(&scene)?;
    let goals = truth.assigned_goals(&scene)?;
    let on_pads = (0..task.objects.len()).all(|i| {
        let on_pad = task.objects[goals[i]].goal_support_m > 0.0;
        !on_pad || (tilts[i] <= pp.upright_within_rad && final_planar_error[i].0 <= MUG_PAD_RADIUS_M)
    });
    let success = per_object.iter().all(|e| *e <= params.success_m) && on_pads;
    Ok(EpisodeReport {
        task: task.task,
        seed: task.seed,
        dynamics: "rigid",
        initial_error_m,
        final_error_m,
        final_error_per_object_m: per_object,
        final_planar_error,
        redetections,
        rejected_plans: 0,
        unreachable_attempts: unreachable,
        success,
        initial_fraction_inside: None,
        final_fraction_inside: None,
        initial_cost,
        final_cost: cost_now,
        final_cost_floor: 0.0,
        pushes: records,
        stop,
        wall_s: started.elapsed().as_secs_f64(),
        reference_before,
        reference_after: scene.render(&reference, &params.render)?,
        goal_renderings,
        goal_belief: None,
    })
}

/// Object `j`'s keypoints, sampled on its label in `obs`.
fn sample(obs: &Perceived, j: usize, params: &RearrangeParams, salt: u64) -> Result<Keypoints> {
    Ok(sample_keypoints(
        &obs.field,
        j + 1,
        params.keypoint_bounds_m,
        &KeypointParams { seed: params.keypoints.seed + j as u64 + salt, ..params.keypoints },
    )?)
}

/// The largest distance on the table between keypoints `range` of `before`
/// and of `after` (both flattened `N × 3`), metres.
fn largest_planar_move_m(before: &[f32], after: &[f32], range: std::ops::Range<usize>) -> f64 {
    range
        .map(|k| f64::from(after[3 * k] - before[3 * k]).hypot(f64::from(after[3 * k + 1] - before[3 * k + 1])))
        .fold(0.0, f64::max)
}

/// The keypoints concatenated, flattened `N × 3`.
fn concat(keypoints: &[Keypoints]) -> Vec<f32> {
    keypoints.iter().flat_map(|k| k.points_in_world.iter().flatten().copied()).collect()
}

/// Where object `j`'s keypoints start in the concatenation.
fn offset(keypoints: &[Keypoints], j: usize) -> usize {
    keypoints[..j].iter().map(|k| k.points_in_world.len()).sum()
}

/// The goal points of the constrained keypoints (for the recording).
fn goal_points(goal: &Goal, state: &[f32]) -> Vec<[f32; 3]> {
    goal.targets_xy.iter().zip(state.chunks_exact(3)).filter_map(|(g, p)| g.map(|g| [g[0], g[1], p[2]])).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_turn_in_place_moves_the_keypoints_far_from_the_turn_axis() {
        // Keypoints 1 and 5 cm from the z axis, turned by ψ about it: the far
        // one moves 2 · 5 cm · sin(ψ/2), the near one a fifth of that; a
        // lift does not count, nor do keypoints outside the range.
        let before = [0.01, 0.0, 0.0, 0.05, 0.0, 0.0, 1.0, 1.0, 1.0];
        let turned = |psi: f32| {
            let (s, c) = psi.sin_cos();
            [0.01 * c, 0.01 * s, 0.1, 0.05 * c, 0.05 * s, 0.1, 9.0, 9.0, 9.0]
        };
        let moved = |psi: f32| largest_planar_move_m(&before, &turned(psi), 0..2);
        assert!((moved(0.1) - 0.1 * (0.05f64).sin()).abs() < 1e-6, "{}", moved(0.1));
        assert!(moved(0.1) < 0.01 && moved(0.3) > 0.01);
        assert_eq!(largest_planar_move_m(&before, &before, 0..3), 0.0);
    }
}
