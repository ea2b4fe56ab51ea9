//! Which scene object goes to which goal instance when a category has
//! several: for every object and every goal instance of its class, the Eq.
//! 7/8 cost of the object's keypoints against that instance alone; the
//! minimum-cost assignment ([`d3fields_core::assignment`]) decides. Objects
//! of a class with no goal instance left have no goal (they stay where they
//! are), and goal instances without an object stay unused. The goal cost of
//! every object is then Eq. 8 against its assigned instance.

use d3fields_core::assignment::assign;
use d3fields_core::keypoints::Keypoints;

use super::error::Result;
use super::goal::{Goal, GoalView, goal_cost};
use super::params::RearrangeParams;
use super::perception::Perception;
use super::task::TaskSpec;

/// One goal instance a goal view shows: view, label, class.
#[derive(Debug, Clone, Copy)]
pub(super) struct GoalInstance {
    view: usize,
    label: u16,
    class: u32,
}

/// Every goal instance the views show, with its class (the category of the
/// task object the view names it for: the goal image's segmenter class).
pub(super) fn goal_instances(task: &TaskSpec, views: &[GoalView]) -> Vec<GoalInstance> {
    views
        .iter()
        .enumerate()
        .flat_map(|(v, view)| {
            view.objects.iter().filter_map(move |&(label, i)| {
                task.objects.get(i).map(|o| GoalInstance { view: v, label, class: o.category.code() as u32 })
            })
        })
        .collect()
}

/// The goal of every object under the assignment of objects to goal instances.
pub(super) struct GoalPlan {
    /// Eq. 8 over every assigned object.
    pub(super) all: Goal,
    /// Per object, its own term (`None`: no goal instance left for it).
    pub(super) per_object: Vec<Option<Goal>>,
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
        let single = |j: usize, g: &GoalInstance| -> Vec<GoalView> {
            views
                .iter()
                .enumerate()
                .map(|(v, view)| GoalView {
                    objects: if v == g.view { vec![(g.label, j)] } else { Vec::new() },
                    ..view.clone()
                })
                .collect()
        };
        let (n, m) = (keypoints.len(), instances.len());
        let mut costs = vec![f64::INFINITY; n * m];
        for j in 0..n {
            for (c, g) in instances.iter().enumerate() {
                if g.class == perception.classes[j] {
                    let goal = goal_cost(&single(j, g), keypoints, &params.correspondence)?;
                    costs[j * m + c] = goal.cost.cost(state.as_chunks::<3>().0)? as f64;
                }
            }
        }
        let assignment = assign(&costs, n, m)?;
        let mut assigned: Vec<GoalView> = views.iter().map(|v| GoalView { objects: Vec::new(), ..v.clone() }).collect();
        let mut per_object = Vec::with_capacity(n);
        for (j, c) in assignment.row_to_column.iter().enumerate() {
            match c {
                Some(c) => {
                    let g = &instances[*c];
                    assigned[g.view].objects.push((g.label, j));
                    per_object.push(Some(goal_cost(&single(j, g), keypoints, &params.correspondence)?));
                }
                None => per_object.push(None),
            }
        }
        Ok(Self { all: goal_cost(&assigned, keypoints, &params.correspondence)?, per_object })
    }

    /// Per object, its own goal cost's RMS error, pixels (`None`: no goal).
    pub(super) fn per_object_rms_px(&self, state: &[f32]) -> Result<Vec<Option<f32>>> {
        self.per_object
            .iter()
            .map(|g| g.as_ref().map(|g| Ok(g.cost.cost(state.as_chunks::<3>().0)?.max(0.0).sqrt())).transpose())
            .collect()
    }
}
