//! `Controller` and `SimRobot` (binds [`d3fields::rearrange::Controller`]
//! and [`d3fields::rearrange::SimRobot`]): the rearrangement loop fed with
//! views from any source, and the simulator as one robot.
//!
//! A view is a dict: "camera" (`Camera`, calibrated to the robot base
//! frame), "depth" (H, W) metres, "rgb" (H, W, 3) float in [0, 1]
//! (optional), "features" (h, w, C) float32, "labels" (H, W) integer ids,
//! "classes" (the class of each id, index 0 the background's; optional)
//! and "robot_mask" (H, W) bool (optional).

use std::sync::Mutex;

use d3fields::rearrange::{
    CameraView, Controller, ControllerGoal, ControllerSettings, Decision, Ids, Observation, Outcome, Report, Robot,
    SimRobot, Skill, TaskSpec, WorkspaceBox,
};
use d3fields_core::DescriptorMap;
use numpy::{PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::camera::PyCamera;
use crate::convert::{self, Dim};
use crate::descriptor_provider::MAX_FEATURE_CHANNELS;
use crate::error::{ToPyNamed, ToPyResult, compute_long, shape_error, type_error, value_error};
use crate::rearrange::{episode_params, goal_views, task_spec};
use crate::sim::category;

/// The dict entry `key` of `view` (item `k` of `argument`), or `ValueError`.
fn entry<'py>(view: &Bound<'py, PyDict>, key: &str, argument: &str, k: usize) -> PyResult<Bound<'py, PyAny>> {
    view.get_item(key)?.ok_or_else(|| value_error(argument, &format!("view {k} has no {key:?}")))
}

/// One view dict as the controller's [`CameraView`].
fn camera_view(item: &Bound<'_, PyAny>, argument: &str, k: usize) -> PyResult<CameraView> {
    let view = item.cast::<PyDict>().map_err(|_| type_error(argument, &format!("view {k} is not a dict")))?;
    let camera = entry(view, "camera", argument, k)?;
    let camera = camera
        .cast::<PyCamera>()
        .map_err(|_| type_error(argument, &format!("view {k}: \"camera\" must be a d3fields.Camera")))?
        .get()
        .inner
        .clone();
    let (h, w) = (camera.intrinsics().height, camera.intrinsics().width);
    // Each array named as the caller wrote it: views[k]["depth"].
    let name = |key: &str| format!("{argument}[{k}][{key:?}]");
    let depth_m = convert::floats(&entry(view, "depth", argument, k)?, &name("depth"), &[Dim::Is(h), Dim::Is(w)])?
        .as_slice()?
        .to_vec();
    let rgb = match view.get_item("rgb")?.filter(|v| !v.is_none()) {
        Some(rgb) => convert::floats(&rgb, &name("rgb"), &[Dim::Is(h), Dim::Is(w), Dim::Is(3)])?.as_slice()?.to_vec(),
        None => Vec::new(),
    };
    let features = convert::floats(
        &entry(view, "features", argument, k)?,
        &name("features"),
        &[Dim::Any("h"), Dim::Any("w"), Dim::Any("C")],
    )?;
    let [fh, fw, fc] = [features.shape()[0], features.shape()[1], features.shape()[2]];
    if fh == 0 || fw == 0 || fc == 0 || fh > h || fw > w || fc > MAX_FEATURE_CHANNELS {
        return Err(shape_error(
            &name("features"),
            &format!("(h, w, C) with 1 ≤ h ≤ {h}, 1 ≤ w ≤ {w}, 1 ≤ C ≤ {MAX_FEATURE_CHANNELS}"),
            &convert::fmt_shape(features.shape()),
        ));
    }
    let descriptors = DescriptorMap::new(fh, fw, fc, features.as_slice()?.to_vec())
        .map_err(|e| value_error(&name("features"), &e.to_string()))?;
    let labels_array = convert::as_ndarray(&entry(view, "labels", argument, k)?, &name("labels"))?;
    convert::check_shape(&labels_array, &name("labels"), &[Dim::Is(h), Dim::Is(w)])?;
    let labels = convert::labels(&labels_array, &name("labels"))?;
    let classes: Vec<u32> = match view.get_item("classes")?.filter(|v| !v.is_none()) {
        Some(c) => c.extract().map_err(|_| type_error(&name("classes"), "expected a list of non-negative integers"))?,
        None => Vec::new(),
    };
    let robot_mask = match view.get_item("robot_mask")?.filter(|v| !v.is_none()) {
        Some(m) => {
            let mask: PyReadonlyArrayDyn<'_, bool> =
                m.extract().map_err(|_| type_error(&name("robot_mask"), "expected an (H, W) bool array"))?;
            if mask.shape() != [h, w] {
                return Err(shape_error(
                    &name("robot_mask"),
                    &format!("({h}, {w})"),
                    &convert::fmt_shape(mask.shape()),
                ));
            }
            mask.as_array().iter().copied().collect()
        }
        None => Vec::new(),
    };
    Ok(CameraView { camera, depth_m, rgb, descriptors, labels, classes, robot_mask })
}

/// A list of view dicts.
fn camera_views(views: &Bound<'_, PyAny>, argument: &str) -> PyResult<Vec<CameraView>> {
    views
        .try_iter()
        .map_err(|_| type_error(argument, "expected a list of view dicts"))?
        .enumerate()
        .map(|(k, v)| camera_view(&v?, argument, k))
        .collect()
}

/// A view as a dict (what `SimRobot.observe` returns).
fn view_dict<'py>(py: Python<'py>, v: CameraView) -> PyResult<Bound<'py, PyDict>> {
    let (h, w) = (v.camera.intrinsics().height, v.camera.intrinsics().width);
    let d = PyDict::new(py);
    d.set_item("features", convert::descriptor_array(py, &v.descriptors)?)?;
    d.set_item("camera", PyCamera { inner: v.camera })?;
    d.set_item("depth", convert::owned(py, v.depth_m, &[h, w])?)?;
    d.set_item("rgb", convert::owned(py, v.rgb, &[h, w, 3])?)?;
    d.set_item("labels", convert::owned(py, v.labels, &[h, w])?)?;
    d.set_item("classes", v.classes)?;
    d.set_item("robot_mask", convert::owned(py, v.robot_mask, &[h, w])?)?;
    Ok(d)
}

/// A decision as a dict.
fn decision_dict<'py>(py: Python<'py>, decision: &Decision) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    match decision {
        Decision::Push { id, start_m, end_m, height_m, cost, predicted_cost, planning_s } => {
            d.set_item("kind", "push")?;
            d.set_item("id", id)?;
            d.set_item("start_m", start_m.to_vec())?;
            d.set_item("end_m", end_m.to_vec())?;
            d.set_item("height_m", height_m)?;
            d.set_item("cost", cost)?;
            d.set_item("predicted_cost", predicted_cost)?;
            d.set_item("planning_s", planning_s)?;
        }
        Decision::PickPlace {
            id,
            grasp_m,
            grasp_yaw_rad,
            place_m,
            place_yaw_rad,
            opening_m,
            cost,
            predicted_cost,
            planning_s,
        } => {
            d.set_item("kind", "pick_place")?;
            d.set_item("id", id)?;
            d.set_item("grasp_m", grasp_m.to_vec())?;
            d.set_item("grasp_yaw_rad", grasp_yaw_rad)?;
            d.set_item("place_m", place_m.to_vec())?;
            d.set_item("place_yaw_rad", place_yaw_rad)?;
            d.set_item("opening_m", opening_m)?;
            d.set_item("cost", cost)?;
            d.set_item("predicted_cost", predicted_cost)?;
            d.set_item("planning_s", planning_s)?;
        }
        Decision::Done { reason } => {
            d.set_item("kind", "done")?;
            d.set_item("reason", reason.name())?;
        }
    }
    Ok(d)
}

/// A decision dict back as a [`Decision`] (for `SimRobot.execute`).
fn decision_of(d: &Bound<'_, PyAny>) -> PyResult<Decision> {
    let d = d.cast::<PyDict>().map_err(|_| type_error("decision", "expected the dict Controller.act returned"))?;
    let get = |key: &str| d.get_item(key)?.ok_or_else(|| value_error("decision", &format!("has no {key:?}")));
    let kind: String = get("kind")?.extract().map_err(|_| type_error("decision", "\"kind\" must be a string"))?;
    let pair = |key: &str| -> PyResult<[f64; 2]> {
        let v: [f64; 2] =
            get(key)?.extract().map_err(|_| type_error("decision", &format!("{key:?} must be (x, y)")))?;
        if !v.iter().all(|c| c.is_finite()) {
            return Err(value_error("decision", &format!("{key:?} {v:?} is not finite")));
        }
        Ok(v)
    };
    let point = |key: &str| -> PyResult<[f64; 3]> {
        let v: [f64; 3] =
            get(key)?.extract().map_err(|_| type_error("decision", &format!("{key:?} must be (x, y, z)")))?;
        if !v.iter().all(|c| c.is_finite()) {
            return Err(value_error("decision", &format!("{key:?} {v:?} is not finite")));
        }
        Ok(v)
    };
    let float = |key: &str| -> PyResult<f64> {
        let v: f64 = get(key)?.extract().map_err(|_| type_error("decision", &format!("{key:?} must be a float")))?;
        if !v.is_finite() {
            return Err(value_error("decision", &format!("{key:?} {v} is not finite")));
        }
        Ok(v)
    };
    let id = || -> PyResult<u64> {
        get("id")?.extract().map_err(|_| type_error("decision", "\"id\" must be a non-negative integer"))
    };
    match kind.as_str() {
        "push" => Ok(Decision::Push {
            id: id()?,
            start_m: pair("start_m")?,
            end_m: pair("end_m")?,
            height_m: float("height_m")?,
            cost: 0.0,
            predicted_cost: 0.0,
            planning_s: 0.0,
        }),
        "pick_place" => Ok(Decision::PickPlace {
            id: id()?,
            grasp_m: point("grasp_m")?,
            grasp_yaw_rad: float("grasp_yaw_rad")?,
            place_m: point("place_m")?,
            place_yaw_rad: float("place_yaw_rad")?,
            opening_m: float("opening_m")?,
            cost: 0.0,
            predicted_cost: 0.0,
            planning_s: 0.0,
        }),
        other => {
            Err(value_error("decision", &format!("only a \"push\" or a \"pick_place\" can be executed, got {other:?}")))
        }
    }
}

/// A report dict (`{"decision": id, "outcome": "executed" | "unreachable" |
/// "missed" | "dropped", "at_m": (x, y, z)}`, e.g. what `SimRobot.execute`
/// returns) and the views streamed during it (its "during", if any).
fn report_of(last: &Bound<'_, PyAny>) -> PyResult<(Report, Vec<Vec<CameraView>>)> {
    let d =
        last.cast::<PyDict>().map_err(|_| type_error("last", "expected a dict with \"decision\" and \"outcome\""))?;
    let get = |key: &str| d.get_item(key)?.ok_or_else(|| value_error("last", &format!("has no {key:?}")));
    let decision: u64 =
        get("decision")?.extract().map_err(|_| type_error("last", "\"decision\" must be a non-negative integer"))?;
    let outcome: String = get("outcome")?.extract().map_err(|_| type_error("last", "\"outcome\" must be a string"))?;
    let outcome = match outcome.as_str() {
        "executed" => Outcome::Executed,
        "missed" => Outcome::GraspMissed,
        "dropped" => Outcome::Dropped,
        "unreachable" => {
            let at_m: [f64; 3] =
                get("at_m")?.extract().map_err(|_| type_error("last", "\"at_m\" must be (x, y, z) metres"))?;
            Outcome::Unreachable { at_m }
        }
        other => {
            return Err(value_error(
                "last",
                &format!("\"outcome\" must be \"executed\", \"unreachable\", \"missed\" or \"dropped\", got {other:?}"),
            ));
        }
    };
    let during = match d.get_item("during")?.filter(|v| !v.is_none()) {
        Some(frames) => frames
            .try_iter()
            .map_err(|_| type_error("last", "\"during\" must be a list of frames (lists of view dicts)"))?
            .map(|f| camera_views(&f?, "during"))
            .collect::<PyResult<Vec<_>>>()?,
        None => Vec::new(),
    };
    Ok((Report { decision, outcome }, during))
}

/// Controller(goal_images, classes, ids="consistent", workspace=None, dynamics=None, push_budget=None, samples=None, iterations=None, skill="push")
///
/// The rearrangement loop as a controller: give it each frame's views and
/// it answers what the robot should do now. `goal_images` as
/// `rearrange(goal_images=...)` takes them (`(GoalImage, [(label,
/// object_index), ...], Camera)`); `classes[i]` is goal object `i`'s class
/// (an integer, or a `Sim` category name). `ids`: "consistent" (label `k`
/// is goal object `k − 1` in every view and frame) or "per_view" (a
/// segmenter's ids, each with its class in the view's "classes").
/// `workspace`: `((x_min, y_min, z_min), (x_max, y_max, z_max))` in the
/// robot base frame, metres: the decisions and the keypoints lie in it
/// (default: the simulator's for the skill). `dynamics`: "gnn" (the
/// shipped model; the default). `skill`: "push" (the pusher) or
/// "pick_place" (the gripper: decisions `{"kind": "pick_place", ...}`, the
/// grasped object's rigid motion as its dynamics). `push_budget`: at most
/// this many decisions executed.
#[pyclass(frozen, name = "Controller", module = "d3fields")]
pub struct PyController {
    inner: Mutex<Controller>,
}

#[pymethods]
impl PyController {
    #[new]
    #[pyo3(signature = (
        goal_images, classes, ids = None, workspace = None, dynamics = None, push_budget = None, samples = None,
        iterations = None, skill = None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        goal_images: &Bound<'_, PyAny>,
        classes: &Bound<'_, PyAny>,
        ids: Option<&str>,
        workspace: Option<([f64; 3], [f64; 3])>,
        dynamics: Option<&str>,
        push_budget: Option<usize>,
        samples: Option<usize>,
        iterations: Option<usize>,
        skill: Option<&str>,
    ) -> PyResult<Self> {
        let skill = match skill {
            None | Some("push") => Skill::Push,
            Some("pick_place") => Skill::PickPlace,
            Some(other) => {
                return Err(value_error("skill", &format!("expected \"push\" or \"pick_place\", got {other:?}")));
            }
        };
        let views = goal_views(goal_images)?;
        let classes = classes
            .try_iter()
            .map_err(|_| type_error("classes", "expected a list of class ids or category names"))?
            .map(|c| {
                let c = c?;
                if let Ok(code) = c.extract::<u32>() {
                    return Ok(code);
                }
                let name: String =
                    c.extract().map_err(|_| type_error("classes", "each class is an integer or a category name"))?;
                Ok(category(&name, "classes")?.code() as u32)
            })
            .collect::<PyResult<Vec<u32>>>()?;
        let ids = match ids {
            None | Some("consistent") => Ids::Consistent,
            Some("per_view") => Ids::PerView,
            Some(other) => {
                return Err(value_error("ids", &format!("expected \"consistent\" or \"per_view\", got {other:?}")));
            }
        };
        // The ids are the controller's own (`ids` above), not a simulated segmenter's.
        let mut params = episode_params(0, dynamics, None, push_budget, samples, iterations)?;
        let workspace = match workspace {
            Some((lo, hi)) => {
                let workspace = WorkspaceBox::new(lo, hi).to_py()?;
                // The objects to rearrange lie in the arm's reach: keypoints too.
                params.keypoint_bounds_m = (lo.map(|v| v as f32), hi.map(|v| v as f32));
                workspace
            }
            None if skill == Skill::PickPlace => WorkspaceBox::simulator_pick_place(&params).to_py()?,
            None => WorkspaceBox::simulator(&params).to_py()?,
        };
        let settings = ControllerSettings { params, ids, workspace, skill };
        let controller =
            Controller::new(ControllerGoal { views, classes }, settings).to_py_named(&[("goal", "goal_images")])?;
        Ok(Self { inner: Mutex::new(controller) })
    }

    /// act(views, last=None) -> dict
    ///
    /// The next decision after `views` (this frame's view dicts) and `last`
    /// (the report of the previous decision: `{"decision": id, "outcome":
    /// "executed" | "unreachable" | "missed" | "dropped", "at_m": (x, y,
    /// z)}` with the frames streamed during it under "during", as
    /// `SimRobot.execute` returns it; None on the first call). Returns
    /// `{"kind": "push", "id", "start_m", "end_m", "height_m", "cost",
    /// "predicted_cost", "planning_s"}`, `{"kind": "pick_place", "id",
    /// "grasp_m", "grasp_yaw_rad", "place_m", "place_yaw_rad", "opening_m",
    /// "cost", "predicted_cost", "planning_s"}` or `{"kind": "done",
    /// "reason"}`. Releases the GIL.
    #[pyo3(signature = (views, last = None))]
    fn act<'py>(
        &self,
        py: Python<'py>,
        views: &Bound<'py, PyAny>,
        last: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let views = camera_views(views, "views")?;
        let (last, during) = match last.filter(|l| !l.is_none()) {
            Some(l) => {
                let (report, during) = report_of(l)?;
                (Some(report), during)
            }
            None => (None, Vec::new()),
        };
        let observation = Observation { views, during, last };
        let decision = compute_long(py, || -> d3fields::Result<Decision> {
            let mut controller = self.inner.lock().map_err(|_| d3fields::Error::InvalidArgument {
                argument: "controller",
                reason: "an earlier call panicked; make a new Controller".into(),
            })?;
            controller.act(observation)
        })?
        .to_py()?;
        decision_dict(py, &decision)
    }

    /// The tracked keypoints, (N, 3) float32, robot base frame, metres.
    #[getter]
    fn keypoints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let points = self.locked(|c| c.keypoints_in_world().to_vec())?;
        let n = points.len() / 3;
        convert::owned(py, points, &[n, 3])
    }

    /// The keypoints' goal points, (G, 3) float32: each keypoint a goal image
    /// constrains, at its goal `(x, y)` and its own height, metres.
    #[getter]
    fn goal_points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let points: Vec<f32> = self.locked(|c| c.goal_points_in_world())?.into_iter().flatten().collect();
        let n = points.len() / 3;
        convert::owned(py, points, &[n, 3])
    }

    /// The goal cost now (pixels², mean over keypoints).
    #[getter]
    fn cost(&self) -> PyResult<f32> {
        self.locked(|c| c.cost())
    }

    /// The floor of the goal cost now, what perception alone leaves
    /// (pixels²): the controller stops within `floor_margin_px`² of it.
    #[getter]
    fn cost_floor(&self) -> PyResult<f32> {
        self.locked(|c| c.cost_floor())
    }

    /// Plans rejected before the arm moved because the pusher would touch no
    /// object.
    #[getter]
    fn rejected_plans(&self) -> PyResult<usize> {
        self.locked(|c| c.rejected_plans())
    }

    /// Decisions the arm reported unreachable (and pick-and-places whose
    /// grasp lay beyond the workspace box).
    #[getter]
    fn unreachable_attempts(&self) -> PyResult<usize> {
        self.locked(|c| c.unreachable_attempts())
    }

    /// The recorded steps: dicts with "push" (sx, sy, ex, ey; for a
    /// pick-and-place the grasp's and the place's x, y), "cost_before",
    /// "predicted_cost", "cost_after", "cost_floor", "moved_m" (how far the
    /// push moved the tracked keypoints), "redetected", "executed",
    /// "planning_s".
    #[getter]
    fn history<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let steps = self.locked(|c| c.history().to_vec())?;
        let out = PyList::empty(py);
        for s in steps {
            let d = PyDict::new(py);
            d.set_item("push", s.push.to_vec())?;
            d.set_item("cost_before", s.cost_before)?;
            d.set_item("predicted_cost", s.predicted_cost)?;
            d.set_item("cost_after", s.cost_after)?;
            d.set_item("cost_floor", s.cost_floor)?;
            d.set_item("moved_m", s.moved_m)?;
            d.set_item("redetected", s.redetected)?;
            d.set_item("executed", s.executed)?;
            d.set_item("planning_s", s.planning_s)?;
            out.append(d)?;
        }
        Ok(out)
    }
}

impl PyController {
    fn locked<R>(&self, f: impl FnOnce(&Controller) -> R) -> PyResult<R> {
        let c = self.inner.lock().map_err(|_| value_error("controller", "an earlier call panicked; make a new one"))?;
        Ok(f(&c))
    }
}

/// SimRobot(task=None, seed=None, ids=None)
///
/// The simulator as one robot: the task's seeded scene, its four corner
/// cameras and the Gen3 with the task's tool (the pusher, or the gripper for
/// the pick-and-place tasks). `ids`: "sim" (the simulator's, the same in
/// every view) or "segmenter" (a per-view segmenter's, seeded by the task
/// seed). `observe()` gives the view dicts `Controller.act` takes;
/// `execute(decision)` runs a push or a pick-and-place and gives the report for the next
/// `act`; `error_m()` is the ground truth, for judging only.
#[pyclass(frozen, name = "SimRobot", module = "d3fields")]
pub struct PySimRobot {
    inner: Mutex<SimRobot>,
}

#[pymethods]
impl PySimRobot {
    #[new]
    #[pyo3(signature = (task = None, seed = None, ids = None))]
    fn new(task: Option<&str>, seed: Option<u64>, ids: Option<&str>) -> PyResult<Self> {
        let spec: TaskSpec = task_spec(task, seed)?;
        let params = episode_params(spec.seed, None, ids, None, None, None)?;
        Ok(Self { inner: Mutex::new(SimRobot::for_task(&spec, params).to_py()?) })
    }

    /// observe() -> list[dict]: the corner cameras' view dicts now. Releases the GIL.
    fn observe<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let views = compute_long(py, || self.with(|r| r.observe()))??.to_py()?;
        let out = PyList::empty(py);
        for v in views {
            out.append(view_dict(py, v)?)?;
        }
        Ok(out)
    }

    /// execute(decision) -> dict: runs a "push" or "pick_place" decision;
    /// returns `{"decision": id, "outcome": "executed" | "unreachable" |
    /// "missed" | "dropped", "at_m", "during"}` ("during": the frames
    /// streamed along a push). Releases the GIL.
    fn execute<'py>(&self, py: Python<'py>, decision: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        let decision = decision_of(decision)?;
        let id = decision.id().unwrap_or_default();
        let execution = compute_long(py, || self.with(|r| r.execute(&decision)))??.to_py()?;
        let out = PyDict::new(py);
        out.set_item("decision", id)?;
        match execution.outcome {
            Outcome::Executed | Outcome::GraspMissed | Outcome::Dropped => {
                let name = match execution.outcome {
                    Outcome::GraspMissed => "missed",
                    Outcome::Dropped => "dropped",
                    _ => "executed",
                };
                out.set_item("outcome", name)?;
                out.set_item("at_m", py.None())?;
            }
            Outcome::Unreachable { at_m } => {
                out.set_item("outcome", "unreachable")?;
                out.set_item("at_m", at_m.to_vec())?;
            }
        }
        let during = PyList::empty(py);
        for frame in execution.during {
            let views = PyList::empty(py);
            for v in frame {
                views.append(view_dict(py, v)?)?;
            }
            during.append(views)?;
        }
        out.set_item("during", during)?;
        Ok(out)
    }

    /// error_m() -> float: the ground-truth mean distance of the objects'
    /// surface points to their goal poses, metres (judging only).
    fn error_m(&self) -> PyResult<f64> {
        self.with(|r| r.error_m())?.to_py()
    }
}

impl PySimRobot {
    fn with<R>(&self, f: impl FnOnce(&mut SimRobot) -> d3fields::Result<R>) -> PyResult<d3fields::Result<R>> {
        let mut r = self.inner.lock().map_err(|_| value_error("robot", "an earlier call panicked; make a new one"))?;
        Ok(f(&mut r))
    }
}
