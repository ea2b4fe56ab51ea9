//! `rearrange`, `rearrange_task` and `render_goals` (binds
//! [`d3fields::rearrange`]: the end-to-end loop in the simulator).

use d3fields::rearrange::{
    DynamicsChoice, GoalView, RearrangeParams, Skill, Task, TaskSpec, reference_camera as core_reference_camera,
    render_goals as core_render_goals, run_episode,
};
use d3fields::sim::SegmenterIds;
use d3fields_core::record::Recorder;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::camera::PyCamera;
use crate::convert;
use crate::correspondence::PyGoalImage;
use crate::defaults;
use crate::error::{ToPyResult, compute, compute_long, type_error, value_error};

/// The seeded task spec, each argument left out from [`defaults`].
pub(crate) fn task_spec(task: Option<&str>, seed: Option<u64>) -> PyResult<TaskSpec> {
    let task = task.map(str::parse::<Task>).transpose().to_py()?.unwrap_or(defaults::TASK);
    TaskSpec::new(task, seed.unwrap_or(defaults::TASK_SEED)).to_py()
}

/// An episode's settings from the Python keywords, each left out from
/// [`RearrangeParams::default`]: the dynamics ("gnn" or "sim"), the ids
/// ("sim", or "segmenter" seeded by the task seed `seed`), the push
/// budget (pick-and-places too), the MPPI samples and iterations.
pub(crate) fn episode_params(
    seed: u64,
    dynamics: Option<&str>,
    ids: Option<&str>,
    push_budget: Option<usize>,
    samples: Option<usize>,
    iterations: Option<usize>,
) -> PyResult<RearrangeParams> {
    let d = match dynamics {
        Some(name) => RearrangeParams::default().with_dynamics(name.parse::<DynamicsChoice>().to_py()?),
        None => RearrangeParams::default(),
    };
    let segmenter = match ids {
        None | Some("sim") => None,
        Some("segmenter") => Some(SegmenterIds { seed, ..SegmenterIds::default() }),
        Some(other) => {
            return Err(value_error("ids", &format!("expected \"sim\" or \"segmenter\", got {other:?}")));
        }
    };
    let mut params = RearrangeParams { segmenter, ..d };
    if let Some(b) = push_budget {
        params.push_budget = b;
        params.pick_place.budget = b;
    }
    if let Some(k) = samples {
        params.planner.samples = k;
    }
    if let Some(i) = iterations {
        params.planner.iterations = i;
    }
    Ok(params)
}

/// reference_camera() -> Camera
///
/// The virtual reference camera goals are seen from: 0.75 m above the
/// workspace centre (-0.04, 0, 0), looking down, 640 × 480, f = 600 px.
#[pyfunction]
pub fn reference_camera() -> PyResult<PyCamera> {
    Ok(PyCamera { inner: core_reference_camera().to_py()? })
}

/// rearrange_task(task=..., seed=...) -> dict
///
/// The seeded task: "objects" (list of dicts with "category", "start" and
/// "goal" as (x_m, y_m, yaw_rad)), "goal_images" (list of lists of the
/// object indices each goal image shows), and for "debris" the pieces'
/// "debris_count" and the goal region's "goal_radius_m" around the goal
/// position (both 0 for the other tasks), and the "skill" that moves the
/// objects ("push" or "pick_place", as `Controller(skill=...)` takes it).
#[pyfunction]
#[pyo3(signature = (task = None, seed = None))]
pub fn rearrange_task<'py>(py: Python<'py>, task: Option<&str>, seed: Option<u64>) -> PyResult<Bound<'py, PyDict>> {
    let spec = task_spec(task, seed)?;
    let out = PyDict::new(py);
    let objects = PyList::empty(py);
    for o in &spec.objects {
        let d = PyDict::new(py);
        d.set_item("category", o.category.name())?;
        d.set_item("start", (o.start.x_m, o.start.y_m, o.start.yaw_rad))?;
        d.set_item("goal", (o.goal.x_m, o.goal.y_m, o.goal.yaw_rad))?;
        objects.append(d)?;
    }
    out.set_item("objects", objects)?;
    out.set_item("goal_images", spec.goal_images.iter().map(|g| g.objects.clone()).collect::<Vec<_>>())?;
    out.set_item("debris_count", spec.debris_count)?;
    out.set_item("goal_radius_m", spec.goal_radius_m)?;
    let skill = match spec.task.skill() {
        Skill::Push => "push",
        Skill::PickPlace => "pick_place",
    };
    out.set_item("skill", skill)?;
    Ok(out)
}

/// render_goals(task=..., seed=...) -> list[dict]
///
/// The task's goal images as the reference camera sees them (other
/// instances at the goal poses): per image "rgb" (480, 640, 3) float32 in
/// [0, 1], "depth" (480, 640) metres, "labels" (480, 640) uint16 (label k + 1
/// shows object `objects[k]`), "features" (48, 64, 64) synthetic descriptors
/// and "objects" (the task object indices). Run your own feature extractor
/// on "rgb" and pass the result to `rearrange(goal_images=...)`. For
/// "debris" the image is the empty table with the goal region drawn in
/// (label 1 on its pixels). Releases the GIL.
#[pyfunction]
#[pyo3(signature = (task = None, seed = None))]
pub fn render_goals<'py>(py: Python<'py>, task: Option<&str>, seed: Option<u64>) -> PyResult<Bound<'py, PyList>> {
    let spec = task_spec(task, seed)?;
    let params = RearrangeParams::default();
    let goals = compute(py, || core_reference_camera().and_then(|cam| core_render_goals(&spec, &cam, &params.render)))?
        .to_py()?;
    let out = PyList::empty(py);
    for (g, image) in goals.into_iter().zip(&spec.goal_images) {
        let r = g.rendering;
        let (h, w) = (r.height, r.width);
        let d = PyDict::new(py);
        d.set_item("rgb", convert::owned(py, r.rgb, &[h, w, 3])?)?;
        d.set_item("depth", convert::owned(py, r.depth_m, &[h, w])?)?;
        d.set_item("labels", convert::owned(py, r.labels, &[h, w])?)?;
        d.set_item("features", convert::owned(py, r.descriptors, &[r.grid_rows, r.grid_cols, r.channels])?)?;
        d.set_item("objects", image.objects.clone())?;
        out.append(d)?;
    }
    Ok(out)
}

/// Reads `goal_images`: a list of `(GoalImage, [(label, object_index), ...])`
/// or `(GoalImage, [...], Camera)`.
pub(crate) fn goal_views(goal_images: &Bound<'_, PyAny>) -> PyResult<Vec<GoalView>> {
    let default_camera = core_reference_camera().to_py()?;
    let mut views = Vec::new();
    for (k, item) in goal_images
        .try_iter()
        .map_err(|_| type_error("goal_images", "expected a list of (GoalImage, objects[, Camera]) tuples"))?
        .enumerate()
    {
        let item = item?;
        let len = item.len().map_err(|_| type_error("goal_images", &format!("item {k} is not a tuple")))?;
        if !(2..=3).contains(&len) {
            return Err(value_error(
                "goal_images",
                &format!("item {k} has {len} entries, expected (GoalImage, objects) or (GoalImage, objects, Camera)"),
            ));
        }
        let image = item.get_item(0)?;
        let image = image
            .cast::<PyGoalImage>()
            .map_err(|_| type_error("goal_images", &format!("item {k}: expected a d3fields.GoalImage first")))?
            .get()
            .inner
            .clone();
        let objects: Vec<(u16, usize)> = item.get_item(1)?.extract().map_err(|_| {
            type_error("goal_images", &format!("item {k}: objects must be a list of (label, object_index) pairs"))
        })?;
        let camera = if len == 3 {
            let c = item.get_item(2)?;
            c.cast::<PyCamera>()
                .map_err(|_| type_error("goal_images", &format!("item {k}: expected a d3fields.Camera third")))?
                .get()
                .inner
                .clone()
        } else {
            default_camera.clone()
        };
        views.push(GoalView { camera, image, objects });
    }
    Ok(views)
}

/// rearrange(task=..., seed=..., dynamics=..., push_budget=..., samples=None, iterations=None, goal_images=None, record=None) -> dict
///
/// Runs the rearrangement loop in the simulator: field → keypoints →
/// correspondence to the goal image(s) → MPPI over pushes through the
/// learned dynamics ("gnn") or the simulator oracle ("sim") → Gen3 push →
/// track, until the goal is met or the budget spent. `goal_images` replaces
/// the rendered goals with your own descriptor maps (see `render_goals`), as
/// a list of `(GoalImage, [(label, object_index), ...])` or
/// `(GoalImage, [...], Camera)` (default camera: `reference_camera()`);
/// for "debris", one view whose GoalImage labels mark the goal region with
/// the label of its `(label, 0)` pair (a region you draw; the image must be
/// the camera's size). `record` is an MCAP path. Keys: "success",
/// "initial_error_m", "final_error_m" (debris: the pieces' mean distance
/// outside the region), "initial_fraction_inside" and
/// "final_fraction_inside" (debris pieces in the region; None for objects),
/// "final_error_per_object_m", "final_planar_error"
/// (per object (position m, |yaw| rad)), "initial_cost",
/// "final_cost" and "final_cost_floor" (pixels²; the floor perception
/// leaves), "redetections" (lost tracks re-detected), "idle_pushes"
/// (executed pushes that moved the keypoints < 2 mm), "rejected_plans"
/// (plans whose pusher would touch nothing, not executed),
/// "unreachable_attempts" (planned pushes the arm could not reach, replanned
/// without spending budget), "stop", "wall_s", "pushes" (list of dicts with
/// "push" (sx, sy, ex, ey) metres, "cost_before", "cost_after",
/// "predicted_cost", "error_before_m", "error_after_m", "tracking_error_m"
/// (tracked keypoints against their true positions, before any
/// re-detection), "moved_m" (None for debris and pick-and-place),
/// "cost_floor", "redetected", "executed",
/// "planning_s"), "before" and "after" (480, 640, 3) reference-camera RGB.
/// Releases the GIL.
#[pyfunction]
#[pyo3(signature = (
    task = None, seed = None, dynamics = None, push_budget = None, samples = None, iterations = None, goal_images = None,
    record = None, ids = None
))]
// One keyword per episode setting a Python caller changes.
#[allow(clippy::too_many_arguments)]
pub fn rearrange<'py>(
    py: Python<'py>,
    task: Option<&str>,
    seed: Option<u64>,
    dynamics: Option<&str>,
    push_budget: Option<usize>,
    samples: Option<usize>,
    iterations: Option<usize>,
    goal_images: Option<&Bound<'py, PyAny>>,
    record: Option<std::path::PathBuf>,
    ids: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let spec = task_spec(task, seed)?;
    let params = episode_params(spec.seed, dynamics, ids, push_budget, samples, iterations)?;
    let views = goal_images.filter(|g| !g.is_none()).map(goal_views).transpose()?;
    let report = compute_long(py, || -> d3fields::rearrange::Result<_> {
        let mut recorder = record.as_ref().map(Recorder::create).transpose()?;
        let report = run_episode(&spec, &params, views, recorder.as_mut())?;
        if let Some(r) = recorder {
            r.finish()?;
        }
        Ok(report)
    })?
    .to_py()?;
    let out = PyDict::new(py);
    out.set_item("task", report.task.name())?;
    out.set_item("seed", report.seed)?;
    out.set_item("dynamics", report.dynamics)?;
    out.set_item("success", report.success)?;
    out.set_item("initial_error_m", report.initial_error_m)?;
    out.set_item("final_error_m", report.final_error_m)?;
    out.set_item("initial_fraction_inside", report.initial_fraction_inside)?;
    out.set_item("final_fraction_inside", report.final_fraction_inside)?;
    out.set_item("final_error_per_object_m", report.final_error_per_object_m.clone())?;
    out.set_item("final_planar_error", report.final_planar_error.clone())?;
    out.set_item("initial_cost", report.initial_cost)?;
    out.set_item("final_cost", report.final_cost)?;
    out.set_item("final_cost_floor", report.final_cost_floor)?;
    out.set_item("redetections", report.redetections)?;
    out.set_item("idle_pushes", report.idle_pushes())?;
    out.set_item("rejected_plans", report.rejected_plans)?;
    out.set_item("unreachable_attempts", report.unreachable_attempts)?;
    out.set_item("stop", report.stop.name())?;
    out.set_item("wall_s", report.wall_s)?;
    let pushes = PyList::empty(py);
    for p in &report.pushes {
        let d = PyDict::new(py);
        d.set_item("push", p.push.to_vec())?;
        d.set_item("cost_before", p.cost_before)?;
        d.set_item("cost_after", p.cost_after)?;
        d.set_item("predicted_cost", p.predicted_cost)?;
        d.set_item("error_before_m", p.error_before_m)?;
        d.set_item("error_after_m", p.error_after_m)?;
        d.set_item("tracking_error_m", p.tracking_error_m)?;
        d.set_item("moved_m", p.moved_m)?;
        d.set_item("cost_floor", p.cost_floor)?;
        d.set_item("redetected", p.redetected)?;
        d.set_item("executed", p.executed)?;
        d.set_item("planning_s", p.planning_s)?;
        pushes.append(d)?;
    }
    out.set_item("pushes", pushes)?;
    for (key, r) in [("before", report.reference_before), ("after", report.reference_after)] {
        let (h, w) = (r.height, r.width);
        out.set_item(key, convert::owned(py, r.rgb, &[h, w, 3])?)?;
    }
    Ok(out)
}
