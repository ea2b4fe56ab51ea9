"""Type stubs of the compiled core ``d3fields._core``.

Shapes are given as (N, 3) etc.; units are metres and pixels. Every argument
typed ``ArrayLike`` accepts any array-like: C-contiguous float32 (uint16 for
labels) is read in place, anything else is converted once. Wrong shapes raise
``ValueError``, wrong dtypes ``TypeError``, both naming the argument.
A default written ``...`` is the Rust library's: ``defaults()`` lists them all,
and passing None is the same as leaving the argument out.
"""

from os import PathLike
from types import TracebackType
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Type, Union, final

from typing_extensions import Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "__version__",
    "MAX_VIEWS",
    "simd_level",
    "Camera",
    "View",
    "Field",
    "Grid",
    "Tabletop",
    "Keypoints",
    "Tracker",
    "GoalImage",
    "GoalCost",
    "sample_keypoints",
    "farthest_point_sampling",
    "goal_correspondence",
    "corner_cameras",
    "w1_cameras",
    "Sim",
    "SimRobot",
    "Controller",
    "Mesh",
    "Pca",
    "associate",
    "write_point_cloud_ply",
    "Recorder",
    "Replay",
    "ReferenceLayout",
    "Ros2Bag",
    "Ros2Frames",
    "load_reference_frame",
    "write_reference_frame",
    "color_features",
    "smooth_depth",
    "correspondence_pck",
    "PushDynamics",
    "PushPlanner",
    "reference_camera",
    "rearrange_task",
    "render_goals",
    "rearrange",
    "rearrange_tasks",
    "benchmark_units",
    "benchmark_episode",
    "benchmark_report",
    "rearrange_bench",
    "push_data_shards",
    "generate_push_shard",
    "defaults",
]
__version__: str
#: The most views a Field takes.
MAX_VIEWS: int

@final
class Camera:
    """A pinhole camera (OpenCV optical frame) with a (4, 4) world→camera pose."""

    def __new__(
        cls,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        width: int,
        height: int,
        world_to_camera: ArrayLike,
    ) -> Self:
        """fx, fy, cx, cy in pixels; image size W × H; world_to_camera (4, 4)."""
    @staticmethod
    def look_at(
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        width: int,
        height: int,
        eye: ArrayLike,
        target: ArrayLike,
        up: Optional[ArrayLike] = None,
    ) -> Camera:
        """A camera at eye (3,) looking at target (3,), image up near up (3,) (default +z)."""
    @property
    def fx(self) -> float:
        """Focal length along x, pixels."""
    @property
    def fy(self) -> float:
        """Focal length along y, pixels."""
    @property
    def cx(self) -> float:
        """Principal point x, pixels."""
    @property
    def cy(self) -> float:
        """Principal point y, pixels."""
    @property
    def width(self) -> int:
        """Image width W, pixels."""
    @property
    def height(self) -> int:
        """Image height H, pixels."""
    @property
    def intrinsic_matrix(self) -> NDArray[np.float64]:
        """(3, 3) K."""
    @property
    def world_to_camera(self) -> NDArray[np.float64]:
        """(4, 4) world→camera transform."""
    @property
    def camera_to_world(self) -> NDArray[np.float64]:
        """(4, 4) camera→world transform (the camera's pose)."""
    @property
    def center(self) -> NDArray[np.float64]:
        """(3,) camera centre in the world, metres."""
    def project(self, points: ArrayLike) -> Tuple[NDArray[np.float64], NDArray[np.float64]]:
        """points (N, 3) -> (uv (N, 2) pixels, z (N,) metres)."""

@final
class View:
    """One observation: camera, depth (H, W), features (h, w, C), masks, colour."""

    def __new__(
        cls,
        camera: Camera,
        depth: ArrayLike,
        features: ArrayLike,
        masks: ArrayLike,
        color: Optional[ArrayLike] = None,
        num_instances: Optional[int] = None,
    ) -> Self:
        """depth (H, W) metres; features (h, w, C); masks (H, W) integer labels
        or (h, w, M) probabilities; color (H, W, 3) or None."""
    @property
    def camera(self) -> Camera:
        """The camera."""
    @property
    def height(self) -> int:
        """Image height H."""
    @property
    def width(self) -> int:
        """Image width W."""
    @property
    def channels(self) -> int:
        """Descriptor channels C."""
    @property
    def num_instances(self) -> int:
        """Instance channels M."""
    @property
    def grid_shape(self) -> Tuple[int, int]:
        """Descriptor grid (h, w)."""
    @property
    def features_dtype(self) -> str:
        """"float32" or "float16" storage."""
    @property
    def has_color(self) -> bool:
        """Whether the view carries colour."""
    @property
    def depth(self) -> NDArray[np.float32]:
        """(H, W) depth, metres (a copy)."""
    @property
    def features(self) -> NDArray[np.float32]:
        """(h, w, C) descriptors (a copy)."""
    @property
    def masks(self) -> NDArray[np.generic]:
        """(H, W) uint16 labels or (h, w, M) float32 probabilities (a copy)."""
    @property
    def color(self) -> Optional[NDArray[np.float32]]:
        """(H, W, 3) colour (a copy) or None."""

@final
class Grid:
    """A regular grid covering [min, max) at step; x fastest, volume shape (nz, ny, nx)."""

    def __new__(cls, bounds: ArrayLike, step: float) -> Self:
        """bounds (2, 3) [[xmin, ymin, zmin], [xmax, ymax, zmax]], step in metres."""
    @property
    def min(self) -> NDArray[np.float32]:
        """(3,) first node."""
    @property
    def step(self) -> float:
        """Node spacing, metres."""
    @property
    def dims(self) -> Tuple[int, int, int]:
        """(nx, ny, nz)."""
    @property
    def shape(self) -> Tuple[int, int, int]:
        """(nz, ny, nx)."""
    def __len__(self) -> int: ...
    def points(self) -> NDArray[np.float32]:
        """(N, 3) nodes, x fastest."""

@final
class Field:
    """The fused field F(x) -> (d, f, p[, colour]) over several views."""

    def __new__(
        cls,
        views: Sequence[View],
        mu: Optional[float] = ...,
        delta: Optional[float] = ...,
        depth_interp: Optional[str] = ...,
        min_depth_m: Optional[float] = ...,
        max_depth_m: Optional[float] = ...,
        simd: Optional[str] = None,
        noise_truncation: Optional[Union[bool, Tuple[float, float, float]]] = ...,
    ) -> Self:
        """views: 1 to MAX_VIEWS Views; mu metres; depth_interp "nearest" | "bilinear";
        readings outside [min_depth_m, max_depth_m] metres are no reading;
        simd None | "scalar" | "avx2" | "avx512"; noise_truncation True (the
        library's sensor model, read back by .noise_truncation) or (k,
        sigma_0_m, sigma_per_m2): view i's truncation at a point of depth z is
        max(mu, k * (sigma_0_m + sigma_per_m2 * z**2))."""
    @property
    def channels(self) -> int:
        """Descriptor channels C."""
    @property
    def num_instances(self) -> int:
        """Instance channels M."""
    @property
    def has_color(self) -> bool:
        """Whether the views carry colour."""
    @property
    def num_views(self) -> int:
        """Number of views."""
    @property
    def mu(self) -> float:
        """Truncation distance, metres."""
    @property
    def noise_truncation(self) -> Optional[Tuple[float, float, float]]:
        """(k, sigma_0_m, sigma_per_m2), or None for a fixed mu."""
    @property
    def delta(self) -> float:
        """Denominator regulariser."""
    @property
    def depth_interp(self) -> str:
        """"nearest" or "bilinear"."""
    @property
    def min_depth_m(self) -> float:
        """Readings nearer than this are no reading, metres."""
    @property
    def max_depth_m(self) -> float:
        """Readings farther than this are no reading, metres (inf: none)."""
    @property
    def simd(self) -> str:
        """Instruction set in use."""
    @property
    def views(self) -> List[View]:
        """The views (copies)."""
    def geometry(self, points: ArrayLike) -> Tuple[NDArray[np.float32], NDArray[np.bool_]]:
        """points (N, 3) -> (d (N,) metres, valid (N,))."""
    def query(
        self,
        points: ArrayLike,
        features: Optional[bool] = ...,
        masks: Optional[bool] = ...,
        color: Optional[bool] = ...,
        indices: Optional[ArrayLike] = None,
    ) -> Dict[str, NDArray[np.generic]]:
        """points (N, 3) -> {"d": (N,), "valid": (N,), "features": (N, C),
        "masks": (N, M), "color": (N, 3)} as asked."""
    def backward(
        self,
        points: ArrayLike,
        grad_d: Optional[ArrayLike] = None,
        grad_f: Optional[ArrayLike] = None,
        grad_p: Optional[ArrayLike] = None,
    ) -> NDArray[np.float32]:
        """dL/dx (N, 3) from grad_d (N,), grad_f (N, C), grad_p (N, M)."""
    def reference(self, points: ArrayLike) -> Dict[str, NDArray[np.generic]]:
        """The float64 reference evaluation: d, valid, features, masks, weight[, color]."""
    def grid(
        self, bounds: ArrayLike, step: float
    ) -> Tuple[Grid, NDArray[np.float32], NDArray[np.bool_]]:
        """(Grid(bounds, step), d (nz, ny, nx), valid (nz, ny, nx))."""
    def bounds(
        self,
        min_depth_m: Optional[float] = None,
        max_depth_m: Optional[float] = None,
        margin_m: Optional[float] = ...,
    ) -> NDArray[np.float32]:
        """(2, 3) [[xmin, ymin, zmin], [xmax, ymax, zmax]]: the box of the readings
        within the depth range (None: the field's) grown by margin_m."""
    def mesh(
        self,
        bounds: Optional[ArrayLike] = None,
        step: Optional[float] = ...,
        iso: Optional[float] = ...,
        normals: Optional[str] = ...,
        features: Union[None, bool, str, Pca, ArrayLike] = ...,
        masks: Optional[bool] = ...,
        color: Optional[bool] = ...,
        dense: Optional[bool] = ...,
        margin_steps: Optional[float] = ...,
        max_blocks: Optional[int] = ...,
    ) -> Mesh:
        """Marching cubes of d = iso (metres) on a step-metre lattice over bounds
        (None: the data's bounds) with vertex attributes; normals "central" |
        "analytic"; sparse 8^3 blocks around the readings unless dense=True;
        features True | False | "pca" | a Pca | a (k, C) projection matrix."""
    def project(self, projection: Union[Pca, ArrayLike]) -> Field:
        """The field fused from the projected maps P f_i (k channels): exactly P f(x)."""

@final
class Mesh:
    """A triangle mesh of the field's level set with per-vertex attributes."""

    @property
    def num_vertices(self) -> int:
        """V."""
    @property
    def num_faces(self) -> int:
        """F."""
    @property
    def bounds(self) -> NDArray[np.float32]:
        """(2, 3) the region meshed, metres."""
    @property
    def nodes_evaluated(self) -> int:
        """Nodes at which the field was evaluated."""
    @property
    def blocks(self) -> int:
        """8^3-node blocks allocated (0 when dense)."""
    @property
    def empty_reason(self) -> Optional[str]:
        """Why the mesh has no triangles; None when it has some."""
    @property
    def vertices(self) -> NDArray[np.float32]:
        """(V, 3) metres, world frame."""
    @property
    def faces(self) -> NDArray[np.uint32]:
        """(F, 3) vertex indices."""
    @property
    def normals(self) -> NDArray[np.float32]:
        """(V, 3) unit normals along grad d."""
    @property
    def features(self) -> NDArray[np.float32]:
        """(V, C) descriptors, or (V, k) projected ones."""
    @property
    def pca(self) -> Optional[Pca]:
        """The PCA of features="pca" or the Pca given as features; None otherwise."""
    @property
    def pca_colors(self) -> NDArray[np.uint8]:
        """(V, 3) PCA colours (background grey) for features="pca" or a Pca."""
    @property
    def masks(self) -> NDArray[np.float32]:
        """(V, M) instance probabilities."""
    @property
    def instances(self) -> NDArray[np.uint16]:
        """(V,) argmax instance (0 = background)."""
    @property
    def colors(self) -> NDArray[np.float32]:
        """(V, 3) colour in [0, 1]."""
    def open_edges(self) -> NDArray[np.uint32]:
        """(E, 2) edges used by one triangle."""
    def save_ply(
        self,
        path: Union[str, PathLike[str]],
        colors: Union[None, str, ArrayLike] = None,
        pca: Optional[Pca] = None,
    ) -> None:
        """Binary PLY (x y z, nx ny nz[, red green blue]; faces); colors None |
        "instances" | "pca" | "color" | (V, 3) uint8."""
    def __len__(self) -> int: ...

@final
class Pca:
    """A 3-component descriptor PCA with colour ranges."""

    @classmethod
    def fit(
        cls,
        features: ArrayLike,
        instances: Optional[ArrayLike] = None,
        max_samples: Optional[int] = ...,
        seed: Optional[int] = ...,
    ) -> Pca:
        """Fits on features (N, C), or on rows with instances (N,) != 0."""
    @classmethod
    def load(cls, path: Union[str, PathLike[str]]) -> Pca:
        """Reads a file written by save."""
    def save(self, path: Union[str, PathLike[str]]) -> None:
        """Writes mean, components, ranges (binary)."""
    @property
    def channels(self) -> int:
        """C."""
    @property
    def mean(self) -> NDArray[np.float32]:
        """(C,)."""
    @property
    def components(self) -> NDArray[np.float32]:
        """(3, C) unit rows."""
    @property
    def ranges(self) -> NDArray[np.float32]:
        """(3, 2) [min, max] per component."""
    def project(self, features: ArrayLike) -> NDArray[np.float32]:
        """(N, C) -> (N, 3)."""
    def colors(self, features: ArrayLike, instances: Optional[ArrayLike] = None) -> NDArray[np.uint8]:
        """(N, C) -> (N, 3) RGB bytes; background grey where instances == 0."""

def associate(
    segmentations: Sequence[Tuple[Any, ...]], voxel_m: Optional[float] = ..., iou: Optional[float] = ...
) -> List[NDArray[np.uint16]]:
    """Consensus instance ids: (camera, depth (H, W), labels (H, W)[, classes (L,)])
    per view -> relabelled (H, W) masks."""

@final
class Tabletop:
    """The core's analytic tabletop scene (a plane and three boxes)."""

    def __new__(cls, channels: Optional[int] = ..., seed: Optional[int] = ...) -> Self:
        """A scene with `channels` synthetic descriptor channels from `seed`."""
    @staticmethod
    def w1(channels: Optional[int] = ..., seed: Optional[int] = ...) -> Tabletop:
        """The W1 workload's scene (table at z = -0.15 m, four boxes)."""
    def with_motion(self, box: int, yaw: float, translation: ArrayLike) -> Tabletop:
        """A copy with box `box` rotated by yaw (rad) about its vertical axis, then moved by translation (3,)."""
    @property
    def motions(self) -> List[Tuple[float, Tuple[float, float, float]]]:
        """(yaw, translation) per box."""
    def object_to_world(self, box: int, points: ArrayLike) -> NDArray[np.float64]:
        """(N, 3) points of the box's original frame -> world, after its motion."""
    def world_to_object(self, box: int, points: ArrayLike) -> NDArray[np.float64]:
        """(N, 3) world points -> the box's original frame."""
    @property
    def table_z(self) -> float:
        """Table height, metres."""
    @property
    def channels(self) -> int:
        """Descriptor channels C."""
    @property
    def boxes(self) -> List[Tuple[Tuple[float, float, float], Tuple[float, float, float]]]:
        """((min), (max)) per box, metres; box k has label k + 1."""
    def render(self, camera: Camera, grid_rows: Optional[int] = ..., grid_cols: Optional[int] = ..., color: Optional[bool] = ...) -> View:
        """A View with exact depth, labels, descriptors and colour."""
    def descriptor(self, points: ArrayLike) -> NDArray[np.float32]:
        """(N, 3) -> (N, C) synthetic descriptors."""
    def cast(self, origin: ArrayLike, direction: ArrayLike) -> Optional[Tuple[float, int]]:
        """First hit (distance, label) along a ray, or None."""

@final
class Keypoints:
    """Keypoints of one instance: points (n, 3) metres and descriptors (n, C)."""

    def __new__(cls, instance: int, points: ArrayLike, descriptors: ArrayLike) -> Self:
        """instance channel; points (n, 3); descriptors (n, C)."""
    @property
    def instance(self) -> int:
        """Instance channel."""
    @property
    def channels(self) -> int:
        """Descriptor channels C."""
    @property
    def points(self) -> NDArray[np.float32]:
        """(n, 3) positions (a copy)."""
    @property
    def descriptors(self) -> NDArray[np.float32]:
        """(n, C) descriptors (a copy)."""
    def __len__(self) -> int: ...

def sample_keypoints(
    field: Field,
    instance: int,
    bounds: ArrayLike,
    count: Optional[int] = ...,
    max_abs_d: Optional[float] = ...,
    min_instance_probability: Optional[float] = ...,
    coarse_step: Optional[float] = ...,
    fine_step: Optional[float] = ...,
    seed: Optional[int] = ...,
) -> Keypoints:
    """Up to `count` keypoints on instance `instance`'s surface inside bounds (2, 3)."""

def farthest_point_sampling(points: ArrayLike, count: int, seed: Optional[int] = ...) -> NDArray[np.int64]:
    """Indices of min(count, N) points chosen by farthest-point sampling."""

@final
class Tracker:
    """Tracks keypoints of several instances through frames (Adam on the field)."""

    def __new__(
        cls,
        lr: Optional[float] = ...,
        lr_final: Optional[float] = ...,
        iterations: Optional[int] = ...,
        descriptor_weight: Optional[float] = ...,
        distance_weight: Optional[float] = ...,
        regularizer_weight: Optional[float] = ...,
        mode: Optional[str] = ...,
        rigidity_weight: Optional[float] = ...,
        neighbours: Optional[int] = ...,
        offset_lr: Optional[float] = ...,
    ) -> Self:
        """mode "rigid" | "non_rigid"; the last three are for non-rigid mode."""
    def add(self, keypoints: Keypoints) -> int:
        """Starts a track; returns its index."""
    @property
    def num_tracks(self) -> int:
        """Number of tracks."""
    def points(self, track: int) -> NDArray[np.float32]:
        """(n, 3) current keypoints of a track."""
    def instance(self, track: int) -> int:
        """A track's instance channel."""
    def step(self, field: Field) -> List[Dict[str, Any]]:
        """Tracks into the frame of `field`; per track loss_before, loss_after,
        valid_fraction, translation (3,), rotation (3,)."""

@final
class GoalImage:
    """A goal image's (h, w, C) descriptors tiling a width × height image, optional labels."""

    def __new__(cls, features: ArrayLike, width: int, height: int, labels: Optional[ArrayLike] = None) -> Self:
        """features (h, w, C); labels (height, width) integers or None."""
    def cell_center(self, i: int, j: int) -> Tuple[float, float]:
        """Pixel coordinates of cell (i, j)'s centre."""
    @property
    def cell_width(self) -> float:
        """Cell width, pixels."""

def goal_correspondence(
    goal: GoalImage, keypoint_descriptors: ArrayLike, scale: Optional[float] = ..., instance: Optional[int] = None
) -> Dict[str, NDArray[np.float32]]:
    """Eq. 7: {"points": (n, 2) pixels, "confidence": (n,), "spread": (n,) pixels}."""

@final
class GoalCost:
    """Eq. 8: sum over terms of w_j |pi(s_j) - g_j|^2 in reference cameras."""

    def __new__(
        cls, n_keypoints: int, terms: Sequence[Tuple[Camera, ArrayLike, ArrayLike, ArrayLike]]
    ) -> Self:
        """terms: (camera, keypoint_indices (k,), goal_px (k, 2), weights (k,))."""
    @property
    def n_keypoints(self) -> int:
        """Keypoints per set."""
    @property
    def num_terms(self) -> int:
        """Number of terms."""
    def cost(self, keypoints: ArrayLike) -> float:
        """Cost of one (n, 3) keypoint set, pixels^2."""
    def cost_and_gradient(self, keypoints: ArrayLike) -> Tuple[float, NDArray[np.float32]]:
        """(cost, dc/ds (n, 3))."""
    def cost_batch(self, sets: ArrayLike) -> NDArray[np.float32]:
        """(B, n, 3) -> (B,) costs."""

def w1_cameras(width: Optional[int] = ..., height: Optional[int] = ..., f: Optional[float] = ...) -> List[Camera]:
    """The W1 workload's four corner cameras."""

def corner_cameras(
    width: Optional[int] = ..., height: Optional[int] = ..., f: Optional[float] = ..., distance: Optional[float] = ..., height_m: Optional[float] = ...
) -> List[Camera]:
    """The four corner cameras of the reference workload."""

#: An object of a Sim: a category name ("box", "t_block", "mug", "shoe",
#: "debris") or (name, x, y, yaw) placing its centre at (x, y) m with yaw rad.
#: One camera's images as a Controller takes them and a SimRobot gives them:
#: "camera" (Camera, robot base frame), "depth" (H, W) metres, "rgb" (H, W, 3)
#: in [0, 1] (optional), "features" (h, w, C) float32, "labels" (H, W) ids,
#: "classes" (class of each id; optional), "robot_mask" (H, W) bool (optional).
_ViewDict = Dict[str, Any]

@final
class Controller:
    """The rearrangement loop as a controller fed with views from any source (the robot base frame, metres)."""

    def __new__(
        cls,
        goal_images: Sequence[Union[Tuple[GoalImage, Sequence[Tuple[int, int]]], Tuple[GoalImage, Sequence[Tuple[int, int]], Camera]]],
        classes: Sequence[Union[int, str]],
        ids: Optional[str] = None,
        workspace: Optional[Tuple[Tuple[float, float, float], Tuple[float, float, float]]] = None,
        dynamics: Optional[str] = None,
        push_budget: Optional[int] = None,
        samples: Optional[int] = None,
        iterations: Optional[int] = None,
        skill: Optional[str] = None,
    ) -> Self:
        """Goal images with their cameras, the class of each goal object, ids "consistent" or "per_view", the workspace box ((x0, y0, z0), (x1, y1, z1)), skill "push" or "pick_place"."""

    def act(self, views: Sequence[_ViewDict], last: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
        """The next decision: {"kind": "push", "id", "start_m", "end_m", "height_m", ...}, {"kind": "pick_place", "id", "grasp_m", "grasp_yaw_rad", "place_m", "place_yaw_rad", "opening_m", ...} or {"kind": "done", "reason"}; `last` is the previous decision's report (as SimRobot.execute returns it)."""

    @property
    def keypoints(self) -> NDArray[np.float32]:
        """The tracked keypoints, (N, 3), metres."""

    @property
    def goal_points(self) -> NDArray[np.float32]:
        """The keypoints' goal points, (G, 3): goal (x, y) at each constrained keypoint's height, metres."""

    @property
    def cost(self) -> float:
        """The goal cost now, pixels²."""

    @property
    def cost_floor(self) -> float:
        """The floor of the goal cost perception leaves, pixels²; the controller stops within floor_margin_px² of it."""

    @property
    def rejected_plans(self) -> int:
        """Plans not executed because the pusher would touch no object."""

    @property
    def unreachable_attempts(self) -> int:
        """Decisions the arm reported unreachable (and grasps beyond the workspace box)."""

    @property
    def history(self) -> List[Dict[str, Any]]:
        """The recorded steps ("push", "cost_before", "predicted_cost", "cost_after", "cost_floor", "moved_m", "redetected", "executed", "planning_s")."""

@final
class SimRobot:
    """The simulator as one robot: a task's seeded scene, its corner cameras and the Gen3 with the task's pusher or gripper."""

    def __new__(cls, task: Optional[str] = None, seed: Optional[int] = None, ids: Optional[str] = None) -> Self:
        """The task's scene at its start; ids "sim" or "segmenter"."""

    def observe(self) -> List[_ViewDict]:
        """The corner cameras' view dicts now."""

    def execute(self, decision: Dict[str, Any]) -> Dict[str, Any]:
        """Runs a push or pick_place decision: {"decision", "outcome" ("executed" | "unreachable" | "missed" | "dropped"), "at_m", "during"}."""

    def error_m(self) -> float:
        """Ground truth: the objects' mean distance to their goal poses, metres (judging only)."""

_ObjectArg = Union[str, Tuple[str, float, float, float]]

@final
class Sim:
    """The rapier tabletop with a Gen3 arm and four corner cameras (synthetic descriptors)."""

    def __new__(
        cls,
        seed: Optional[int] = ...,
        objects: Optional[Sequence[_ObjectArg]] = None,
        debris_count: Optional[int] = None,
        pusher_radius_m: Optional[float] = ...,
        pusher_width_m: Optional[float] = ...,
        gripper: Optional[bool] = None,
    ) -> Self:
        """A seeded, settled scene; objects default to ["shoe", "mug"] (instance ids 1, 2, ...).

        gripper: True puts a parallel-jaw gripper (140 mm stroke) in place of the rod; pushes use the
        closed fingers, and pick_place works.

        pusher_radius_m: the arm's pusher rod radius in [0.002, 0.08] m.
        pusher_width_m: in (0, 0.3] m, a flat paddle this wide and 2 * pusher_radius_m thick
        replaces the rod, its face held across every push (the debris task uses 0.12 × 0.02 m);
        0 keeps the rod."""
    @property
    def seed(self) -> int:
        """The scene's seed."""
    @property
    def pusher_radius_m(self) -> float:
        """Radius of the arm's pusher rod, metres (a paddle's half thickness)."""
    @property
    def pusher_width_m(self) -> float:
        """Width of the arm's paddle, metres (0: the round rod)."""
    @property
    def objects(self) -> List[Dict[str, Any]]:
        """Per object: instance_id, category, mass_kg, half_extents_m (3,), scale, num_bodies."""
    @property
    def num_labels(self) -> int:
        """Label channels M of a view: table 0, objects, robot last."""
    @property
    def robot_label(self) -> int:
        """The robot's label."""
    @property
    def steps(self) -> int:
        """Physics steps taken (settling included)."""
    @property
    def dt_s(self) -> float:
        """Physics time step, seconds."""
    @property
    def cameras(self) -> List[Tuple[str, Camera]]:
        """The rig's (name, Camera), corner cameras first."""
    def add_camera(self, name: str, camera: Camera) -> None:
        """Adds a camera to the rig."""
    @staticmethod
    def top_down_camera(
        width: Optional[int] = ...,
        height: Optional[int] = ...,
        focal_px: Optional[float] = ...,
        target: Optional[ArrayLike] = None,
        height_m: Optional[float] = ...,
    ) -> Camera:
        """A camera height_m above target (3,) (default origin) looking down, image up = +y."""
    def render(
        self,
        camera: Camera,
        channels: Optional[int] = ...,
        grid_rows: Optional[int] = ...,
        grid_cols: Optional[int] = ...,
        depth_noise_m: Optional[float] = ...,
        dropout: Optional[float] = ...,
        seed: Optional[int] = ...,
    ) -> Dict[str, NDArray[np.generic]]:
        """{"depth": (H, W) f32 m, "labels": (H, W) u16, "rgb": (H, W, 3) f32,
        "features": (grid_rows, grid_cols, channels) f32}."""
    def views(
        self,
        channels: Optional[int] = ...,
        grid_rows: Optional[int] = ...,
        grid_cols: Optional[int] = ...,
        depth_noise_m: Optional[float] = ...,
        dropout: Optional[float] = ...,
        seed: Optional[int] = ...,
    ) -> List[View]:
        """One View per rig camera (labels with num_labels instances, colour)."""
    def step(self, n: Optional[int] = ...) -> None:
        """Advances the physics by n steps."""
    def pose(self, instance_id: int) -> NDArray[np.float64]:
        """(4, 4) object→world transform."""
    def keypoints(self, instance_id: int, points_in_object: ArrayLike) -> NDArray[np.float64]:
        """(N, 3) object-frame points -> (N, 3) world points."""
    def push(
        self, start: ArrayLike, end: ArrayLike, speed_m_s: Optional[float] = ..., height_m: Optional[float] = ...
    ) -> Dict[str, Any]:
        """Executes a push start (2,) -> end (2,); tip_path (K, 3), times_s (K,),
        planned_tip_path (P, 3), max_tracking_error_m, steps, sim_duration_s,
        planning_wall_s, physics_wall_s."""
    def pick_place(self, grasp: ArrayLike, grasp_yaw_rad: float, place: ArrayLike, place_yaw_rad: float) -> Dict[str, Any]:
        """With Sim(gripper=True): closes the TCP at grasp (3,) (fingers across the tool x axis at
        grasp_yaw_rad), carries, opens at place (3,) with place_yaw_rad; outcome ("placed",
        "missed", "dropped"), instance_id, grasp_opening_m, steps, sim_duration_s,
        planning_wall_s, physics_wall_s. ValueError (nothing moves) when out of reach."""
    @property
    def joint_positions(self) -> NDArray[np.float64]:
        """(7,) joint angles, radians."""

def write_point_cloud_ply(
    path: Union[str, PathLike[str]], points: ArrayLike, colors: Optional[ArrayLike] = None
) -> None:
    """Binary little-endian PLY: points (N, 3) float32, colors (N, 3) uint8 (default white)."""

_Path = Union[str, PathLike[str]]
#: A feature extractor: (H, W, 3) uint8 RGB -> (h, w, C) descriptors.
_Features = Callable[[NDArray[np.uint8]], ArrayLike]
#: A segmenter: (camera index, (H, W, 3) uint8 RGB) -> (H, W) integer labels.
_Labels = Callable[[int, NDArray[np.uint8]], ArrayLike]

@final
class Recorder:
    """An MCAP file with Foxglove schemas; times t_ns in nanoseconds."""

    def __new__(cls, path: _Path) -> Self:
        """Creates (truncates) the file; OSError if it cannot."""
    @property
    def path(self) -> str:
        """The file's path."""
    @property
    def finished(self) -> bool:
        """Whether finish() was called."""
    def log_views(self, t_ns: int, views: Sequence[View]) -> None:
        """Colour (rgb8), depth (32FC1 m), calibration and /tf of every view; ValueError for a view without colour."""
    def log_point_cloud(self, t_ns: int, points: ArrayLike, colors: ArrayLike) -> None:
        """(N, 3) world points, metres, with (N, 3) uint8 colours."""
    def log_mesh(self, t_ns: int, id: str, vertices: ArrayLike, faces: ArrayLike, colors: ArrayLike) -> None:
        """(V, 3) vertices, (F, 3) indices, (V, 3) uint8 colours as entity id."""
    def log_link_frames(self, t_ns: int, links: Sequence[Tuple[str, str, ArrayLike]]) -> None:
        """(parent, child, parent_from_child (4, 4)) on /tf."""
    def log_joint_states(self, t_ns: int, names: Sequence[str], positions: ArrayLike) -> None:
        """Joint positions (rad or m) by name."""
    def log_keypoints(
        self, t_ns: int, points: ArrayLike, radius_m: Optional[float] = ..., color: Optional[Tuple[int, int, int]] = ...
    ) -> None:
        """(N, 3) keypoints as spheres of radius_m; color RGB bytes (default red)."""
    def log_pushes(self, t_ns: int, pushes: ArrayLike) -> None:
        """(P, 2, 3) push start and end points, metres, as arrows."""
    def finish(self) -> None:
        """Writes the summary and closes the file."""
    def __enter__(self) -> Self: ...
    def __exit__(
        self,
        exc_type: Optional[Type[BaseException]],
        exc: Optional[BaseException],
        tb: Optional[TracebackType],
    ) -> bool: ...

@final
class Replay:
    """RGB-D frames of an MCAP recording (foxglove RawImage, CameraCalibration, FrameTransform(s))."""

    def __new__(cls, path: _Path) -> Self:
        """Reads and indexes the file; OSError if unreadable, ValueError if not MCAP."""
    @property
    def times_ns(self) -> List[int]:
        """Log times (ns) with a colour and a depth image."""
    def load(self, t_ns: int, features: Optional[_Features] = None) -> List[View]:
        """Views at t_ns; descriptors from features(rgb) or the colour stand-in."""

@final
class Ros2Bag:
    """A ROS 2 recording (rosbag2 MCAP, CDR sensor_msgs / tf2_msgs) read into views."""

    def __new__(
        cls,
        path: _Path,
        world_frame: Optional[str] = ...,
        tolerance_s: Optional[float] = ...,
        undistort: Optional[bool] = ...,
        resample_depth: Optional[bool] = ...,
        skip_bad: Optional[bool] = ...,
    ) -> Self:
        """Reads the file; OSError if unreadable, ValueError if not MCAP, corrupt, or without a camera."""
    @property
    def path(self) -> str:
        """The file."""
    @property
    def cameras(self) -> List[Dict[str, Any]]:
        """Per camera: name, color/depth/info topics, message counts, distorted, intrinsics."""
    @property
    def num_frames(self) -> int:
        """Number of synchronised frames."""
    @property
    def stamps_ns(self) -> List[int]:
        """Stamps (ns) of the synchronised frames."""
    @property
    def time_span_ns(self) -> Optional[Tuple[int, int]]:
        """(first, last) image stamp, ns."""
    @property
    def bad_messages(self) -> List[str]:
        """Messages unreadable at open (topic, index, reason)."""
    def frames(
        self,
        features: Optional[_Features] = None,
        labels: Optional[_Labels] = None,
        num_instances: Optional[int] = None,
    ) -> Ros2Frames:
        """An iterator of (stamp_ns, [View]) over the synchronised frames."""

@final
class Ros2Frames:
    """The frames of a Ros2Bag as (stamp_ns, [View])."""

    def __iter__(self) -> Self:
        """The iterator itself."""
    def __next__(self) -> Tuple[int, List[View]]:
        """The next frame; ValueError for a bad message unless skip_bad."""
    @property
    def skipped(self) -> List[str]:
        """Bad messages skipped so far."""
    @property
    def remaining(self) -> int:
        """Frames not yet decoded."""

@final
class ReferenceLayout:
    """camera_<i>/color/<t>.png, depth/<t>.png (mm), camera_extrinsics.npy, camera_params.npy."""

    def __new__(cls, root: _Path) -> Self:
        """Opens root; OSError if not a directory, ValueError without camera_0."""
    @property
    def root(self) -> str:
        """The root folder."""
    @property
    def num_cameras(self) -> int:
        """Number of cameras."""
    def frames(self) -> List[str]:
        """Frame names t, numerically sorted."""
    def camera(self, i: int, width: int, height: int) -> Camera:
        """Camera i from its .npy files."""
    def load_frame(
        self,
        t: str,
        features: Optional[_Features] = None,
        labels: Optional[_Labels] = None,
        num_instances: Optional[int] = None,
    ) -> List[View]:
        """Frame t of every camera as views."""

def load_reference_frame(
    root: _Path,
    t: str,
    features: Optional[_Features] = None,
    labels: Optional[_Labels] = None,
    num_instances: Optional[int] = None,
) -> List[View]:
    """ReferenceLayout(root).load_frame(t, ...)."""

def write_reference_frame(root: _Path, t: str, views: Sequence[View]) -> None:
    """Writes views (with colour) as frame t in the reference layout."""

def correspondence_pck(
    features: Optional[_Features] = None, descriptors: Optional[str] = ..., pairs: Optional[int] = ..., seed: Optional[int] = ...
) -> Dict[str, Any]:
    """SPair-style cross-instance PCK on the simulator's renders: {"thresholds", "mean", "categories": [{"category", "pairs", "points", "pck", "pair_pck01"}]}."""

def color_features(rgb: ArrayLike) -> NDArray[np.float32]:
    """The loaders' colour stand-in descriptor of an (H, W, 3) uint8 image: (⌈H/10⌉, ⌈W/10⌉, 3) cell mean colours − 0.5."""

def smooth_depth(
    depth: ArrayLike,
    sigma_0_m: Optional[float] = ...,
    sigma_per_m2: Optional[float] = ...,
    target_sigma_m: Optional[float] = ...,
    max_radius_px: Optional[int] = ...,
    gate_k: Optional[float] = ...,
) -> NDArray[np.float32]:
    """(H, W) depth in metres with each reading whose noise sigma_0_m + sigma_per_m2*z**2 exceeds target_sigma_m
    replaced by a plane fitted to its neighbours on the same surface; others unchanged."""

@final
class PushDynamics:
    """The learned push dynamics over keypoints (message-passing network)."""

    @classmethod
    def load(
        cls,
        path: Optional[_Path] = None,
        step_length_m: Optional[float] = ...,
        max_substeps: Optional[int] = ...,
        pusher_height_m: Optional[float] = ...,
        rigid: Optional[bool] = ...,
    ) -> "PushDynamics":
        """A safetensors checkpoint, or the shipped model when path is None."""
    def apply(self, keypoints: ArrayLike, instance_ids: ArrayLike, start: ArrayLike, end: ArrayLike) -> NDArray[np.float32]:
        """(N, 3) keypoints after a push start (2,) -> end (2,), metres."""
    def substeps(self, start: ArrayLike, end: ArrayLike) -> int:
        """Sub-steps of a push."""
    @property
    def step_length_m(self) -> float:
        """Pusher travel per sub-step, m."""
    @property
    def max_substeps(self) -> int:
        """Most sub-steps per push."""
    @property
    def pusher_height_m(self) -> float:
        """Pusher height, m."""
    @property
    def rigid(self) -> bool:
        """Per-instance rigid projection."""
    @property
    def hidden(self) -> int:
        """Hidden width H."""
    @property
    def num_params(self) -> int:
        """Number of network parameters."""

@final
class PushPlanner:
    """MPPI over pushes [sx, sy, ex, ey] (m) with PushDynamics and a GoalCost."""

    def __new__(
        cls,
        dynamics: PushDynamics,
        cost: GoalCost,
        instance_ids: ArrayLike,
        samples: Optional[int] = ...,
        horizon: Optional[int] = ...,
        lambda_: Optional[float] = ...,
        noise_std_m: Optional[Union[float, ArrayLike]] = ...,
        noise_covariance: Optional[ArrayLike] = None,
        noise_mean: Optional[ArrayLike] = None,
        noise_support_points: Optional[int] = None,
        noise_bandwidth: Optional[float] = ...,
        bounds: Optional[ArrayLike] = None,
        u_init: Optional[ArrayLike] = None,
        iterations: Optional[int] = ...,
        chunk_size: Optional[int] = ...,
        seed: Optional[int] = ...,
        running_weight: Optional[float] = ...,
        terminal_weight: Optional[float] = ...,
        sample_null_action: Optional[bool] = ...,
        sample_nominal: Optional[bool] = ...,
    ) -> Self:
        """noise_std_m: a float or (4,), metres; bounds (2, 4) lower/upper."""
    def command(self, keypoints: ArrayLike) -> NDArray[np.float32]:
        """(N, 3) keypoints -> the first push (4,), then warm-start shift."""
    @property
    def nominal(self) -> NDArray[np.float32]:
        """(T, 4) nominal pushes."""
    def set_nominal(self, nominal: ArrayLike) -> None:
        """Replaces the (T, 4) nominal sequence (clamped)."""
    def reset(self) -> None:
        """Back to u_init and the start of the random streams."""
    @property
    def costs(self) -> NDArray[np.float32]:
        """(K,) sample costs of the last round."""
    @property
    def weights(self) -> NDArray[np.float32]:
        """(K,) sample weights of the last round."""
    @property
    def sampled_actions(self) -> NDArray[np.float32]:
        """(K, T, 4) sampled push sequences of the last round."""
    @property
    def samples(self) -> int:
        """K."""
    @property
    def horizon(self) -> int:
        """T."""
    @property
    def n_keypoints(self) -> int:
        """N."""

def reference_camera() -> Camera:
    """The virtual reference camera of goals: top-down, 0.75 m above (-0.04, 0, 0), 640 × 480, f = 600."""

def rearrange_task(task: Optional[str] = ..., seed: Optional[int] = ...) -> Dict[str, Any]:
    """The seeded task: {"objects": [{"category", "start", "goal"}], "goal_images": [[object indices]], "skill": "push" or "pick_place", ...}; poses (x_m, y_m, yaw_rad)."""

def render_goals(task: Optional[str] = ..., seed: Optional[int] = ...) -> List[Dict[str, Any]]:
    """Goal images from the reference camera: "rgb" (480, 640, 3), "depth" (480, 640), "labels" (480, 640) uint16, "features" (48, 64, 64), "objects"."""

def rearrange(
    task: Optional[str] = ...,
    seed: Optional[int] = ...,
    dynamics: Optional[str] = ...,
    push_budget: Optional[int] = ...,
    samples: Optional[int] = None,
    iterations: Optional[int] = None,
    goal_images: Optional[Sequence[Union[Tuple[GoalImage, Sequence[Tuple[int, int]]], Tuple[GoalImage, Sequence[Tuple[int, int]], Camera]]]] = None,
    record: Optional[_Path] = None,
    ids: Optional[str] = None,
) -> Dict[str, Any]:
    """The rearrangement loop in the simulator (dynamics "gnn" or "sim"; "debris" with "gnn" only; the
    pick-and-place tasks "shoe_row" and "mug_pads" plan with the grasped object's rigid motion, and
    push_budget counts their pick-and-places); ids "segmenter" gives per-view, per-frame renumbered
    instance masks that the loop associates itself (default "sim"); returns errors (m), debris fractions inside the goal region, costs (px²), re-detections, unreachable attempts, pushes, before/after RGB."""

def simd_level() -> str:
    """The instruction set the field kernels use on this CPU when a ``Field`` is built without ``simd``: "scalar", "avx2" or "avx512"."""

def defaults() -> Dict[str, Dict[str, Any]]:
    """The default of every optional argument shown as ``...``, by callable ("Field", "Field.query", ...) and argument name, from the Rust library."""

def rearrange_tasks() -> List[str]:
    """Every task of the benchmark, in benchmark order."""

def benchmark_units(
    tasks: Optional[Sequence[str]] = ...,
    dynamics: Optional[Sequence[str]] = ...,
    first_seed: Optional[int] = ...,
    seeds: Optional[int] = ...,
) -> Tuple[List[Dict[str, Any]], List[str]]:
    """The benchmark's episodes ({"task", "seed", "dynamics"}) in rearrange_bench's order, and the pairs skipped."""

def benchmark_episode(
    task: str,
    seed: int,
    dynamics: str,
    push_budget: Optional[int] = ...,
    samples: Optional[int] = None,
    iterations: Optional[int] = None,
    ids: Optional[str] = None,
) -> Dict[str, Any]:
    """One benchmark episode's record (the dict rearrange_bench writes to its JSON)."""

def benchmark_report(units: Sequence[Dict[str, Any]], episodes: Sequence[Dict[str, Any]]) -> Tuple[str, str]:
    """The benchmark's Markdown table and JSON, in rearrange_bench's format."""

def rearrange_bench(
    tasks: Optional[Sequence[str]] = ...,
    dynamics: Optional[Sequence[str]] = ...,
    first_seed: Optional[int] = ...,
    seeds: Optional[int] = ...,
    push_budget: Optional[int] = ...,
    samples: Optional[int] = None,
    iterations: Optional[int] = None,
) -> Tuple[str, str]:
    """The whole benchmark in this process, one episode after another: (table, JSON)."""

def push_data_shards(
    sequences: int,
    categories: Optional[Sequence[str]] = ...,
    shard_size: Optional[int] = ...,
    seed_base: Optional[int] = ...,
    push_length_m: Optional[float] = ...,
) -> List[Dict[str, Any]]:
    """Push-data scenes cut into shards ({"name", "categories", "seed_base", "count", "push_length_m"})."""

def generate_push_shard(
    categories: Sequence[str],
    seed_base: int,
    count: int,
    push_length_m: float,
    name: Optional[str] = None,
) -> bytes:
    """One shard simulated: its data set as safetensors bytes (what train_dynamics --data reads)."""
