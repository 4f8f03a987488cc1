"""ROS message fields and types: ``sensor_msgs/LaserScan`` to and from ``ScanFrame``, the map as
``visualization_msgs/Marker`` fields, and ``rosbags`` messages built from nested dicts.

The conversions work on any object with the fields of the ROS message: ``rosbags`` messages
(what the replay reads and writes) and ``rclpy`` messages alike.

- ``laser_scan_to_frame(msg)``: a ``sensor_msgs/LaserScan`` -> ``ScanFrame`` (stamp, ranges as
  float64 with inf/NaN kept, ``LidarGeometry``; ``ValueError`` on inconsistent fields).
- ``marker_specs(elements, stamp, frame_id)``: the map as plain nested dicts, one per
  ``visualization_msgs/Marker``: a ``DELETEALL`` first (markers of deleted elements vanish), then
  per element a ``CYLINDER`` (diameters ``2 rx``, ``2 ry``, turned by ``psi``; green when
  confirmed, translucent orange when tentative) and a ``TEXT_VIEW_FACING`` with its id.
- ``build_message(ts, typename, spec)``: a ``rosbags`` message from nested dicts.
- ``map_to_marker_array(elements, stamp, frame_id)``: the markers as a ``rosbags`` MarkerArray.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ellipsemap.runtime.frames import ScanFrame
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
    return ScanFrame(
        stamp=stamp_of(msg.header, fallback_stamp),
        ranges=ranges,
        geometry=geometry,
        pose=pose,
        frame_id=frame_id,
    )


def frame_to_laser_scan_spec(frame: ScanFrame, frame_id: str | None = None) -> dict:
    """A ``ScanFrame`` as the fields of a ``sensor_msgs/LaserScan`` (NaN for misses)."""
    g = frame.geometry
    return {
        "header": header_spec(frame.stamp, frame_id or frame.frame_id),
        "angle_min": float(g.angle_min),
        "angle_max": float(g.angle_max),
        "angle_increment": float(g.angle_increment),
        "time_increment": 0.0,
        "scan_time": 0.0,
        "range_min": float(g.range_min),
        "range_max": float(g.range_max),
        "ranges": np.asarray(frame.ranges, dtype=np.float32),
        "intensities": np.zeros(0, np.float32),
    }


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


def marker_specs(
    elements, stamp: float, frame_id: str, height: float = 0.5, text_size: float = 0.3, ns: str = "ellipsemap"
) -> list[dict]:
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
        specs.append(
            {
                "header": header,
                "ns": f"{ns}/ellipses",
                "id": ident,
                "type": CYLINDER,
                "action": ADD,
                "pose": {
                    "position": {"x": tx, "y": ty, "z": height / 2},
                    "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(psi / 2), "w": math.cos(psi / 2)},
                },
                "scale": {"x": 2.0 * rx, "y": 2.0 * ry, "z": float(height)},
                "color": _rgba(CONFIRMED_RGBA if confirmed else TENTATIVE_RGBA),
            }
        )
        specs.append(
            {
                "header": header,
                "ns": f"{ns}/ids",
                "id": ident,
                "type": TEXT_VIEW_FACING,
                "action": ADD,
                "pose": {
                    "position": {"x": tx, "y": ty, "z": height + text_size},
                    "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                },
                "scale": {"x": 0.0, "y": 0.0, "z": float(text_size)},
                "color": _rgba(TEXT_RGBA),
                "text": str(ident) if confirmed else f"{ident}?",
            }
        )
    return specs


# --- rosbags messages ----------------------------------------------------------------------------
@lru_cache(maxsize=4)
def typestore(store: str = "ROS2_HUMBLE"):
    """A ``rosbags`` type store (ROS 2 Humble's message definitions by default)."""
    from rosbags.typesys import Stores, get_typestore  # the replay extra: the node needs none

    return get_typestore(getattr(Stores, store))


_NUMPY = {
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
    "octet": np.uint8,
    "float32": np.float32,
    "float64": np.float64,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
}


def _value(ts, nodetype: int, desc, spec):
    """A field's value from its ``rosbags`` field description, filled from ``spec``."""
    if nodetype == 1:  # BASE
        return spec
    if nodetype == 2:  # NAME: a nested message
        return build_message(ts, desc, spec)
    (subtype, subdesc), _ = desc  # ARRAY (3) or SEQUENCE (4)
    if subtype == 1 and subdesc[0] in _NUMPY:
        return np.asarray(spec, dtype=_NUMPY[subdesc[0]])
    return [_value(ts, subtype, subdesc, item) for item in spec]


def _default(ts, nodetype: int, desc):
    if nodetype == 1:
        name = desc[0]
        return (
            ""
            if name in ("string", "wstring")
            else (False if name == "bool" else (0.0 if name.startswith("float") else 0))
        )
    if nodetype == 2:
        return build_message(ts, desc, {})
    (subtype, subdesc), length = desc
    n = length if nodetype == 3 else 0
    if subtype == 1 and subdesc[0] in _NUMPY:
        return np.zeros(n, dtype=_NUMPY[subdesc[0]])
    return [_default(ts, subtype, subdesc) for _ in range(n)]


# (id(typestore), typename) -> (typestore, defaults). Holding the store keeps its id from being
# reused by another one (a ROS 1 and a ROS 2 Header differ)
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
    values = {
        name: (_value(ts, nt, desc, spec[name]) if name in spec else defaults[name])
        for name, (nt, desc) in fields
    }
    return ts.types[typename](**values)


def map_to_marker_array(elements, stamp: float, frame_id: str, ts=None, **style):
    """The map as a ``rosbags`` ``visualization_msgs/msg/MarkerArray`` (serialise it with
    ``ts.serialize_cdr(msg, MARKER_TYPE)``). ``style``: ``height``, ``text_size``, ``ns``."""
    ts = ts or typestore()
    markers = [
        build_message(ts, "visualization_msgs/msg/Marker", s)
        for s in marker_specs(elements, stamp, frame_id, **style)
    ]
    return ts.types[MARKER_TYPE](markers=markers)
