//! One rearrangement, whatever the task: checks the settings and hands the
//! task to its loop (the object tasks' in [`super::episode`], debris' in
//! [`super::debris`]).

use d3fields_core::record::Recorder;

use super::debris::run_debris_episode;
use super::episode::run_object_episode;
use super::goal::GoalView;
use super::params::RearrangeParams;
use super::pick_place::run_pick_place_episode;
use super::report::EpisodeReport;
use super::task::{Skill, Task, TaskSpec};
use crate::error::Result;

/// Runs one rearrangement of `task`. `goal_views` replaces the rendered goal
/// images (e.g. descriptor maps from a foundation model); `recorder` receives
/// views, keypoints, goal points, the considered and chosen pushes, and the
/// arm's joint states.
pub fn run_episode(
    task: &TaskSpec,
    params: &RearrangeParams,
    goal_views: Option<Vec<GoalView>>,
    recorder: Option<&mut Recorder>,
) -> Result<EpisodeReport> {
    params.check_counts()?;
    if task.task == Task::Debris {
        run_debris_episode(task, params, goal_views, recorder)
    } else if task.task.skill() == Skill::PickPlace {
        run_pick_place_episode(task, params, goal_views, recorder)
    } else {
        run_object_episode(task, params, goal_views, recorder)
    }
}
