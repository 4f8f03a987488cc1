"""ROS glue: message conversion (plain functions) and an optional ROS 2 node.

The conversions work on any object with the fields of the ROS message: ``rosbags`` messages
(what the replay reads and writes, tested here) and ``rclpy`` messages alike.

- ``laser_scan_to_frame(msg)``: a ``sensor_msgs/LaserScan`` -> ``ScanFrame`` (stamp, ranges as
  float64 with inf/NaN kept, ``LidarGeometry``; ``ValueError`` on inconsistent fields).
- ``marker_specs(elements, stamp, frame_id)``: the map as plain nested dicts, one per
  ``visualization_msgs/Marker``: a ``DELETEALL`` first (markers of deleted elements vanish), then
  per element a ``CYLINDER`` (diameters ``2 rx``, ``2 ry``, turned by ``psi``; green when
  confirmed, translucent orange when tentative) and a ``TEXT_VIEW_FACING`` with its id.
- ``map_to_marker_array(elements, stamp, frame_id)``: those as a ``rosbags`` MarkerArray.
- ``map_to_json(elements, stamp)``: one line of JSON (the replay's JSONL, the node's String).
- ``SituationAwarenessNode``: the runtime as a ROS 2 node; ``rclpy`` is imported only when it
  is built, so this module imports anywhere (see its docstring for running it).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from functools import lru_cache

import numpy as np

from ellipsemap.runtime.replay.types import ScanFrame
from ellipsemap.sensor import LidarGeometry

# visualization_msgs/Marker constants
CYLINDER, TEXT_VIEW_FACING, ADD, DELETEALL = 3, 9, 0, 3
CONFIRMED_RGBA = (0.1, 0.8, 0.2, 0.8)
TENTATIVE_RGBA = (1.0, 0.6, 0.0, 0.4)
TEXT_RGBA = (1.0, 1.0, 1.0, 1.0)
MARKER_TYPE = "visualization_msgs/msg/MarkerArray"


# --- scans ---------------------------------------------------------------------------------------
def stamp_of(header, fallback: float | None = None) -> float:
    """A header's stamp in seconds (``fallback`` where it is zero: an unset stamp)."""
    s = float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)
    return fallback if (s == 0.0 and fallback is not None) else s


def laser_scan_to_frame(msg, fallback_stamp: float | None = None, pose=None) -> ScanFrame:
    """A ``sensor_msgs/LaserScan`` as a ``ScanFrame``. ``ValueError`` when its fields disagree
    (``angle_max`` vs beams x increment, a non-positive increment, an empty scan ...)."""
    geometry = LidarGeometry.from_laser_scan(msg)
    with np.errstate(invalid="ignore", over="ignore"):
        ranges = np.array(msg.ranges, dtype=np.float64)
    frame_id = str(msg.header.frame_id).strip().lstrip("/") or "laser"
    return ScanFrame(stamp=stamp_of(msg.header, fallback_stamp), ranges=ranges, geometry=geometry,
                     pose=pose, frame_id=frame_id)


def frame_to_laser_scan_spec(frame: ScanFrame, frame_id: str | None = None) -> dict:
    """A ``ScanFrame`` as the fields of a ``sensor_msgs/LaserScan`` (NaN for misses)."""
    g = frame.geometry
    return {"header": header_spec(frame.stamp, frame_id or frame.frame_id),
            "angle_min": float(g.angle_min), "angle_max": float(g.angle_max),
            "angle_increment": float(g.angle_increment), "time_increment": 0.0, "scan_time": 0.0,
            "range_min": float(g.range_min), "range_max": float(g.range_max),
            "ranges": np.asarray(frame.ranges, dtype=np.float32), "intensities": np.zeros(0, np.float32)}


# --- the map -------------------------------------------------------------------------------------
def time_spec(stamp: float) -> dict:
    sec = math.floor(stamp)
    nanosec = min(int(round((stamp - sec) * 1e9)), 999_999_999)
    return {"sec": int(sec), "nanosec": int(nanosec)}


def header_spec(stamp: float, frame_id: str) -> dict:
    return {"stamp": time_spec(stamp), "frame_id": str(frame_id)}


def _rgba(c) -> dict:
    return dict(zip("rgba", (float(x) for x in c)))


def _get(e, name):
    return e[name] if isinstance(e, dict) else getattr(e, name)


def marker_specs(elements, stamp: float, frame_id: str, height: float = 0.5, text_size: float = 0.3,
                 ns: str = "ellipsemap") -> list[dict]:
    """The map as ``visualization_msgs/Marker`` fields (plain dicts, Python ints and floats)."""
    header = header_spec(stamp, frame_id)
    specs = [{"header": header, "ns": ns, "id": 0, "action": DELETEALL}]
    for e in elements:
        ident = int(_get(e, "id"))
        t, r, psi = _get(e, "t"), _get(e, "r"), float(_get(e, "psi"))
        confirmed = bool(_get(e, "confirmed"))
        tx, ty, rx, ry = float(t[0]), float(t[1]), float(r[0]), float(r[1])
        if not all(math.isfinite(v) for v in (tx, ty, rx, ry, psi)):
            continue
        specs.append({
            "header": header, "ns": f"{ns}/ellipses", "id": ident, "type": CYLINDER, "action": ADD,
            "pose": {"position": {"x": tx, "y": ty, "z": height / 2},
                     "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(psi / 2), "w": math.cos(psi / 2)}},
            "scale": {"x": 2.0 * rx, "y": 2.0 * ry, "z": float(height)},
            "color": _rgba(CONFIRMED_RGBA if confirmed else TENTATIVE_RGBA)})
        specs.append({
            "header": header, "ns": f"{ns}/ids", "id": ident, "type": TEXT_VIEW_FACING, "action": ADD,
            "pose": {"position": {"x": tx, "y": ty, "z": height + text_size},
                     "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            "scale": {"x": 0.0, "y": 0.0, "z": float(text_size)},
            "color": _rgba(TEXT_RGBA), "text": str(ident) if confirmed else f"{ident}?"})
    return specs


@lru_cache(maxsize=4)
def typestore(store: str = "ROS2_HUMBLE"):
    """A ``rosbags`` type store (ROS 2 Humble's message definitions by default)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(getattr(Stores, store))


_NUMPY = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8, "octet": np.uint8,
          "float32": np.float32, "float64": np.float64, "int8": np.int8, "uint8": np.uint8,
          "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
          "int64": np.int64, "uint64": np.uint64}


def _value(ts, nodetype: int, desc, spec):
    """A field's value from its ``rosbags`` field description, filled from ``spec``."""
    if nodetype == 1:                                   # BASE
        return spec
    if nodetype == 2:                                   # NAME: a nested message
        return build_message(ts, desc, spec)
    (subtype, subdesc), _ = desc                        # ARRAY (3) or SEQUENCE (4)
    if subtype == 1 and subdesc[0] in _NUMPY:
        return np.asarray(spec, dtype=_NUMPY[subdesc[0]])
    return [_value(ts, subtype, subdesc, item) for item in spec]


def _default(ts, nodetype: int, desc):
    if nodetype == 1:
        name = desc[0]
        return "" if name in ("string", "wstring") else (False if name == "bool" else
                                                         (0.0 if name.startswith("float") else 0))
    if nodetype == 2:
        return build_message(ts, desc, {})
    (subtype, subdesc), length = desc
    n = length if nodetype == 3 else 0
    if subtype == 1 and subdesc[0] in _NUMPY:
        return np.zeros(n, dtype=_NUMPY[subdesc[0]])
    return [_default(ts, subtype, subdesc) for _ in range(n)]


# (id(typestore), typename) -> (typestore, defaults). Holding the store keeps its id from being
# reused by another one (a ROS 1 and a ROS 2 Header differ: a freed store's id came back in CI)
_DEFAULTS: dict = {}


def build_message(ts, typename: str, spec: dict | None = None):
    """A ``rosbags`` message of ``typename`` with the fields in ``spec`` (nested dicts), the
    others at their defaults (zeros, empty strings and sequences; shared, never to be mutated)."""
    fields = ts.fielddefs[typename][1]
    key = (id(ts), typename)
    entry = _DEFAULTS.get(key)
    if entry is None:
        entry = _DEFAULTS[key] = (ts, {name: _default(ts, nt, desc) for name, (nt, desc) in fields})
    defaults = entry[1]
    if not spec:
        return ts.types[typename](**defaults)
    unknown = set(spec) - set(defaults)
    if unknown:
        raise ValueError(f"{typename} has no field(s) {sorted(unknown)}")
    values = {name: (_value(ts, nt, desc, spec[name]) if name in spec else defaults[name])
              for name, (nt, desc) in fields}
    return ts.types[typename](**values)


def map_to_marker_array(elements, stamp: float, frame_id: str, ts=None, **style):
    """The map as a ``rosbags`` ``visualization_msgs/msg/MarkerArray`` (serialise it with
    ``ts.serialize_cdr(msg, MARKER_TYPE)``). ``style``: ``height``, ``text_size``, ``ns``."""
    ts = ts or typestore()
    markers = [build_message(ts, "visualization_msgs/msg/Marker", s)
               for s in marker_specs(elements, stamp, frame_id, **style)]
    return ts.types[MARKER_TYPE](markers=markers)


def _plain(x):
    """JSON-ready: numpy scalars and arrays to Python, non-finite floats to null."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_plain(v) for v in (x.tolist() if isinstance(x, np.ndarray) else x)]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    return x


def element_dict(e) -> dict:
    """``MapElement.as_dict()`` (the same keys and values, without its deep copy: it runs per scan)."""
    if isinstance(e, dict):
        return dict(e)
    if dataclasses.is_dataclass(e) and hasattr(e, "as_dict"):
        d = {f.name: getattr(e, f.name) for f in dataclasses.fields(e)}
        d = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}
        if hasattr(e, "status"):
            d["status"] = e.status
        return d
    return e.as_dict()


def map_to_json(elements, stamp: float | None = None) -> str:
    """One line of JSON: ``{"stamp", "n", "n_confirmed", "elements": [MapElement.as_dict()...]}``;
    numpy scalars as numbers, non-finite numbers as null."""
    items = [element_dict(e) for e in elements]
    record = {"stamp": stamp, "n": len(items),
              "n_confirmed": sum(1 for e in items if e.get("confirmed")), "elements": items}
    try:
        return json.dumps(record, separators=(",", ":"), allow_nan=False)
    except (ValueError, TypeError):   # a NaN / inf, or a numpy bool or int: the slow, careful way
        return json.dumps(_plain(record), separators=(",", ":"), allow_nan=False)


# --- the ROS 2 node ------------------------------------------------------------------------------
POSE_MESSAGES = {"pose": ("geometry_msgs.msg", "PoseStamped"),
                 "pose_cov": ("geometry_msgs.msg", "PoseWithCovarianceStamped"),
                 "odometry": ("nav_msgs.msg", "Odometry")}


def _pose_msg_to_pose6(msg):
    from ellipsemap.runtime.replay.poses import pose6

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
                if value:   # an empty list has no parameter type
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
        from ellipsemap.runtime.config import load_runtime_config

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
        self.sa = sa or self._build(p("model", "exports/vgg.onnx"), p("classical", ""), config_dir, overrides, log)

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
        log.info(f"ellipsemap: {self.scan_topic} + {self.pose_type} {self.pose_topic if self.pose_type in POSE_MESSAGES else ''}"
                 f" -> {self.markers_topic}, {self.json_topic}")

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
                    list(value) if isinstance(value, (list, tuple)) else value):
                out[f"{parts[0]}__{parts[1]}"] = value
        return out

    @staticmethod
    def _build(model, classical, config_dir, overrides, log):
        from pathlib import Path

        from ellipsemap.runtime.situation_awareness import SituationAwareness

        if not classical and Path(model).exists():
            return SituationAwareness.from_model(model, config_dir=config_dir, **overrides)
        if not classical:
            log.warning(f"no model at {model}: the classical sensor_aware fit stands in for the CNN")
        return SituationAwareness.with_classical(classical or "sensor_aware", config_dir=config_dir, **overrides)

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
        except Exception:   # tf2's LookupException, ExtrapolationException, ...
            return None
        from ellipsemap.runtime.replay.poses import pose6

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
                pose = (math.nan,) * 3   # counted by the runtime as skipped_bad_pose
        if not self.sa.process(frame.stamp, frame.ranges, robot_pose=pose, geometry=frame.geometry):
            return False
        self.publish(frame)
        return True

    def publish(self, frame: ScanFrame) -> None:
        elements = self.sa.map(frame.stamp)
        world = self.world_frame or (frame.frame_id if self.pose_type == "none" else self._pose_frame) or "map"
        arr = self._MarkerArray()
        arr.markers = [_fill(self._Marker(), s) for s in marker_specs(elements, frame.stamp, world,
                                                                         height=self.marker_height)]
        self.markers_pub.publish(arr)
        text = self._String()
        text.data = map_to_json(elements, frame.stamp)
        self.json_pub.publish(text)


def node_main(args=None) -> int:
    """``python -m ellipsemap.runtime.ros --ros-args -p key:=value ...`` (a ROS 2 machine)."""
    try:
        import rclpy
    except ImportError:
        print("error: rclpy not found: the node runs on a ROS 2 machine (source /opt/ros/<distro>/setup.bash)",
              file=sys.stderr)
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


if __name__ == "__main__":
    sys.exit(node_main(sys.argv))
