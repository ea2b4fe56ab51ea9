"""D³Fields: a fused 3D descriptor field from several RGB-D views.

numpy in, numpy out. The heavy work runs in Rust with the GIL released.

* :class:`Camera` — pinhole intrinsics + (4, 4) world→camera pose.
* :class:`View` — depth (H, W), features (h, w, C), masks (H, W) labels or
  (h, w, M) probabilities, optional colour (H, W, 3).
* :class:`Field` — ``geometry``, ``query``, ``backward``, ``reference``,
  ``grid`` over a list of views.
* :class:`Grid` — a regular grid of query points.
* :func:`sample_keypoints`, :class:`Keypoints`, :class:`Tracker` — keypoints
  on an instance and their tracking through frames.
* :class:`GoalImage`, :func:`goal_correspondence`, :class:`GoalCost` — goal
  correspondence (Eq. 7) and the reference-camera cost (Eq. 8).
* :class:`Sim` — the rapier tabletop with a Gen3 arm: renders (depth,
  labels, RGB, synthetic descriptors), ``views()`` for a :class:`Field`,
  ``step``, ``pose``, ``keypoints``, ``push``.
* :meth:`Field.mesh` → :class:`Mesh` — marching cubes of the field with
  vertex normals, descriptors, instances; ``Mesh.save_ply``.
* :class:`Pca` — descriptor PCA colours (fit, project, colors, save/load).
* :func:`associate` — consensus instance ids across views.
* :func:`write_point_cloud_ply` — a coloured point cloud as binary PLY.
* :class:`Recorder`, :class:`Replay` — MCAP recordings with Foxglove
  schemas (views, point clouds, meshes, keypoints, pushes) and RGB-D frames
  loaded back into views.
* :class:`ReferenceLayout`, :func:`load_reference_frame`,
  :func:`write_reference_frame` — the reference implementation's data
  layout (colour/depth PNGs, extrinsics/intrinsics ``.npy``);
  :func:`color_features`, the loaders' colour stand-in descriptor;
  :func:`smooth_depth`, noise-aware smoothing of far, noisy depth.
* :class:`Ros2Bag` — ROS 2 recordings (rosbag2 MCAP: CDR images,
  CameraInfo, tf) as synchronised frames of views.
* :class:`PushDynamics`, :class:`PushPlanner` — the learned push dynamics
  over keypoints and MPPI planning of pushes towards a :class:`GoalCost`.
* :func:`rearrange`, :func:`rearrange_task`, :func:`render_goals`,
  :func:`reference_camera` — the zero-shot rearrangement loop in the
  simulator (goal image → field keypoints → MPPI pushes → Gen3), with goal
  descriptors from your own model if you like.
* :func:`rearrange_tasks`, :func:`benchmark_units`, :func:`benchmark_episode`,
  :func:`benchmark_report`, :func:`rearrange_bench` — the success benchmark
  as plain work units and its one table/JSON formatter;
  :func:`push_data_shards`, :func:`generate_push_shard` — push data for the
  dynamics model as shards of bytes.
* :mod:`d3fields.distributed` — both on Ray (``pip install d3fields[ray]``;
  ``ray`` is imported only there).
* :mod:`d3fields.features` — foundation-model feature extractors (DINOv2 via
  torch, if installed).
* :mod:`d3fields.models` — the paper's perception through ``transformers``
  (the extra ``d3fields[models]``): DINOv2 descriptors, Grounding DINO + SAM
  instance labels, and the loaders' ``features``/``labels`` callbacks.
* :mod:`d3fields.synthetic` — an analytic tabletop scene.
* :func:`defaults` — the default of every optional argument (shown as
  ``...`` in the signatures), as the Rust library defines it.
* :func:`simd_level` — the instruction set the field kernels use on this
  CPU; ``d3fields --version`` (or ``python -m d3fields``) prints it with the
  version, for bug reports.

Units: metres, pixels; images are row-major (H, W[, C]).
"""

from ._core import (
    MAX_VIEWS,
    Camera,
    Controller,
    Field,
    GoalCost,
    GoalImage,
    Grid,
    Keypoints,
    Mesh,
    Pca,
    PushDynamics,
    PushPlanner,
    Recorder,
    ReferenceLayout,
    Replay,
    Ros2Bag,
    Ros2Frames,
    Sim,
    SimRobot,
    Tracker,
    View,
    __version__,
    associate,
    benchmark_episode,
    benchmark_report,
    benchmark_units,
    color_features,
    smooth_depth,
    correspondence_pck,
    defaults,
    farthest_point_sampling,
    generate_push_shard,
    goal_correspondence,
    load_reference_frame,
    push_data_shards,
    rearrange,
    rearrange_bench,
    rearrange_task,
    rearrange_tasks,
    reference_camera,
    render_goals,
    sample_keypoints,
    simd_level,
    write_point_cloud_ply,
    write_reference_frame,
)
from . import distributed, features, models, synthetic

__all__ = [
    "MAX_VIEWS",
    "Camera",
    "View",
    "Field",
    "Grid",
    "Keypoints",
    "sample_keypoints",
    "farthest_point_sampling",
    "Tracker",
    "GoalImage",
    "goal_correspondence",
    "GoalCost",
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
    "simd_level",
    "distributed",
    "features",
    "models",
    "synthetic",
    "__version__",
]
