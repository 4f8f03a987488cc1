"""The runtime as a ROS 2 node (``SituationAwarenessNode``, ``node_main``): LaserScan and robot
pose in, the map out as MarkerArray and JSON. ``rclpy`` and the ROS message packages are imported
only when a node is built, so this module imports anywhere."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ellipsemap.runtime.config import load_runtime_config
from ellipsemap.runtime.frames import ScanFrame
from ellipsemap.runtime.poses import pose6
from ellipsemap.runtime.ros.messages import laser_scan_to_frame, marker_specs, stamp_of
from ellipsemap.runtime.ros.serialise import map_to_json
from ellipsemap.runtime.situation_awareness import SituationAwareness

POSE_MESSAGES = {
    "pose": ("geometry_msgs.msg", "PoseStamped"),
    "pose_cov": ("geometry_msgs.msg", "PoseWithCovarianceStamped"),
    "odometry": ("nav_msgs.msg", "Odometry"),
}


def _pose_msg_to_pose6(msg):
    pose = msg.pose if hasattr(msg.pose, "position") else msg.pose.pose
    p, q = pose.position, pose.orientation
    return pose6((p.x, p.y, p.z), (q.x, q.y, q.z, q.w))


def _fill(msg, spec: dict):
    """Set an ``rclpy`` message's fields from nested dicts (nested messages exist already)."""
    for key, value in spec.items():
        if isinstance(value, dict):
            _fill(getattr(msg, key), value)
        else:
            setattr(msg, key, value)
    return msg


def _flatten_config(config: dict) -> dict:
    """``{"section.key": value}`` (and ``section.key.sub`` for a nested dict); None is left out."""
    out = {}
    for section, d in config.items():
        for key, value in (d or {}).items():
            if isinstance(value, dict):
                for sub, v in value.items():
                    if v is not None:
                        out[f"{section}.{key}.{sub}"] = v
            elif isinstance(value, (list, tuple)):
                if value:  # an empty list has no parameter type
                    out[f"{section}.{key}"] = list(value)
            elif value is not None:
                out[f"{section}.{key}"] = value
    return out


class SituationAwarenessNode:
    """The runtime as a ROS 2 node: LaserScan + robot pose in, the map out.

    Subscribes to ``scan_topic`` (``sensor_msgs/LaserScan``, sensor-data QoS) and, by
    ``pose_type``, to ``pose_topic`` (``pose``: ``geometry_msgs/PoseStamped``; ``pose_cov``:
    ``PoseWithCovarianceStamped``; ``odometry``: ``nav_msgs/Odometry``), or looks the scan's
    frame up in TF (``tf``: ``world_frame`` -> the scan's ``header.frame_id``), or takes the
    identity (``none``: a static scanner). Publishes, after each processed scan,
    ``markers_topic`` (``visualization_msgs/MarkerArray``) and ``json_topic``
    (``std_msgs/String``, the JSON of ``map_to_json``).

    Parameters: ``model`` (ONNX path, default ``exports/vgg.onnx``), ``classical`` (a classical
    detector name instead, e.g. ``sensor_aware``; used too when the model file is missing),
    ``config_dir`` (default ``conf/runtime``), the topics above, ``pose_type``, ``world_frame``
    (default: the pose messages' frame; with ``none``: the scan's), ``marker_height``, and every
    runtime setting as ``<section>.<key>`` with its default from the runtime config, e.g.
    ``mapping.confirm_hits``, ``perception.range_max``, ``input.calibration.yaw_deg``.

    Running it on a ROS 2 machine (Humble or newer; rclpy comes with ROS, not from PyPI)::

        source /opt/ros/humble/setup.bash
        python3 -m venv --system-site-packages ~/ellipsemap-venv   # so that rclpy is visible
        ~/ellipsemap-venv/bin/pip install ellipsemap               # or the dist/ bundle
        ~/ellipsemap-venv/bin/python -m ellipsemap.runtime.ros --ros-args \\
            -p model:=exports/vgg.onnx -p scan_topic:=/scan \\
            -p pose_topic:=/mavros/local_position/pose -p pose_type:=pose \\
            -p mapping.confirm_hits:=4
        # then in RViz: add a MarkerArray display on /ellipsemap/markers, fixed frame = world_frame
    """

    def __init__(self, node_name: str = "ellipsemap", sa=None, parameter_overrides=None):
        from rclpy.node import Node
        from rclpy.qos import qos_profile_sensor_data
        from std_msgs.msg import String
        from visualization_msgs.msg import Marker, MarkerArray

        self._Marker, self._MarkerArray, self._String = Marker, MarkerArray, String
        self.node = Node(node_name, parameter_overrides=parameter_overrides or [])
        log = self.node.get_logger()
        p = self._param
        config_dir = p("config_dir", "") or None
        base = load_runtime_config(config_dir)
        settings = {name: p(name, default) for name, default in _flatten_config(base).items()}
        overrides = self._overrides(base, settings)
        self.scan_topic = p("scan_topic", "scan")
        self.pose_type = p("pose_type", "pose")
        self.pose_topic = p("pose_topic", "pose")
        self.world_frame = p("world_frame", "") or None
        self.markers_topic = p("markers_topic", "ellipsemap/markers")
        self.json_topic = p("json_topic", "ellipsemap/map_json")
        self.marker_height = float(p("marker_height", 0.5))
        if self.pose_type not in (*POSE_MESSAGES, "tf", "none"):
            raise ValueError(f"pose_type={self.pose_type!r}: one of {sorted(POSE_MESSAGES)}, tf, none")
        self.sa = sa or self._build(
            p("model", "exports/vgg.onnx"), p("classical", ""), config_dir, overrides, log
        )

        self.markers_pub = self.node.create_publisher(MarkerArray, self.markers_topic, 10)
        self.json_pub = self.node.create_publisher(String, self.json_topic, 10)
        from sensor_msgs.msg import LaserScan

        self.node.create_subscription(LaserScan, self.scan_topic, self.on_scan, qos_profile_sensor_data)
        self._pose_frame = None
        self._tf = None
        if self.pose_type in POSE_MESSAGES:
            module, name = POSE_MESSAGES[self.pose_type]
            cls = getattr(__import__(module, fromlist=[name]), name)
            self.node.create_subscription(cls, self.pose_topic, self.on_pose, 50)
        elif self.pose_type == "tf":
            from tf2_ros import Buffer, TransformListener

            self._tf = Buffer()
            self._tf_listener = TransformListener(self._tf, self.node)
        self.bad_scans = 0
        log.info(
            f"ellipsemap: {self.scan_topic} + {self.pose_type} "
            f"{self.pose_topic if self.pose_type in POSE_MESSAGES else ''}"
            f" -> {self.markers_topic}, {self.json_topic}"
        )

    def _param(self, name, default):
        if not self.node.has_parameter(name):
            try:
                from rcl_interfaces.msg import ParameterDescriptor

                self.node.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True))
            except ImportError:
                self.node.declare_parameter(name, default)
        return self.node.get_parameter(name).value

    @staticmethod
    def _overrides(base: dict, settings: dict) -> dict:
        """``section__key`` overrides for the settings that differ from the runtime config."""
        out = {}
        for name, value in settings.items():
            parts = name.split(".")
            current = base.get(parts[0], {}).get(parts[1])
            if len(parts) == 3:
                if (current or {}).get(parts[2]) != value:
                    merged = dict(out.get(f"{parts[0]}__{parts[1]}", current or {}))
                    merged[parts[2]] = value
                    out[f"{parts[0]}__{parts[1]}"] = merged
            elif (list(current) if isinstance(current, (list, tuple)) else current) != (
                list(value) if isinstance(value, (list, tuple)) else value
            ):
                out[f"{parts[0]}__{parts[1]}"] = value
        return out

    @staticmethod
    def _build(model, classical, config_dir, overrides, log):
        if not classical and Path(model).exists():
            return SituationAwareness.from_model(model, config_dir=config_dir, **overrides)
        if not classical:
            log.warning(f"no model at {model}: the classical sensor_aware fit stands in for the CNN")
        return SituationAwareness.with_classical(
            classical or "sensor_aware", config_dir=config_dir, **overrides
        )

    # --- callbacks -----------------------------------------------------------------------------
    def on_pose(self, msg) -> None:
        pose = _pose_msg_to_pose6(msg)
        if pose is not None:
            self._pose_frame = str(msg.header.frame_id).lstrip("/") or self._pose_frame
            self.sa.add_pose(stamp_of(msg.header), pose)

    def _tf_pose(self, frame: ScanFrame):
        from rclpy.time import Time

        target = self.world_frame or "map"
        try:
            t = self._tf.lookup_transform(target, frame.frame_id, Time(seconds=frame.stamp))
        except Exception:  # tf2's LookupException, ExtrapolationException, ...
            return None
        tr, rot = t.transform.translation, t.transform.rotation
        return pose6((tr.x, tr.y, tr.z), (rot.x, rot.y, rot.z, rot.w))

    def on_scan(self, msg) -> bool:
        try:
            frame = laser_scan_to_frame(msg)
        except ValueError as err:
            self.bad_scans += 1
            if self.bad_scans <= 3 or self.bad_scans % 1000 == 0:
                self.node.get_logger().warning(f"LaserScan skipped ({self.bad_scans} so far): {err}")
            return False
        pose = None
        if self.pose_type == "none":
            pose = (0.0, 0.0, 0.0)
        elif self.pose_type == "tf":
            pose = self._tf_pose(frame)
            if pose is None:
                pose = (math.nan,) * 3  # counted by the runtime as skipped_bad_pose
        if not self.sa.process(frame.stamp, frame.ranges, robot_pose=pose, geometry=frame.geometry):
            return False
        self.publish(frame)
        return True

    def publish(self, frame: ScanFrame) -> None:
        elements = self.sa.map(frame.stamp)
        world = (
            self.world_frame or (frame.frame_id if self.pose_type == "none" else self._pose_frame) or "map"
        )
        arr = self._MarkerArray()
        arr.markers = [
            _fill(self._Marker(), s)
            for s in marker_specs(elements, frame.stamp, world, height=self.marker_height)
        ]
        self.markers_pub.publish(arr)
        text = self._String()
        text.data = map_to_json(elements, frame.stamp)
        self.json_pub.publish(text)


def node_main(args=None) -> int:
    """``python -m ellipsemap.runtime.ros --ros-args -p key:=value ...`` (a ROS 2 machine)."""
    try:
        import rclpy
    except ImportError:
        print(
            "error: rclpy not found: the node runs on a ROS 2 machine (source /opt/ros/<distro>/setup.bash)",
            file=sys.stderr,
        )
        return 2
    rclpy.init(args=args)
    node = SituationAwarenessNode()
    try:
        rclpy.spin(node.node)
    except KeyboardInterrupt:
        pass
    finally:
        node.node.destroy_node()
        rclpy.try_shutdown()
    return 0
