"""ROS glue: ``messages`` (LaserScan <-> ``ScanFrame``, the map as Marker fields, ``rosbags``
messages), ``serialise`` (the map as JSON) and ``node`` (the runtime as a ROS 2 node; ``rclpy``
is imported only when one is built). ``python -m ellipsemap.runtime.ros`` runs the node."""

from ellipsemap.runtime.ros import messages, node, serialise
from ellipsemap.runtime.ros.messages import (
    ADD,
    CONFIRMED_RGBA,
    CYLINDER,
    DELETEALL,
    MARKER_TYPE,
    TENTATIVE_RGBA,
    TEXT_RGBA,
    TEXT_VIEW_FACING,
    build_message,
    frame_to_laser_scan_spec,
    header_spec,
    laser_scan_to_frame,
    map_to_marker_array,
    marker_specs,
    stamp_of,
    time_spec,
    typestore,
)
from ellipsemap.runtime.ros.node import POSE_MESSAGES, SituationAwarenessNode, node_main
from ellipsemap.runtime.ros.serialise import element_dict, map_to_json

__all__ = [
    "messages",
    "node",
    "serialise",
    "ADD",
    "CONFIRMED_RGBA",
    "CYLINDER",
    "DELETEALL",
    "MARKER_TYPE",
    "TENTATIVE_RGBA",
    "TEXT_RGBA",
    "TEXT_VIEW_FACING",
    "build_message",
    "frame_to_laser_scan_spec",
    "header_spec",
    "laser_scan_to_frame",
    "map_to_marker_array",
    "marker_specs",
    "stamp_of",
    "time_spec",
    "typestore",
    "POSE_MESSAGES",
    "SituationAwarenessNode",
    "node_main",
    "element_dict",
    "map_to_json",
]
