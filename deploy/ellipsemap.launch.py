"""ROS 2 launch file of the ellipsemap node (install.sh puts it in <prefix>/share/ellipsemap/).

ellipsemap is a pip package in its own virtual environment, not an ament package, so the node
is started as a process of that environment's Python::

    ros2 launch /opt/ellipsemap/share/ellipsemap/ellipsemap.launch.py \\
        scan_topic:=/scan pose_topic:=/mavros/local_position/pose pose_type:=pose
    ros2 launch .../ellipsemap.launch.py pose_type:=none classical:=sensor_aware   # no CNN
    ros2 launch .../ellipsemap.launch.py ros_args:="-p mapping.confirm_hits:=4"

Include it from a robot's own launch file with ``IncludeLaunchDescription``. Under systemd
use ellipsemap.service instead (the same node, settings in /etc/default/ellipsemap).
``launch`` comes with a ROS 2 install only (the pip wheels of ``install.sh --ros2`` have none):
without one, start the node with the service or <prefix>/bin/ellipsemap-node.
"""

import json
import os
import shlex
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration


def default_prefix() -> str:
    """``$ELLIPSEMAP_PREFIX``; else the install this file is part of (<prefix>/share/ellipsemap/);
    else /opt/ellipsemap."""
    if os.environ.get("ELLIPSEMAP_PREFIX"):
        return os.environ["ELLIPSEMAP_PREFIX"]
    here = Path(__file__).resolve().parent
    if here.name == "ellipsemap" and here.parent.name == "share" and (here.parents[1] / "venv").is_dir():
        return str(here.parents[1])
    return "/opt/ellipsemap"


# (name, default, description); an empty value is not passed (the node's own default holds)
ARGUMENTS = [
    ("prefix", default_prefix(), "the install (its venv, models and config)"),
    ("model", "", "ONNX model (default: the bundle's, default_model in <prefix>/MANIFEST.json)"),
    ("classical", "", "a classical fit instead of the CNN, e.g. sensor_aware"),
    ("config_dir", "", "runtime config directory (default: <prefix>/config/runtime)"),
    ("scan_topic", "/scan", "sensor_msgs/LaserScan input"),
    ("pose_type", "pose", "pose | pose_cov | odometry | tf | none"),
    ("pose_topic", "", "the pose topic for pose / pose_cov / odometry"),
    ("world_frame", "", "the map's fixed frame (default: the pose messages' frame)"),
    ("markers_topic", "ellipsemap/markers", "visualization_msgs/MarkerArray output"),
    ("json_topic", "ellipsemap/map_json", "std_msgs/String output (the map as JSON)"),
    ("node_name", "ellipsemap", "the node's name"),
    ("params_file", "", "a ROS 2 parameter file for the node"),
    ("ros_args", "", "further --ros-args, e.g. \"-p mapping.confirm_hits:=4\""),
    ("respawn", "true", "restart the node when it exits"),
]
NODE_PARAMETERS = (
    "model",
    "classical",
    "config_dir",
    "scan_topic",
    "pose_type",
    "pose_topic",
    "world_frame",
    "markers_topic",
    "json_topic",
)


def default_model(prefix: str) -> str:
    """The bundle's default model (MANIFEST.json written by install.sh), else models/vgg.onnx."""
    try:
        return json.loads((Path(prefix) / "MANIFEST.json").read_text())["default_model"]
    except (OSError, ValueError, KeyError):
        return "models/vgg.onnx"


def node_command(values: dict) -> list:
    """The command line of the node for the launch arguments ``values`` (strings)."""
    prefix = values["prefix"]
    v = dict(values)
    if not v.get("classical") and not v.get("model"):
        v["model"] = f"{prefix}/{default_model(prefix)}"
    v["config_dir"] = v.get("config_dir") or f"{prefix}/config/runtime"
    cmd = [
        f"{prefix}/venv/bin/python",
        "-m",
        "ellipsemap.runtime.ros",
        "--ros-args",
        "-r",
        f"__node:={v['node_name']}",
    ]
    for name in NODE_PARAMETERS:
        if v.get(name):
            cmd += ["-p", f"{name}:={v[name]}"]
    if v.get("params_file"):
        cmd += ["--params-file", v["params_file"]]
    return cmd + shlex.split(v.get("ros_args") or "")


def _launch_node(context, *args, **kwargs):
    values = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    cmd = node_command(values)
    env = dict(os.environ, PYTHONUNBUFFERED="1", ELLIPSEMAP_CONF=f"{values['prefix']}/config")
    return [
        LogInfo(msg="ellipsemap: " + " ".join(cmd)),
        ExecuteProcess(
            cmd=cmd,
            name=values["node_name"],
            output="screen",
            env=env,
            respawn=values["respawn"].lower() in ("1", "true", "yes"),
            respawn_delay=2.0,
        ),
    ]


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument(name, default_value=default, description=description)
            for name, default, description in ARGUMENTS
        ]
        + [OpaqueFunction(function=_launch_node)]
    )
