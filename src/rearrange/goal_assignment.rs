//! Which scene object goes to which goal instance when a category has
//! several: for every object and every goal instance of its class, the Eq.
//! 7/8 cost of the object's keypoints against that instance alone; the
//! minimum-cost assignment ([`d3fields_core::assignment`]) decides. Objects
//! of a class with no goal instance left have no goal (they stay where they
//! are), and goal instances without an object stay unused. The goal cost of
//! every object is then Eq. 8 against its assigned instance.

use d3fields_core::assignment::assign;
use d3fields_core::keypoints::Keypoints;

use super::goal::{Goal, GoalView, ObjectMatch, assemble_goal};
use super::params::RearrangeParams;
use super::perception::Perception;
use crate::error::Result;

/// One goal instance a goal view shows: view, label, class.
#[derive(Debug, Clone, Copy)]
pub(super) struct GoalInstance {
    view: usize,
    label: u16,
    class: u32,
}

/// Every goal instance the views show, with its class (`classes[i]` for
/// the goal object `i` the view names it for: the goal image's segmenter
/// class).
pub(super) fn goal_instances(views: &[GoalView], classes: &[u32]) -> Vec<GoalInstance> {
    views
        .iter()
        .enumerate()
        .flat_map(|(v, view)| {
            view.objects
                .iter()
                .filter_map(move |&(label, i)| classes.get(i).map(|&class| GoalInstance { view: v, label, class }))
        })
        .collect()
}

/// The goal of every object under the assignment of objects to goal instances.
pub(super) struct GoalPlan {
    /// Eq. 8 over every assigned object.
    pub(super) all: Goal,
    /// Per object, its own term (`None`: no goal instance left for it).
    pub(super) per_object: Vec<Option<Goal>>,
    /// Per object, the goal view its instance is in (`None`: no goal).
    pub(super) view_of: Vec<Option<usize>>,
}

impl GoalPlan {
    /// Solves the assignment (see the module documentation) and builds the goals.
    pub(super) fn solve(
        views: &[GoalView],
        instances: &[GoalInstance],
        keypoints: &[Keypoints],
        perception: &Perception,
        params: &RearrangeParams,
    ) -> Result<Self> {
        let state: Vec<f32> = keypoints.iter().flat_map(|k| k.points_in_world.iter().flatten().copied()).collect();
        let total = keypoints.iter().map(|k| k.points_in_world.len()).sum();
        // Every feasible pair matched once: its cost decides the assignment,
        // its goal becomes the object's own term, its match a part of `all`.
        let (n, m) = (keypoints.len(), instances.len());
        let mut costs = vec![f64::INFINITY; n * m];
        let mut pairs: Vec<Option<(ObjectMatch, Goal)>> = (0..n * m).map(|_| None).collect();
        for j in 0..n {
            for (c, g) in instances.iter().enumerate() {
                if g.class == perception.classes[j] {
                    let matched = ObjectMatch::new(
                        &views[g.view],
                        g.label,
                        j,
                        keypoints,
                        &params.correspondence,
                        params.robust_goal.as_ref(),
                    )?;
                    let goal = assemble_goal(&[&matched], total)?;
                    costs[j * m + c] = goal.cost.cost(state.as_chunks::<3>().0)? as f64;
                    pairs[j * m + c] = Some((matched, goal));
                }
            }
        }
        let assignment = assign(&costs, n, m)?;
        let view_of: Vec<Option<usize>> =
            assignment.row_to_column.iter().map(|c| c.map(|c| instances[c].view)).collect();
        let mut per_object = Vec::with_capacity(n);
        let mut assigned = Vec::new();
        for (j, c) in assignment.row_to_column.iter().enumerate() {
            match c.and_then(|c| pairs[j * m + c].as_ref().map(|pair| (instances[c].view, pair))) {
                Some((view, (matched, goal))) => {
                    per_object.push(Some(goal.clone()));
                    assigned.push((view, j, matched));
                }
                None => per_object.push(None),
            }
        }
        // `all` lists the views in order, and within one the objects in order.
        assigned.sort_by_key(|&(view, j, _)| (view, j));
        let all = assemble_goal(&assigned.iter().map(|(_, _, matched)| *matched).collect::<Vec<_>>(), total)?;
        Ok(Self { all, per_object, view_of })
    }

    /// Per object, its own goal cost's RMS error, pixels (`None`: no goal).
    pub(super) fn per_object_rms_px(&self, state: &[f32]) -> Result<Vec<Option<f32>>> {
        self.per_object
            .iter()
            .map(|g| g.as_ref().map(|g| Ok(g.cost.cost(state.as_chunks::<3>().0)?.max(0.0).sqrt())).transpose())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a panic is a failed test

    use d3fields_core::keypoints::{KeypointParams, sample_keypoints};
    use sim_rapier::Scene;

    use super::super::goal::{goal_cost, reference_camera, render_goals};
    use super::super::sim_views::{ids_of, sim_views, task_classes};
    use super::super::task::{Task, TaskSpec};
    use super::*;

    #[test]
    fn the_assignment_does_not_depend_on_the_order_of_objects_or_goal_labels() {
        let task = TaskSpec::new(Task::ShoeRow, 2).unwrap();
        let params = RearrangeParams::default();
        let scene = Scene::new(&task.scene_spec()).unwrap();
        let views: Vec<GoalView> = render_goals(&task, &reference_camera().unwrap(), &params.render)
            .unwrap()
            .into_iter()
            .map(|g| g.view)
            .collect();
        let instances = goal_instances(&views, &task_classes(&task));
        let (first_views, _) = sim_views(&scene, &params).unwrap();
        let (perception, obs) =
            Perception::first(first_views, ids_of(&params), &task_classes(&task), params.association, params.field)
                .unwrap();
        let keypoints: Vec<Keypoints> = (0..perception.len())
            .map(|j| {
                let p = KeypointParams { seed: j as u64, ..params.keypoints };
                sample_keypoints(&obs.field, j + 1, params.keypoint_bounds_m, &p).unwrap()
            })
            .collect();
        // Per object, the goal label its own term matches (read back by
        // comparing with every single-pair cost), or None without a goal.
        let chosen = |keypoints: &[Keypoints], instances: &[GoalInstance]| -> Vec<Option<u16>> {
            let plan = GoalPlan::solve(&views, instances, keypoints, &perception, &params).unwrap();
            let state: Vec<f32> = keypoints.iter().flat_map(|k| k.points_in_world.iter().flatten().copied()).collect();
            (0..keypoints.len())
                .map(|j| {
                    plan.per_object[j].as_ref().map(|g| {
                        let own = g.cost.cost(state.as_chunks::<3>().0).unwrap();
                        instances
                            .iter()
                            .find(|inst| {
                                let single: Vec<GoalView> = views
                                    .iter()
                                    .enumerate()
                                    .map(|(v, view)| GoalView {
                                        objects: if v == inst.view { vec![(inst.label, j)] } else { Vec::new() },
                                        ..view.clone()
                                    })
                                    .collect();
                                let c = goal_cost(&single, keypoints, &params.correspondence, None).unwrap();
                                c.cost.cost(state.as_chunks::<3>().0).unwrap() == own
                            })
                            .map(|inst| inst.label)
                            .unwrap()
                    })
                })
                .collect()
        };
        let forward = chosen(&keypoints, &instances);
        assert!(forward.iter().all(Option::is_some), "{forward:?}");
        // The whole goal is Eq. 8 over the views with every object at its
        // chosen label, as `goal_cost` builds it afresh from those views.
        let plan = GoalPlan::solve(&views, &instances, &keypoints, &perception, &params).unwrap();
        let mut assigned: Vec<GoalView> = views.iter().map(|v| GoalView { objects: Vec::new(), ..v.clone() }).collect();
        for (j, label) in forward.iter().enumerate() {
            let inst = instances.iter().find(|i| Some(i.label) == *label).unwrap();
            assigned[inst.view].objects.push((inst.label, j));
        }
        let afresh = goal_cost(&assigned, &keypoints, &params.correspondence, None).unwrap();
        assert_eq!(plan.all.cost, afresh.cost);
        assert_eq!(plan.all.targets_xy, afresh.targets_xy);
        let mut labels: Vec<u16> = forward.iter().flatten().copied().collect();
        labels.sort_unstable();
        assert_eq!(labels, vec![1, 2, 3], "every goal slot taken once");
        // The objects in reverse order: each keeps its slot.
        let reversed: Vec<Keypoints> = keypoints.iter().rev().cloned().collect();
        let mut back = chosen(&reversed, &instances);
        back.reverse();
        assert_eq!(back, forward);
        // The goal instances listed in reverse: the same slots.
        let instances_reversed: Vec<GoalInstance> = instances.iter().rev().copied().collect();
        assert_eq!(chosen(&keypoints, &instances_reversed), forward);
        // One goal slot fewer than objects: a documented partial assignment,
        // one object without a goal.
        let fewer = chosen(&keypoints, &instances[..2]);
        assert_eq!(fewer.iter().filter(|g| g.is_none()).count(), 1, "{fewer:?}");
        // One object fewer than slots: both keep distinct slots.
        let two = chosen(&keypoints[..2], &instances);
        assert!(two.iter().all(Option::is_some) && two[0] != two[1], "{two:?}");
    }
}
