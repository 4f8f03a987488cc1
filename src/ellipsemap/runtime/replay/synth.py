"""Small synthetic recordings of a known world, for tests and demos: ROS 1 bags, ROS 2 bags
and CARMEN logs whose scans are ray-cast from world ellipses seen by a moving sensor.

    poses = [(0.1 * k, 0.0, 0.0) for k in range(20)]       # the sensor in the world, (x, y, yaw)
    write_ros2_bag("demo_bag", scans(poses, [[3, 1, 0, 0.3, 0.3]]), pose="odometry")
"""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np

from ellipsemap.geometry import ellipse_to_child
from ellipsemap.runtime.frames import ScanFrame
from ellipsemap.runtime.poses import yaw_to_quat
from ellipsemap.runtime.ros import build_message, frame_to_laser_scan_spec, header_spec
from ellipsemap.sensor import LidarGeometry

URG = LidarGeometry(
    angle_min=math.radians(-120),
    angle_increment=math.radians(360 / 1024),
    n_beams=683,
    range_min=0.02,
    range_max=5.6,
)


def scans(
    poses,
    ellipses,
    geometry: LidarGeometry = URG,
    t0: float = 100.0,
    dt: float = 0.1,
    noise: float = 0.0,
    seed: int = 0,
    frame_id: str = "laser",
):
    """One ``ScanFrame`` per sensor pose ``(x, y, yaw)``: the world ``ellipses (E, 5)`` ray-cast."""
    rng = np.random.default_rng(seed)
    e = np.asarray(ellipses, dtype=np.float64).reshape(-1, 5)
    out = []
    for k, pose in enumerate(poses):
        r = geometry.cast(ellipse_to_child(e, pose))
        if noise:
            r = r + rng.normal(0.0, noise, r.shape)
        r = np.where(np.isnan(r), np.inf, r)  # what a LaserScan says for no return
        out.append(
            ScanFrame(stamp=t0 + k * dt, ranges=r, geometry=geometry, pose=tuple(pose), frame_id=frame_id)
        )
    return out


def _pose_specs(frame: ScanFrame, world: str, child: str, kind: str) -> dict:
    x, y, yaw = frame.pose
    qx, qy, qz, qw = yaw_to_quat(yaw)
    pose = {
        "position": {"x": float(x), "y": float(y), "z": 0.0},
        "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
    }
    header = header_spec(frame.stamp, world)
    if kind == "pose":
        return {"header": header, "pose": pose}
    if kind == "odometry":
        return {"header": header, "child_frame_id": child, "pose": {"pose": pose}}
    return {
        "transforms": [
            {
                "header": header,
                "child_frame_id": child,
                "transform": {
                    "translation": {"x": float(x), "y": float(y), "z": 0.0},
                    "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
                },
            }
        ]
    }


POSE_TYPES = {
    "pose": "geometry_msgs/msg/PoseStamped",
    "odometry": "nav_msgs/msg/Odometry",
    "tf": "tf2_msgs/msg/TFMessage",
}


def _messages(ts, frames, topic, pose, pose_topic, world, base, scan_spec, pose_frames=None):
    """``(topic, msgtype, t_ns, message)`` in the order of ``frames``: each scan, its pose 1 ms
    before (the first ``pose_frames`` only). The recording times are increasing even where the
    header stamps are not."""
    t_ns = 0
    for k, frame in enumerate(frames):
        t_ns = max(int(round(frame.stamp * 1e9)), t_ns + 2_000_000)
        if pose and (pose_frames is None or k < pose_frames):
            child = base if pose == "tf" and base else frame.frame_id
            spec = _pose_specs(frame, world, child, pose)
            yield (pose_topic, POSE_TYPES[pose], t_ns - 1_000_000, build_message(ts, POSE_TYPES[pose], spec))
        spec = scan_spec(frame) if scan_spec else frame_to_laser_scan_spec(frame)
        yield topic, "sensor_msgs/msg/LaserScan", t_ns, build_message(ts, "sensor_msgs/msg/LaserScan", spec)


def _static_tf(ts, stamp, parent, child):
    spec = {
        "transforms": [
            {
                "header": header_spec(stamp, parent),
                "child_frame_id": child,
                "transform": {"rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            }
        ]
    }
    return build_message(ts, "tf2_msgs/msg/TFMessage", spec)


def write_ros2_bag(
    path,
    frames,
    topic="/scan",
    pose=None,
    pose_topic=None,
    world="odom",
    base=None,
    storage="sqlite3",
    scan_spec=None,
    pose_frames=None,
) -> Path:
    """A ROS 2 bag of ``frames`` as LaserScans; ``pose``: None, ``pose`` (PoseStamped),
    ``odometry`` or ``tf`` (world -> ``base`` or the scan frame; with ``base``, a static
    ``base -> scan frame`` identity on /tf_static)."""
    from rosbags.rosbag2 import StoragePlugin, Writer  # the replay extra: scans and CARMEN logs need none
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    pose_topic = pose_topic or {"pose": "/pose", "odometry": "/odom", "tf": "/tf", None: None}[pose]
    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
    with Writer(path, version=8, storage_plugin=plugin) as w:
        conns = {}

        def conn(t, m):
            if t not in conns:
                conns[t] = w.add_connection(t, m, typestore=ts)
            return conns[t]

        if pose == "tf" and base and frames:
            static = _static_tf(ts, frames[0].stamp, base, frames[0].frame_id)
            w.write(
                conn("/tf_static", "tf2_msgs/msg/TFMessage"),
                int(frames[0].stamp * 1e9) - 2_000_000,
                ts.serialize_cdr(static, "tf2_msgs/msg/TFMessage"),
            )
        conn(topic, "sensor_msgs/msg/LaserScan")
        for t, m, t_ns, msg in _messages(
            ts, frames, topic, pose, pose_topic, world, base, scan_spec, pose_frames
        ):
            w.write(conn(t, m), t_ns, ts.serialize_cdr(msg, m))
    return Path(path)


def write_ros1_bag(
    path,
    frames,
    topic="/scan",
    pose=None,
    pose_topic=None,
    world="odom",
    base=None,
    scan_spec=None,
    pose_frames=None,
) -> Path:
    """A ROS 1 bag of the same (message definitions from ROS Noetic)."""
    from rosbags.rosbag1 import Writer  # the replay extra, as in write_ros2_bag
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    if "tf2_msgs/msg/TFMessage" not in ts.fielddefs:
        ts.register(
            get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage")
        )
    pose_topic = pose_topic or {"pose": "/pose", "odometry": "/odom", "tf": "/tf", None: None}[pose]
    with Writer(path) as w:
        conns = {}

        def conn(t, m):
            if t not in conns:
                conns[t] = w.add_connection(t, m, typestore=ts)
            return conns[t]

        conn(topic, "sensor_msgs/msg/LaserScan")
        if pose == "tf" and base and frames:
            w.write(
                conn("/tf_static", "tf2_msgs/msg/TFMessage"),
                int(frames[0].stamp * 1e9) - 2_000_000,
                ts.serialize_ros1(
                    _static_tf(ts, frames[0].stamp, base, frames[0].frame_id), "tf2_msgs/msg/TFMessage"
                ),
            )
        for t, m, t_ns, msg in _messages(
            ts, frames, topic, pose, pose_topic, world, base, scan_spec, pose_frames
        ):
            w.write(conn(t, m), t_ns, ts.serialize_ros1(msg, m))
    return Path(path)


def carmen_line(frame: ScanFrame, no_return: float = 81.83) -> str:
    r = np.where(np.isfinite(frame.ranges), frame.ranges, no_return)
    x, y, th = frame.pose
    ranges = " ".join(f"{v:.3f}" for v in r)
    return (
        f"FLASER {len(r)} {ranges} {x:.6f} {y:.6f} {th:.6f} {x:.6f} {y:.6f} {th:.6f} "
        f"{frame.stamp:.6f} synth {frame.stamp:.6f}"
    )


def write_carmen_log(path, frames, gz: bool = False) -> Path:
    """A CARMEN log of ``frames`` (their geometry must be CARMEN's: ``carmen_geometry(n)``)."""
    text = "# synthetic CARMEN log\nPARAM robot_frontlaser_offset 0.0 synth 0\n"
    for f in frames:
        text += (
            f"ODOM {f.pose[0]:.6f} {f.pose[1]:.6f} {f.pose[2]:.6f} 0 0 0 {f.stamp:.6f} synth {f.stamp:.6f}\n"
        )
        text += carmen_line(f) + "\n"
    data = text.encode()
    Path(path).write_bytes(gzip.compress(data, mtime=0) if gz else data)
    return Path(path)
