"""rosbag2 message definitions and builders for the tests that write ROS 2
bags with the PyPI package `mcap-ros2-support` (an implementation
independent of ours): `test_ros2.py`'s rig and `test_controller.py`'s
recorded frame."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Sequence, Tuple

import numpy as np

SEP = "=" * 80 + "\n"
HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
IMAGE = (
    "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\n"
    "uint8[] data\n" + SEP + HEADER + SEP + TIME
)
CAMERA_INFO = (
    "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\n"
    "float64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n"
    + SEP + HEADER + SEP + TIME + SEP
    + "MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n"
)
TF = (
    "geometry_msgs/TransformStamped[] transforms\n" + SEP
    + "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
    "geometry_msgs/Transform transform\n" + SEP + HEADER + SEP + TIME + SEP
    + "MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n" + SEP
    + "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n" + SEP
    + "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
)


def stamp(ns: int) -> Dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def quaternion(r: np.ndarray) -> Tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix (Shepperd's method)."""
    t = np.trace(r)
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        return ((r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s)
    i = int(np.argmax(np.diag(r)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = 0.25 * s
    q[j] = (r[j, i] + r[i, j]) / s
    q[k] = (r[k, i] + r[i, k]) / s
    q[3] = (r[k, j] - r[j, k]) / s
    return (q[0], q[1], q[2], q[3])


def transform(parent: str, child: str, t_ns: int, m: np.ndarray) -> Dict[str, Any]:
    x, y, z, w = quaternion(m[:3, :3])
    return {
        "header": {"stamp": stamp(t_ns), "frame_id": parent},
        "child_frame_id": child,
        "transform": {
            "translation": {"x": float(m[0, 3]), "y": float(m[1, 3]), "z": float(m[2, 3])},
            "rotation": {"x": float(x), "y": float(y), "z": float(z), "w": float(w)},
        },
    }


def camera_info(camera: Any, t_ns: int, frame_id: str) -> Dict[str, Any]:
    """A sensor_msgs/CameraInfo of an undistorted pinhole `camera`."""
    k = [camera.fx, 0.0, camera.cx, 0.0, camera.fy, camera.cy, 0.0, 0.0, 1.0]
    return {
        "header": {"stamp": stamp(t_ns), "frame_id": frame_id},
        "height": camera.height, "width": camera.width, "distortion_model": "plumb_bob", "d": [0.0] * 5, "k": k,
        "r": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], "p": k[:3] + [0.0] + k[3:6] + [0.0] + k[6:] + [0.0],
        "binning_x": 0, "binning_y": 0,
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }


def write_views(path: Path, views: Sequence[Any], t_ns: int, base_frame: str = "base_link") -> None:
    """One frame of `views` (d3fields.View, with colour; depth in whole
    millimetres) as a rosbag2 MCAP a RealSense rig would record: per camera
    `/cam_<i>/color/image_raw` (rgb8), `/cam_<i>/aligned_depth_to_color/image_raw`
    (16UC1, mm) and `camera_info`, the cameras' poses in `base_frame` on
    `/tf_static`."""
    from mcap_ros2.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        image = w.register_msgdef("sensor_msgs/msg/Image", IMAGE)
        info = w.register_msgdef("sensor_msgs/msg/CameraInfo", CAMERA_INFO)
        tf = w.register_msgdef("tf2_msgs/msg/TFMessage", TF)
        statics: List[Dict[str, Any]] = [
            transform(base_frame, f"cam_{i}_optical", t_ns, np.asarray(v.camera.camera_to_world))
            for i, v in enumerate(views)
        ]
        w.write_message("/tf_static", tf, {"transforms": statics}, log_time=t_ns, publish_time=t_ns)
        for i, v in enumerate(views):
            frame_id = f"cam_{i}_optical"
            w.write_message(f"/cam_{i}/color/camera_info", info, camera_info(v.camera, t_ns, frame_id),
                            log_time=t_ns, publish_time=t_ns)
            h, width = v.depth.shape
            header = {"stamp": stamp(t_ns), "frame_id": frame_id}
            rgb = np.round(np.clip(v.color, 0.0, 1.0) * 255.0).astype(np.uint8)
            msg = {"header": header, "height": h, "width": width, "encoding": "rgb8", "is_bigendian": 0,
                   "step": width * 3, "data": rgb.tobytes()}
            w.write_message(f"/cam_{i}/color/image_raw", image, msg, log_time=t_ns, publish_time=t_ns)
            depth = np.where(np.isfinite(v.depth), v.depth, 0.0)
            mm = np.round(depth * 1000.0).astype("<u2")
            msg = {"header": header, "height": h, "width": width, "encoding": "16UC1", "is_bigendian": 0,
                   "step": width * 2, "data": mm.tobytes()}
            w.write_message(f"/cam_{i}/aligned_depth_to_color/image_raw", image, msg, log_time=t_ns,
                            publish_time=t_ns)
        w.finish()
