//! `Sim`: the rapier tabletop with the Gen3 arm (binds
//! [`sim_rapier::Scene`]): build a seeded scene, render RGB-D, labels and
//! synthetic descriptors, turn the rig's renderings into `View`s, step the
//! physics and execute pushes. No simulation logic lives here: every call
//! forwards to the simulator crate.

use d3fields_core::View;
use nalgebra::{Isometry3, Matrix4, Point3};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use sim_rapier::{
    CameraRig, Category, CornerRigParams, DepthNoise, DescriptorParams, GraspOutcome, GripperGeometry, ObjectSpec,
    PickPlace, PickPlaceParams, Push, PushParams, RenderParams, Scene, SceneSpec, centred_intrinsics,
};

use crate::camera::PyCamera;
use crate::convert::{self, Dim};
use crate::defaults;
use crate::error::{Names, ToPyNamed, ToPyResult, compute_long, type_error, value_error};
use crate::shared::Shared;
use crate::view::PyView;

/// The render parameters' library names and the keywords of `render` and
/// `views` that set them.
const RENDER_NAMES: &Names = &[
    ("RenderParams::depth_noise.sigma_m", "depth_noise_m"),
    ("RenderParams::depth_noise.dropout_probability", "dropout"),
    ("RenderParams::grid_rows/grid_cols", "grid_rows/grid_cols"),
    ("DescriptorParams::channels", "channels"),
];

/// Sim(seed=..., objects=None, debris_count=None, pusher_radius_m=..., pusher_width_m=...)
///
/// The simulated tabletop: a fixed 1.0 × 0.8 m table whose top is the plane
/// z = 0 (world frame, z up, metres), a Kinova Gen3 arm parked off its −x
/// edge, the objects, and a camera rig with the four corner cameras
/// `corner_0..3` (480 × 640, f = 600 px, 0.8 m out and 0.6 m up, looking at
/// the table centre).
///
/// * `seed`: seed of every random choice (placement, yaw, instance size and
///   colour, debris).
/// * `objects`: a sequence of category names (`"box"`, `"t_block"`,
///   `"mug"`, `"shoe"`, `"debris"`), placed at seeded free spots, or
///   `(name, x, y, yaw)` tuples placing the object's centre at (x, y) metres
///   with yaw radians; default `["shoe", "mug"]`. Instance ids (= labels)
///   are 1, 2, … in this order; 0 is the table and `num_labels - 1` the robot.
/// * `debris_count`: pieces of a `"debris"` object (1..=2000; default
///   seeded in 50..=300).
///
/// The scene is built and settled (360 physics steps) with the GIL released.
/// The same arguments give bit-identical scenes, renderings and pushes.
/// Raises `ValueError` for an unknown category or a placement that does not
/// fit, `TypeError` for entries of the wrong type.
///
/// The descriptors are **synthetic** stand-ins for DINOv2 features (a fixed
/// function of category and canonical object coordinates), not a model's.
///
/// A `Sim` may be shared between Python threads: renders run at once, and a
/// call that changes the scene (`step`, `push`, `pick_place`, `add_camera`)
/// waits for the calls in progress instead of failing. Long calls (`step`,
/// `push`, `pick_place`) stop at the next physics step on Ctrl-C and raise
/// `KeyboardInterrupt`, leaving the scene where the interrupt found it.
#[pyclass(frozen, name = "Sim", module = "d3fields")]
pub struct PySim {
    inner: Shared<Scene>,
}

/// The category named `name`, or `ValueError` naming `argument`.
pub(crate) fn category(name: &str, argument: &str) -> PyResult<Category> {
    Category::ALL.into_iter().find(|c| c.name() == name).ok_or_else(|| {
        let names: Vec<&str> = Category::ALL.iter().map(|c| c.name()).collect();
        value_error(argument, &format!("unknown category {name:?}, expected one of {}", names.join(", ")))
    })
}

/// The object specs of the `objects` argument.
fn object_specs(objects: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<ObjectSpec>> {
    let Some(objects) = objects.filter(|o| !o.is_none()) else {
        return Ok(vec![ObjectSpec::new(Category::Shoe), ObjectSpec::new(Category::Mug)]);
    };
    let expected = "expected a sequence of category names or (name, x, y, yaw) tuples";
    if objects.is_instance_of::<PyString>() {
        return Err(type_error("objects", &format!("{expected}, got a str")));
    }
    let iter =
        objects.try_iter().map_err(|_| type_error("objects", &format!("{expected}, got {}", objects.get_type())))?;
    let mut specs = Vec::new();
    for (i, item) in iter.enumerate() {
        let item = item?;
        let argument = format!("objects[{i}]");
        if let Ok(name) = item.cast::<PyString>() {
            specs.push(ObjectSpec::new(category(&name.to_cow()?, &argument)?));
        } else if let Ok((name, x, y, yaw)) = item.extract::<(String, f64, f64, f64)>() {
            specs.push(ObjectSpec::at(category(&name, &argument)?, x, y, yaw));
        } else {
            return Err(type_error(
                &argument,
                &format!(
                    "expected a category name or a (name, x, y, yaw) tuple of str and 3 floats, got {}",
                    item.get_type()
                ),
            ));
        }
    }
    Ok(specs)
}

/// `camera` as a core camera, or `TypeError` naming it.
fn camera_arg(camera: &Bound<'_, PyAny>) -> PyResult<d3fields_core::Camera> {
    Ok(camera
        .cast::<PyCamera>()
        .map_err(|_| type_error("camera", &format!("expected a d3fields.Camera, got {}", camera.get_type())))?
        .get()
        .inner
        .clone())
}

/// An instance id as the simulator's u16, or `ValueError` naming it.
fn instance_id(id: i64) -> PyResult<u16> {
    u16::try_from(id).map_err(|_| value_error("instance_id", &format!("{id} is not an instance id (0..=65535)")))
}

/// A (4, 4) row-major homogeneous matrix.
fn matrix4(iso: &Isometry3<f64>) -> Vec<f64> {
    let m: Matrix4<f64> = iso.to_homogeneous();
    m.transpose().as_slice().to_vec()
}

/// Rendering settings from the Python keywords (each one left out, and the
/// rest: [`RenderParams::default`]).
fn render_params(
    channels: Option<usize>,
    grid_rows: Option<usize>,
    grid_cols: Option<usize>,
    depth_noise_m: Option<f64>,
    dropout: Option<f64>,
    seed: Option<u64>,
) -> RenderParams {
    let d = RenderParams::default();
    RenderParams {
        descriptor: DescriptorParams { channels: channels.unwrap_or(d.descriptor.channels), ..d.descriptor },
        grid_rows: grid_rows.unwrap_or(d.grid_rows),
        grid_cols: grid_cols.unwrap_or(d.grid_cols),
        depth_noise: DepthNoise {
            sigma_m: depth_noise_m.unwrap_or(d.depth_noise.sigma_m),
            dropout_probability: dropout.unwrap_or(d.depth_noise.dropout_probability),
            seed: seed.unwrap_or(d.depth_noise.seed),
        },
        ..d
    }
}

/// Rows of three f64 as a flat vector.
fn flat3<'a>(points: impl Iterator<Item = &'a Point3<f64>>) -> Vec<f64> {
    points.flat_map(|p| [p.x, p.y, p.z]).collect()
}

#[pymethods]
impl PySim {
    /// A seeded, settled scene.
    #[new]
    #[pyo3(signature = (
        seed = None, objects = None, debris_count = None, pusher_radius_m = None, pusher_width_m = None, gripper = None
    ))]
    fn new(
        py: Python<'_>,
        seed: Option<u64>,
        objects: Option<&Bound<'_, PyAny>>,
        debris_count: Option<usize>,
        pusher_radius_m: Option<f64>,
        pusher_width_m: Option<f64>,
        gripper: Option<bool>,
    ) -> PyResult<Self> {
        let d = SceneSpec::default();
        let spec = SceneSpec {
            debris_count,
            pusher_radius_m: pusher_radius_m.unwrap_or(d.pusher_radius_m),
            pusher_width_m: pusher_width_m.unwrap_or(d.pusher_width_m),
            gripper: gripper.unwrap_or(false).then(GripperGeometry::default),
            ..SceneSpec::with_objects(seed.unwrap_or(d.seed), object_specs(objects)?)
        };
        let scene = compute_long(py, || Scene::new(&spec))?.to_py_named(&[
            ("SceneSpec::objects", "objects"),
            ("SceneSpec::pusher_radius_m", "pusher_radius_m"),
            ("SceneSpec::pusher_width_m", "pusher_width_m"),
        ])?;
        Ok(Self { inner: Shared::new(scene) })
    }

    /// The seed the scene was built from.
    #[getter]
    fn seed(&self, py: Python<'_>) -> PyResult<u64> {
        self.inner.read(py, |s| s.spec().seed)
    }

    /// Radius of the arm's pusher rod, metres.
    #[getter]
    fn pusher_radius_m(&self, py: Python<'_>) -> PyResult<f64> {
        self.inner.read(py, |s| s.spec().pusher_radius_m)
    }

    /// Width of the arm's paddle, metres (0: the round rod).
    #[getter]
    fn pusher_width_m(&self, py: Python<'_>) -> PyResult<f64> {
        self.inner.read(py, |s| s.spec().pusher_width_m)
    }

    /// The objects, in instance-id order: dicts with `instance_id` (int, its
    /// label), `category` (str), `mass_kg` (float), `half_extents_m`
    /// ((3,) tuple, object frame; for debris one piece's), `scale` (its
    /// seeded size factor) and `num_bodies` (1, or the debris pieces).
    #[getter]
    fn objects<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let objects = self.inner.read(py, |s| {
            s.objects()
                .iter()
                .map(|o| {
                    let h: [f64; 3] = o.bodies.first().map_or([0.0; 3], |b| b.geometry.half_extents_m.into());
                    (o.instance_id, o.category.name(), o.mass_kg, h, o.variation.scale, o.bodies.len())
                })
                .collect::<Vec<_>>()
        })?;
        objects
            .into_iter()
            .map(|(instance_id, category, mass_kg, h, scale, num_bodies)| {
                let d = PyDict::new(py);
                d.set_item("instance_id", instance_id)?;
                d.set_item("category", category)?;
                d.set_item("mass_kg", mass_kg)?;
                d.set_item("half_extents_m", (h[0], h[1], h[2]))?;
                d.set_item("scale", scale)?;
                d.set_item("num_bodies", num_bodies)?;
                Ok(d)
            })
            .collect()
    }

    /// Label channels M of a rendered view: the table (0), every object and
    /// the robot (the last label).
    #[getter]
    fn num_labels(&self, py: Python<'_>) -> PyResult<usize> {
        self.inner.read(py, |s| s.num_labels())
    }

    /// The robot's label in label images (number of objects + 1).
    #[getter]
    fn robot_label(&self, py: Python<'_>) -> PyResult<u16> {
        self.inner.read(py, |s| s.robot_label())
    }

    /// Physics steps taken since construction (settling included).
    #[getter]
    fn steps(&self, py: Python<'_>) -> PyResult<u64> {
        self.inner.read(py, |s| s.steps())
    }

    /// The physics time step, seconds.
    #[getter]
    fn dt_s(&self, py: Python<'_>) -> PyResult<f64> {
        self.inner.read(py, |s| s.dt_s())
    }

    /// The rig's cameras as (name, Camera), corner cameras first (copies).
    #[getter]
    fn cameras(&self, py: Python<'_>) -> PyResult<Vec<(String, PyCamera)>> {
        self.inner.read(py, |s| {
            s.camera_rig().cameras().iter().map(|c| (c.name.clone(), PyCamera { inner: c.camera.clone() })).collect()
        })
    }

    /// add_camera(name, camera)
    ///
    /// Adds `camera` to the rig under `name`; `views()` renders it too.
    fn add_camera(&self, py: Python<'_>, name: String, camera: &Bound<'_, PyAny>) -> PyResult<()> {
        let camera = camera_arg(camera)?;
        self.inner.write(py, |s| s.camera_rig_mut().add(name, camera))
    }

    /// Sim.top_down_camera(width=..., height=..., focal_px=..., target=(0, 0, 0), height_m=...) -> Camera
    ///
    /// A camera `height_m` metres straight above `target` (3,) looking down,
    /// image right = world +x and image up = world +y, with `fx = fy =
    /// focal_px` and the principal point at the image centre.
    #[staticmethod]
    #[pyo3(signature = (width = None, height = None, focal_px = None, target = None, height_m = None))]
    fn top_down_camera(
        width: Option<usize>,
        height: Option<usize>,
        focal_px: Option<f64>,
        target: Option<&Bound<'_, PyAny>>,
        height_m: Option<f64>,
    ) -> PyResult<PyCamera> {
        // The image of the corner cameras.
        let rig = CornerRigParams::default();
        let (width, height) = (width.unwrap_or(rig.width_px), height.unwrap_or(rig.height_px));
        let focal_px = focal_px.unwrap_or(rig.focal_px);
        let height_m = height_m.unwrap_or(defaults::TOP_DOWN_HEIGHT_M);
        let target = match target {
            Some(t) => {
                let t = convert::floats64(t, "target", &[Dim::Is(3)])?;
                Point3::from_slice(t.as_slice()?)
            }
            None => Point3::origin(),
        };
        let k = centred_intrinsics(focal_px, width, height).to_py_named(&[("fx", "focal_px"), ("fy", "focal_px")])?;
        Ok(PyCamera { inner: CameraRig::top_down(k, target, height_m).to_py()? })
    }

    /// render(camera, channels=..., grid_rows=..., grid_cols=..., depth_noise_m=..., dropout=..., seed=...) -> dict
    ///
    /// What `camera` (image W × H) sees now, ray cast with the GIL released:
    /// `depth` (H, W) float32 z-depth in metres (0 = no reading), `labels`
    /// (H, W) uint16 instance labels, `rgb` (H, W, 3) float32 in [0, 1] and
    /// `features` (grid_rows, grid_cols, channels) float32 synthetic
    /// descriptors. `depth_noise_m` is the standard deviation of Gaussian
    /// depth noise (metres), `dropout` the probability that a pixel reads 0,
    /// `seed` their seed. The arrays own the rendered buffers (no copy).
    #[pyo3(signature = (
        camera, channels = None, grid_rows = None, grid_cols = None, depth_noise_m = None, dropout = None, seed = None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn render<'py>(
        &self,
        py: Python<'py>,
        camera: &Bound<'py, PyAny>,
        channels: Option<usize>,
        grid_rows: Option<usize>,
        grid_cols: Option<usize>,
        depth_noise_m: Option<f64>,
        dropout: Option<f64>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let camera = camera_arg(camera)?;
        let params = render_params(channels, grid_rows, grid_cols, depth_noise_m, dropout, seed);
        let r = self.inner.read(py, |scene| scene.render(&camera, &params))?.to_py_named(RENDER_NAMES)?;
        let (h, w) = (r.height, r.width);
        let out = PyDict::new(py);
        out.set_item("depth", convert::owned(py, r.depth_m, &[h, w])?)?;
        out.set_item("labels", convert::owned(py, r.labels, &[h, w])?)?;
        out.set_item("rgb", convert::owned(py, r.rgb, &[h, w, 3])?)?;
        out.set_item("features", convert::owned(py, r.descriptors, &[r.grid_rows, r.grid_cols, r.channels])?)?;
        Ok(out)
    }

    /// views(channels=..., grid_rows=..., grid_cols=..., depth_noise_m=..., dropout=..., seed=...) -> list[View]
    ///
    /// Renders every rig camera (in `cameras` order) as a `View` with depth,
    /// the (grid_rows, grid_cols, channels) descriptors, the label image with
    /// `num_labels` instance channels and the colour, so that
    /// `Field(sim.views())` works. Arguments as for `render` (the same noise
    /// seed for every camera).
    #[pyo3(signature = (
        channels = None, grid_rows = None, grid_cols = None, depth_noise_m = None, dropout = None, seed = None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn views(
        &self,
        py: Python<'_>,
        channels: Option<usize>,
        grid_rows: Option<usize>,
        grid_cols: Option<usize>,
        depth_noise_m: Option<f64>,
        dropout: Option<f64>,
        seed: Option<u64>,
    ) -> PyResult<Vec<PyView>> {
        let params = render_params(channels, grid_rows, grid_cols, depth_noise_m, dropout, seed);
        let views = self
            .inner
            .read(py, |scene| -> sim_rapier::Result<Vec<View>> {
                let n = scene.num_labels();
                scene
                    .camera_rig()
                    .cameras()
                    .iter()
                    .map(|c| Ok(scene.render(&c.camera, &params)?.to_view(&c.camera, n)?))
                    .collect()
            })?
            .to_py_named(RENDER_NAMES)?;
        Ok(views.into_iter().map(|inner| PyView { inner }).collect())
    }

    /// step(n=...)
    ///
    /// Advances the physics by `n` steps of `dt_s` (GIL released). Raises
    /// `RuntimeError` if the physics diverged.
    #[pyo3(signature = (n = None))]
    fn step(&self, py: Python<'_>, n: Option<usize>) -> PyResult<()> {
        let n = n.unwrap_or(defaults::SIM_STEPS);
        self.inner.write_long(py, |scene| scene.step_n(n))?.to_py()
    }

    /// pose(instance_id) -> (4, 4) float64
    ///
    /// The object's object→world transform now (for debris: at the pieces'
    /// centroid, world-aligned). Raises `ValueError` for an unknown id.
    fn pose<'py>(&self, py: Python<'py>, instance_id: i64) -> PyResult<Bound<'py, PyAny>> {
        let id = self::instance_id(instance_id)?;
        let pose = self.inner.read(py, |s| s.pose_in_world(id))?.to_py()?;
        convert::owned(py, matrix4(&pose), &[4, 4])
    }

    /// keypoints(instance_id, points_in_object: (N, 3)) -> (N, 3) float64
    ///
    /// Ground-truth keypoints: object-frame points (metres) mapped to the
    /// world by the object's current pose.
    fn keypoints<'py>(
        &self,
        py: Python<'py>,
        instance_id: i64,
        points_in_object: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let id = self::instance_id(instance_id)?;
        let input = convert::floats64(points_in_object, "points_in_object", &[Dim::Any("N"), Dim::Is(3)])?;
        let pts: Vec<Point3<f64>> =
            convert::rows3(input.as_slice()?).iter().map(|p| Point3::new(p[0], p[1], p[2])).collect();
        let world = self.inner.read(py, |s| s.keypoints_in_world(id, &pts))?.to_py()?;
        convert::owned(py, flat3(world.iter()), &[world.len(), 3])
    }

    /// push(start: (2,), end: (2,), speed_m_s=..., height_m=...) -> dict
    ///
    /// Plans (IK) and executes a push of the pusher tip from `start` to `end`
    /// (x, y on the table, metres) at tip height `height_m` and speed
    /// `speed_m_s`, then returns the arm to its parked posture; the physics
    /// runs with the GIL released. Returns `tip_path` (K, 3) float64, the
    /// simulated tip per physics step, `times_s` (K,) since the push began,
    /// `planned_tip_path` (P, 3) (straight segments), and the floats
    /// `max_tracking_error_m`, `sim_duration_s`, `planning_wall_s`,
    /// `physics_wall_s` and the int `steps`. Raises `ValueError` (and moves
    /// nothing) if a waypoint is unreachable or a setting is invalid.
    #[pyo3(signature = (start, end, speed_m_s = None, height_m = None))]
    fn push<'py>(
        &self,
        py: Python<'py>,
        start: &Bound<'py, PyAny>,
        end: &Bound<'py, PyAny>,
        speed_m_s: Option<f64>,
        height_m: Option<f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let s = convert::floats64(start, "start", &[Dim::Is(2)])?;
        let e = convert::floats64(end, "end", &[Dim::Is(2)])?;
        let (s, e) = (s.as_slice()?, e.as_slice()?);
        let push = Push::new([s[0], s[1]], [e[0], e[1]]);
        let d = PushParams::default();
        let params = PushParams {
            speed_m_s: speed_m_s.unwrap_or(d.speed_m_s),
            tip_height_m: height_m.unwrap_or(d.tip_height_m),
            ..d
        };
        let report = self
            .inner
            .write_long(py, |scene| scene.execute_push(&push, &params))?
            .to_py_named(&[("PushParams::speed_m_s", "speed_m_s"), ("PushParams::tip_height_m", "height_m")])?;
        let k = report.tip_path_in_world.len();
        let times: Vec<f64> = report.tip_path_in_world.iter().map(|(t, _)| *t).collect();
        let out = PyDict::new(py);
        out.set_item("tip_path", convert::owned(py, flat3(report.tip_path_in_world.iter().map(|(_, p)| p)), &[k, 3])?)?;
        out.set_item("times_s", convert::owned(py, times, &[k])?)?;
        let p = report.planned_tip_path_in_world.len();
        out.set_item("planned_tip_path", convert::owned(py, flat3(report.planned_tip_path_in_world.iter()), &[p, 3])?)?;
        out.set_item("max_tracking_error_m", report.max_push_tracking_error_m)?;
        out.set_item("steps", report.steps)?;
        out.set_item("sim_duration_s", report.sim_duration_s)?;
        out.set_item("planning_wall_s", report.planning_wall_s)?;
        out.set_item("physics_wall_s", report.physics_wall_s)?;
        Ok(out)
    }

    /// Picks with the gripper (a `Sim(gripper=True)`): the TCP (fingertips'
    /// centre) closes at `grasp` (3,) metres with the tool `x` axis at
    /// `grasp_yaw_rad` (the fingers close across it), carries, and opens at
    /// `place` (3,) with yaw `place_yaw_rad`. Returns a dict: `outcome`
    /// ("placed", "missed" or "dropped"), `instance_id` (None when missed),
    /// `grasp_opening_m` (None when missed), `steps`, `sim_duration_s`,
    /// `planning_wall_s`, `physics_wall_s`. Raises `ValueError` (and moves
    /// nothing) without a gripper, for an unreachable waypoint or bad values.
    /// Releases the GIL.
    fn pick_place<'py>(
        &self,
        py: Python<'py>,
        grasp: &Bound<'py, PyAny>,
        grasp_yaw_rad: f64,
        place: &Bound<'py, PyAny>,
        place_yaw_rad: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let g = convert::floats64(grasp, "grasp", &[Dim::Is(3)])?;
        let p = convert::floats64(place, "place", &[Dim::Is(3)])?;
        let (g, p) = (g.as_slice()?, p.as_slice()?);
        let pick = PickPlace::new([g[0], g[1], g[2]], grasp_yaw_rad, [p[0], p[1], p[2]], place_yaw_rad);
        let report = self
            .inner
            .write_long(py, |scene| scene.execute_pick_place(&pick, &PickPlaceParams::default()))?
            .to_py_named(&[
            ("PickPlace::grasp_m", "grasp"),
            ("PickPlace::grasp_yaw_rad", "grasp_yaw_rad"),
            ("PickPlace::place_m", "place"),
            ("PickPlace::place_yaw_rad", "place_yaw_rad"),
        ])?;
        let (outcome, instance_id) = match report.outcome {
            GraspOutcome::Placed { instance_id } => ("placed", Some(instance_id)),
            GraspOutcome::Missed => ("missed", None),
            GraspOutcome::Dropped { instance_id } => ("dropped", Some(instance_id)),
        };
        let out = PyDict::new(py);
        out.set_item("outcome", outcome)?;
        out.set_item("instance_id", instance_id)?;
        out.set_item("grasp_opening_m", report.grasp_opening_m)?;
        out.set_item("steps", report.steps)?;
        out.set_item("sim_duration_s", report.sim_duration_s)?;
        out.set_item("planning_wall_s", report.planning_wall_s)?;
        out.set_item("physics_wall_s", report.physics_wall_s)?;
        Ok(out)
    }

    /// The robot's joint angles now, (7,) float64 radians.
    #[getter]
    fn joint_positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let q = self.inner.read(py, |s| s.robot_joint_positions())?.to_py()?;
        let n = q.len();
        convert::owned(py, q, &[n])
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        self.inner.read(py, |s| {
            let names: Vec<&str> = s.objects().iter().map(|o| o.category.name()).collect();
            format!(
                "Sim(seed={}, objects=[{}], cameras={}, steps={})",
                s.spec().seed,
                names.join(", "),
                s.camera_rig().cameras().len(),
                s.steps()
            )
        })
    }
}
