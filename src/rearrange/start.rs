//! What every episode loop starts with: the clock, the scene at its start
//! poses, the reference camera, the goal views (the caller's, or the task's
//! goal images rendered from the reference camera) and the reference
//! camera's picture before anything moves.

use std::time::Instant;

use d3fields_core::Camera;
use sim_rapier::{Rendering, Scene, SceneSpec};

use super::goal::{GoalView, goal_views_or_rendered, reference_camera};
use super::params::RearrangeParams;
use super::task::TaskSpec;
use crate::error::Result;

/// The start of one episode.
pub(super) struct EpisodeStart {
    /// When the episode began.
    pub(super) started: Instant,
    /// The scene of `spec`, nothing moved yet.
    pub(super) scene: Scene,
    /// The reference camera the goal images are seen from.
    pub(super) reference: Camera,
    /// The goal views.
    pub(super) views: Vec<GoalView>,
    /// The rendered goal images (none when the caller gave the views).
    pub(super) goal_renderings: Vec<Rendering>,
    /// The reference camera's picture of the scene before anything moves.
    pub(super) reference_before: Rendering,
}

impl EpisodeStart {
    /// Starts an episode of `task` in the scene `spec`, with the caller's
    /// `goal_views` or the task's own.
    pub(super) fn new(
        task: &TaskSpec,
        spec: &SceneSpec,
        params: &RearrangeParams,
        goal_views: Option<Vec<GoalView>>,
    ) -> Result<Self> {
        let started = Instant::now();
        let scene = Scene::new(spec)?;
        let reference = reference_camera()?;
        let (views, goal_renderings) = goal_views_or_rendered(task, goal_views, &reference, &params.render)?;
        let reference_before = scene.render(&reference, &params.render)?;
        Ok(Self { started, scene, reference, views, goal_renderings, reference_before })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a panic is a failed test

    use super::super::goal::render_goals;
    use super::super::task::Task;
    use super::*;

    #[test]
    fn an_episode_starts_with_the_callers_goal_views_or_the_tasks_own() {
        let task = TaskSpec::new(Task::PushSingle, 3).unwrap();
        let params = RearrangeParams::default();
        let own = EpisodeStart::new(&task, &task.scene_spec(), &params, None).unwrap();
        let rendered = render_goals(&task, &reference_camera().unwrap(), &params.render).unwrap();
        assert_eq!(own.views.len(), rendered.len());
        assert_eq!(own.goal_renderings.len(), rendered.len());
        for (v, r) in own.views.iter().zip(&rendered) {
            assert_eq!((&v.camera, &v.objects), (&r.view.camera, &r.view.objects));
        }
        // The picture before is of the scene as it starts.
        assert_eq!(own.reference_before.depth_m, own.scene.render(&own.reference, &params.render).unwrap().depth_m);
        // The caller's views are used as given, with nothing rendered.
        let mut caller = own.views.clone();
        caller[0].objects.clear();
        let given = EpisodeStart::new(&task, &task.scene_spec(), &params, Some(caller)).unwrap();
        assert!(given.goal_renderings.is_empty());
        assert!(given.views[0].objects.is_empty());
    }
}
