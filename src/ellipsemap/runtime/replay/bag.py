"""ROS bags through ``rosbags.highlevel.AnyReader``: ROS 1 ``.bag`` files, ROS 2 bag directories
(sqlite3 or MCAP). Scans from a ``sensor_msgs/msg/LaserScan`` topic; poses from a pose topic
(``geometry_msgs/msg/PoseStamped``, ``PoseWithCovarianceStamped``, ``nav_msgs/msg/Odometry``), from
TF (a chain of ``tf``/``tf_static`` transforms up to the scan's frame), or none (a static scanner).

The pose messages are read in a first pass (they are small) so that each scan gets the pose
interpolated to its own stamp, as a live system would with a TF buffer. Stamps are the
messages' header stamps (the recording time where a header stamp is zero).
"""

from __future__ import annotations

import dataclasses
import shutil
import tempfile
from pathlib import Path

from ellipsemap.runtime.frames import ScanFrame
from ellipsemap.runtime.poses import pose6
from ellipsemap.runtime.replay.poses import PoseTrack, TfTree
from ellipsemap.runtime.replay.types import Recording
from ellipsemap.runtime.ros import laser_scan_to_frame
from ellipsemap.runtime.ros import stamp_of as header_stamp

SCAN_TYPES = ("sensor_msgs/msg/LaserScan",)
POSE_TYPES = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "nav_msgs/msg/Odometry",
)
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
ROS1_MAGIC = b"#ROSBAG V2.0\n"
BASE_FRAMES = ("base_link", "base_footprint", "base")


def _pose_of(msg, msgtype: str):
    """``(p, q)`` of a pose message's pose."""
    pose = msg.pose if msgtype.endswith("PoseStamped") else msg.pose.pose
    p, q = pose.position, pose.orientation
    return (p.x, p.y, p.z), (q.x, q.y, q.z, q.w)


def _typename(msgtype) -> str:
    return msgtype or "?"


class RosBag(Recording):
    """A ROS 1 or ROS 2 bag. ``pose``: ``auto`` (default: a PoseStamped or PoseWithCovariance
    topic, else TF reaching the scan's frame, else an Odometry topic, else none), ``topic``
    (with ``pose_topic``), ``tf``, or ``none`` (identity: a static scanner)."""

    def __init__(
        self,
        path,
        topic: str | None = None,
        pose: str = "auto",
        pose_topic: str | None = None,
        base_frame: str | None = None,
        world_frame: str | None = None,
        pose_max_age: float = 0.2,
    ):
        super().__init__(path)
        self.pose_max_age = float(pose_max_age)
        self._tmp = None
        self._reader = None
        if pose_topic:
            pose = "topic"
        if pose in (None, ""):
            pose = "auto"
        if pose not in ("auto", "topic", "tf", "none"):
            raise self.error(
                f"pose source {pose!r} does not exist in a ROS bag "
                "(a pose topic, tf or none; 'log' is for CARMEN logs)"
            )
        try:
            self._open()
            self._select_topic(topic)
            self._select_pose(pose, pose_topic, base_frame, world_frame)
        except BaseException:
            self.close()
            raise

    # --- opening -------------------------------------------------------------------------------
    def _open(self):
        try:
            from rosbags.highlevel import AnyReader
            from rosbags.typesys import Stores, get_typestore
        except ImportError:
            raise self.error(
                "reading ROS bags needs the 'rosbags' package: pip install 'ellipsemap[replay]'"
            ) from None
        path = self.path
        if not path.exists():
            raise self.error("no such file or directory")
        if path.is_dir():
            if not (path / "metadata.yaml").exists():
                raise self.error("a directory without metadata.yaml: not a ROS 2 bag")
            target, self.format = path, "ros2"
        elif path.suffix in (".db3", ".mcap") and (path.parent / "metadata.yaml").exists():
            target, self.format = path.parent, "ros2"
        elif path.suffix in (".db3", ".mcap"):
            raise self.error(
                f"a bare {path.suffix} file: open the ROS 2 bag directory holding it and its metadata.yaml"
            )
        else:
            try:
                with open(path, "rb") as f:
                    head = f.read(len(ROS1_MAGIC))
            except OSError as err:
                raise self.error(f"cannot open: {err.strerror or err}") from None
            if not head:
                raise self.error("empty file")
            if head != ROS1_MAGIC:
                raise self.error("not a ROS 1 bag (no '#ROSBAG V2.0' header)")
            target, self.format = path, "ros1"
            if path.suffix != ".bag":  # AnyReader tells ROS 1 from ROS 2 by the suffix
                self._tmp = Path(tempfile.mkdtemp(prefix="ellipsemap-bag-"))
                target = self._tmp / "recording.bag"
                target.symlink_to(path.resolve())
        try:
            reader = AnyReader([target], default_typestore=get_typestore(Stores.LATEST))
            reader.open()
        except Exception as err:
            kind = "ROS 1 bag" if self.format == "ros1" else "ROS 2 bag"
            raise self.error(f"cannot read as a {kind} ({type(err).__name__}: {err})") from None
        self._reader = reader
        try:
            self._topics = {
                name: (info.msgtype, info.msgcount, list(info.connections))
                for name, info in reader.topics.items()
            }
        except Exception as err:
            raise self.error(f"unreadable topic table ({type(err).__name__}: {err})") from None

    def _listing(self) -> str:
        if not self._topics:
            return "the bag has no topics"
        items = [f"{t} [{_typename(m)}]" for t, (m, _, _) in sorted(self._topics.items())]
        more = f" and {len(items) - 10} more" if len(items) > 10 else ""
        return "topics: " + ", ".join(items[:10]) + more

    def _find(self, topic: str):
        for name in (topic, "/" + topic.lstrip("/"), topic.lstrip("/")):
            if name in self._topics:
                return name
        return None

    def _select_topic(self, topic):
        if topic:
            name = self._find(topic)
            if name is None:
                raise self.error(f"no topic {topic!r} ({self._listing()})")
            if self._topics[name][0] not in SCAN_TYPES:
                raise self.error(
                    f"topic {name!r} carries {_typename(self._topics[name][0])}, not "
                    "sensor_msgs/msg/LaserScan"
                )
        else:
            scans = sorted(t for t, (m, _, _) in self._topics.items() if m in SCAN_TYPES)
            if not scans:
                raise self.error(f"no sensor_msgs/msg/LaserScan topic ({self._listing()})")
            name = scans[0]
            if len(scans) > 1:
                self.notices.append(
                    f"{len(scans)} LaserScan topics ({', '.join(scans)}); "
                    f"replaying {name} (choose one with --topic)"
                )
        self.topic = name
        self._scan_conns = self._topics[name][2]

    # --- poses ---------------------------------------------------------------------------------
    def _messages(self, topics):
        conns = [c for t in topics for c in self._topics[t][2]]
        for conn, t_ns, raw in self._reader.messages(connections=conns):
            try:
                yield conn, t_ns, self._reader.deserialize(raw, conn.msgtype)
            except Exception:
                self.counts.notes["pose_messages_undecodable"] += 1

    def _load_track(self, topic) -> PoseTrack:
        track = PoseTrack(self.pose_max_age)
        msgtype = self._topics[topic][0]
        try:
            for _, t_ns, msg in self._messages([topic]):
                try:
                    p, q = _pose_of(msg, msgtype)
                    ok = track.add(header_stamp(msg.header, t_ns * 1e-9), p, q)
                    if ok and self.world_frame is None:
                        self.world_frame = TfTree.clean(msg.header.frame_id) or "world"
                except Exception:
                    ok = False
                if not ok:
                    self.counts.notes["pose_messages_bad"] += 1
        except Exception as err:
            raise self.error(f"unreadable pose topic {topic!r} ({type(err).__name__}: {err})") from None
        return track

    def _load_tf(self) -> TfTree:
        tree = TfTree(self.pose_max_age)
        topics = [t for t, (m, _, _) in self._topics.items() if m in TF_TYPES]
        try:
            for conn, t_ns, msg in self._messages(topics):
                static = conn.topic.rstrip("/").endswith("tf_static")
                for tr in msg.transforms:
                    try:
                        t, r = tr.transform.translation, tr.transform.rotation
                        ok = tree.add(
                            tr.header.frame_id,
                            tr.child_frame_id,
                            header_stamp(tr.header, t_ns * 1e-9),
                            (t.x, t.y, t.z),
                            (r.x, r.y, r.z, r.w),
                            static=static,
                        )
                    except Exception:
                        ok = False
                    if not ok:
                        self.counts.notes["transforms_bad"] += 1
        except Exception as err:
            raise self.error(f"unreadable tf ({type(err).__name__}: {err})") from None
        return tree

    def _first_scan_frame_id(self) -> str | None:
        try:
            for conn, t_ns, raw in self._reader.messages(connections=self._scan_conns):
                try:
                    return laser_scan_to_frame(
                        self._reader.deserialize(raw, conn.msgtype), t_ns * 1e-9
                    ).frame_id
                except Exception:
                    continue
        except Exception:
            return None
        return None

    def _tf_chain(self, tree: TfTree, base_frame, world_frame):
        """``(base, world)`` frames TF connects, or None."""
        if base_frame:
            bases = [TfTree.clean(base_frame)]
        else:
            scan_frame = self._first_scan_frame_id()
            bases = [TfTree.clean(scan_frame)] if scan_frame else []
            bases += list(BASE_FRAMES)
        for base in bases:
            world = TfTree.clean(world_frame) if world_frame else tree.root(base)
            if world and tree.chain(base, world):
                return base, world
        return None

    def _select_pose(self, pose, pose_topic, base_frame, world_frame):
        self._pose_mode, self._track, self._tree = "none", None, None
        if pose == "none":
            self.pose_source = "none (static scanner: identity pose)"
            return
        if pose == "topic":
            name = self._find(pose_topic)
            if name is None:
                raise self.error(f"no pose topic {pose_topic!r} ({self._listing()})")
            if self._topics[name][0] not in POSE_TYPES:
                raise self.error(
                    f"pose topic {name!r} carries {_typename(self._topics[name][0])}, "
                    f"not one of {', '.join(POSE_TYPES)}"
                )
            self._track = self._load_track(name)
            if not len(self._track):
                raise self.error(f"no usable pose on {name!r}")
            self._pose_mode, self.pose_source = "topic", f"topic {name} [{self._topics[name][0]}]"
            return
        has_tf = any(m in TF_TYPES for m, _, _ in self._topics.values())
        if pose == "tf":
            if not has_tf:
                raise self.error(f"no tf topic ({self._listing()})")
            tree = self._load_tf()
            found = self._tf_chain(tree, base_frame, world_frame)
            if found is None:
                frames = ", ".join(sorted(f"{p}->{c}" for c, p in tree.parent.items())[:10]) or "none"
                raise self.error(
                    f"tf does not connect the scan's frame to a world frame (transforms: {frames})"
                )
            self._use_tf(tree, *found)
            return
        # auto: a pose topic, else tf, else odometry, else none
        by_type = {
            m: sorted(t for t, (mt, n, _) in self._topics.items() if mt == m and n > 0) for m in POSE_TYPES
        }
        for msgtype in POSE_TYPES[:2]:
            for name in by_type[msgtype]:
                track = self._load_track(name)
                if len(track):
                    self._track, self._pose_mode = track, "topic"
                    self.pose_source = f"topic {name} [{msgtype}] (found in the bag)"
                    return
                self.world_frame = None
        if has_tf:
            tree = self._load_tf()
            found = self._tf_chain(tree, base_frame, world_frame)
            if found is not None:
                self._use_tf(tree, *found)
                self.pose_source += " (found in the bag)"
                return
        for name in by_type[POSE_TYPES[2]]:
            track = self._load_track(name)
            if len(track):
                self._track, self._pose_mode = track, "topic"
                self.pose_source = f"topic {name} [{POSE_TYPES[2]}] (found in the bag)"
                return
            self.world_frame = None
        self.pose_source = "none (no pose in the bag: a static scanner, identity pose)"

    def _use_tf(self, tree, base, world):
        self._tree, self._pose_mode = tree, "tf"
        self._tf_frames = (base, world)
        self.world_frame = world
        self.pose_source = f"tf {world} -> {base}"

    def _pose_at(self, stamp: float):
        if self._pose_mode == "none":
            return (0.0, 0.0, 0.0)
        found = (
            self._track.at(stamp)
            if self._pose_mode == "topic"
            else self._tree.lookup(self._tf_frames[1], self._tf_frames[0], stamp)
        )
        if found is None:
            self.counts.notes["scans_without_pose"] += 1
            return None
        return pose6(*found)

    def no_scans(self) -> str:
        return f"no messages on {self.topic}"

    # --- scans ---------------------------------------------------------------------------------
    def _frames(self):
        for conn, t_ns, raw in self._reader.messages(connections=self._scan_conns):
            try:
                msg = self._reader.deserialize(raw, conn.msgtype)
            except Exception as err:
                yield ("undecodable", f"message at {t_ns} ns: {type(err).__name__}: {err}")
                continue
            try:
                frame = laser_scan_to_frame(msg, fallback_stamp=t_ns * 1e-9)
            except Exception as err:
                yield ("inconsistent_scan", f"message at {t_ns} ns: {err}")
                continue
            if self.world_frame is None and self._pose_mode == "none":
                self.world_frame = frame.frame_id
            yield dataclasses.replace(frame, pose=self._pose_at(frame.stamp))

    def close(self):
        reader, self._reader = self._reader, None
        if reader is not None and reader.stack is not None:
            try:
                reader.close()
            except Exception:
                pass
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None


__all__ = ["RosBag", "ScanFrame", "header_stamp"]
