"""Replay outputs, each written under a temporary name beside its target and renamed into
place only when the replay finished: an interrupted or failed replay leaves no partial file.

- ``JsonlWriter``: the map over time, one JSON line per processed scan (``map_to_json``).
- ``MarkerBagWriter``: a ROS 2 bag (MCAP by default, or sqlite3) with
  ``/ellipsemap/markers`` (``visualization_msgs/msg/MarkerArray``), and, to see the map against
  its data, the scans (``/scan``, ``sensor_msgs/msg/LaserScan``) and the sensor pose
  (``/tf``, world -> scan frame). It opens in Foxglove, and plays with ``ros2 bag play`` for RViz.
"""

from __future__ import annotations

import os
import secrets
import shutil
from pathlib import Path

from ellipsemap.runtime.poses import rpy_to_quat
from ellipsemap.runtime.ros.messages import (
    MARKER_TYPE,
    build_message,
    frame_to_laser_scan_spec,
    header_spec,
    map_to_marker_array,
    typestore,
)
from ellipsemap.runtime.ros.serialise import map_to_json


def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(3)}")


def _replace(src: Path, dst: Path, scratch: Path) -> None:
    """Move ``src`` onto ``dst`` (a file or a directory), the old ``dst`` out of the way first."""
    if dst.exists() or dst.is_symlink():
        os.replace(dst, scratch / "previous")
    os.replace(src, dst)


class JsonlWriter:
    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = _tmp_name(self.path)
        self._f = open(self._tmp, "w", encoding="utf-8")
        self.lines = 0

    def write(self, elements, stamp: float) -> None:
        self._f.write(map_to_json(elements, stamp) + "\n")
        self.lines += 1

    def commit(self) -> Path:
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        self._f.close()
        self._tmp.unlink(missing_ok=True)


class MarkerBagWriter:
    """``storage``: ``mcap`` (default: one file, what Foxglove and ROS 2 since Iron use) or
    ``sqlite3`` (the Humble default). Message definitions: ``store`` (ROS 2 Humble)."""

    def __init__(
        self,
        path,
        storage: str = "mcap",
        store: str = "ROS2_HUMBLE",
        scans: bool = True,
        tf: bool = True,
        markers_topic: str = "/ellipsemap/markers",
        scan_topic: str = "/scan",
        **style,
    ):
        from rosbags.rosbag2 import StoragePlugin, Writer  # the replay extra: JsonlWriter needs none

        self.path = Path(path)
        self.ts = typestore(store)
        self.style = style
        self.messages = 0
        self.skipped = 0
        self._scratch = _tmp_name(self.path)
        self._scratch.mkdir(parents=True)
        plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
        try:
            self._writer = Writer(self._scratch / self.path.name, version=8, storage_plugin=plugin)
            self._writer.open()
            self._markers = self._writer.add_connection(markers_topic, MARKER_TYPE, typestore=self.ts)
            self._scans = (
                self._writer.add_connection(scan_topic, "sensor_msgs/msg/LaserScan", typestore=self.ts)
                if scans
                else None
            )
            self._tf, self._want_tf = None, tf  # added with the first transform
        except BaseException:
            self.abort()
            raise

    def _put(self, conn, t_ns: int, typename: str, msg) -> None:
        self._writer.write(conn, t_ns, self.ts.serialize_cdr(msg, typename))
        self.messages += 1

    def write(self, elements, stamp: float, world_frame: str, frame=None) -> bool:
        """One scan's map (and its scan and sensor pose); False where ``stamp`` does not fit a
        ROS 2 time (negative, or past 2038)."""
        if not (0.0 <= stamp < 2**31):
            self.skipped += 1
            return False
        t_ns = int(round(stamp * 1e9))
        self._put(
            self._markers,
            t_ns,
            MARKER_TYPE,
            map_to_marker_array(elements, stamp, world_frame, ts=self.ts, **self.style),
        )
        if frame is not None and self._scans is not None:
            self._put(
                self._scans,
                t_ns,
                "sensor_msgs/msg/LaserScan",
                build_message(self.ts, "sensor_msgs/msg/LaserScan", frame_to_laser_scan_spec(frame)),
            )
        if frame is not None and self._want_tf and frame.pose is not None and world_frame != frame.frame_id:
            if self._tf is None:
                self._tf = self._writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=self.ts)
            p = [float(v) for v in frame.pose]
            x, y, z, roll, pitch, yaw = (p[0], p[1], 0.0, 0.0, 0.0, p[2]) if len(p) == 3 else p
            qx, qy, qz, qw = rpy_to_quat(roll, pitch, yaw)
            spec = {
                "transforms": [
                    {
                        "header": header_spec(stamp, world_frame),
                        "child_frame_id": frame.frame_id,
                        "transform": {
                            "translation": {"x": x, "y": y, "z": z},
                            "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
                        },
                    }
                ]
            }
            self._put(
                self._tf,
                t_ns,
                "tf2_msgs/msg/TFMessage",
                build_message(self.ts, "tf2_msgs/msg/TFMessage", spec),
            )
        return True

    def commit(self) -> Path:
        writer, self._writer = self._writer, None
        writer.close()
        _replace(self._scratch / self.path.name, self.path, self._scratch)
        shutil.rmtree(self._scratch, ignore_errors=True)
        return self.path

    def abort(self) -> None:
        writer, self._writer = getattr(self, "_writer", None), None
        if writer is not None:
            try:
                writer.abort()
            except Exception:
                pass
        shutil.rmtree(self._scratch, ignore_errors=True)
