"""The ROS 2 node for real: ``python -m ellipsemap.runtime.ros --ros-args -p ...`` as a process,
fed LaserScan and robot poses of a simulated scene at 20 Hz through rclpy (the pip wheels of the
``ros2`` extra), its MarkerArray and JSON read back, stopped with SIGINT.

Each test has its own ROS domain and topic names (parallel workers do not hear each other) and
discovery limited to this machine. Stand-ins for ``tf2_ros`` and ``launch`` that record any import
are first on the node's path: the pose-topic path must never import them.
"""

from __future__ import annotations

import array
import dataclasses
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="rclpy: the ros2 extra (pip install -e '.[ros2]')")
from geometry_msgs.msg import PoseStamped  # noqa: E402
from helpers.onnx_models import circles_model, tiny_model  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import LaserScan  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from ellipsemap.runtime.poses import rpy_to_quat  # noqa: E402
from ellipsemap.sensor import LidarGeometry  # noqa: E402
from ellipsemap.sim import Simulation, load_scenario  # noqa: E402

RATE = 20.0
START = 100.0  # s: the first stamp (a zero stamp reads as unset)


def scene(robot_velocity=(0.1, 0.0), objects=None) -> dict:
    """Two static objects and a walker in front of a slowly moving robot, none hiding another."""
    return {
        "duration": 10.0,
        "rate_hz": RATE,
        "noise_sd": 0.01,
        "robot": {
            "trajectory": {"type": "linear", "start": [0.0, 0.0], "velocity": list(robot_velocity)},
            "yaw_deg": 5.0,
            "z": 1.0,
        },
        "objects": objects
        or [
            {"id": 0, "rx": 0.3, "ry": 0.3, "trajectory": {"type": "static", "position": [4.0, 0.0]}},
            {
                "id": 1,
                "rx": 0.5,
                "ry": 0.25,
                "psi_deg": 30,
                "trajectory": {"type": "static", "position": [3.0, -2.0]},
            },
            {
                "id": 2,
                "rx": 0.3,
                "ry": 0.2,
                "trajectory": {
                    "type": "linear",
                    "start": [2.0, 1.5],
                    "velocity": [0.3, 0.3],
                    "orientation": "path",
                },
            },
        ],
    }


def frames(spec, seconds):
    """The scene's frames from its time 0, stamped from ``START`` on."""
    sim = Simulation(load_scenario(spec), seed=0)
    return [dataclasses.replace(f, stamp=START + f.stamp) for f in sim.frames(duration=seconds, rate_hz=RATE)]


def set_stamp(header, stamp, frame_id):
    header.stamp.sec = int(math.floor(stamp))
    header.stamp.nanosec = min(int(round((stamp - math.floor(stamp)) * 1e9)), 999_999_999)
    header.frame_id = frame_id


def laser_scan(stamp, ranges, g: LidarGeometry, **fields) -> LaserScan:
    msg = LaserScan()
    set_stamp(msg.header, stamp, "laser")
    msg.angle_min, msg.angle_increment = float(g.angle_min), float(g.angle_increment)
    msg.angle_max = float(g.angle_max)
    msg.range_min, msg.range_max = float(g.range_min), float(g.range_max)
    for k, v in fields.items():
        setattr(msg, k, v)
    r = np.where(np.isnan(ranges), np.inf, ranges).astype(np.float32)  # a driver's "no return"
    msg.ranges = array.array("f", r.tobytes())
    return msg


def fill_pose(pose, robot_pose):
    x, y, z, roll, pitch, yaw = (float(v) for v in robot_pose)
    pose.position.x, pose.position.y, pose.position.z = x, y, z
    q = rpy_to_quat(roll, pitch, yaw)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (float(v) for v in q)


def pose_stamped(stamp, robot_pose, frame_id="map") -> PoseStamped:
    msg = PoseStamped()
    set_stamp(msg.header, stamp, frame_id)
    fill_pose(msg.pose, robot_pose)
    return msg


def odometry(stamp, robot_pose, frame_id="odom") -> Odometry:
    msg = Odometry()
    set_stamp(msg.header, stamp, frame_id)
    msg.child_frame_id = "base_link"
    fill_pose(msg.pose.pose, robot_pose)
    return msg


def stamp_of(header) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def blocked_modules(tmp_path) -> Path:
    """A folder of stand-ins for tf2_ros and launch: importing one writes its name to a file of
    ``imports/`` and fails as where the module is missing (the pip wheels)."""
    root = tmp_path / "blocked"
    for name in ("tf2_ros", "launch"):
        (root / name).mkdir(parents=True)
        (root / name / "__init__.py").write_text(
            "import os, pathlib\n"
            f"pathlib.Path(os.environ['BLOCKED_IMPORTS'], {name!r}).write_text('imported')\n"
            f"raise ImportError('no module named {name} (a stand-in of the test)')\n"
        )
    (tmp_path / "imports").mkdir()
    return root


class Rig:
    """The node as a process plus a feeder node here, on a domain and topics of their own."""

    def __init__(self, tmp_path, monkeypatch, params: dict, *, k: int, pose_qos=None, pose_type="pose"):
        self.domain = domain_id(k)
        self.pose_type = pose_type
        self.warmups = 0  # warm-up scans sent by handshake()
        self.misses = 0  # scans in a row that paced() saw no map of
        self.prefix = f"/t{os.getpid()}_{k}"
        self.topics = {
            "scan": f"{self.prefix}/scan",
            "pose": f"{self.prefix}/pose",
            "markers": f"{self.prefix}/markers",
            "json": f"{self.prefix}/map_json",
        }
        self.node_name = f"ellipsemap_{os.getpid()}_{k}"
        for var in ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER"):
            monkeypatch.delenv(var, raising=False)
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
        params = {
            "scan_topic": self.topics["scan"],
            "pose_topic": self.topics["pose"],
            "pose_type": pose_type,
            "markers_topic": self.topics["markers"],
            "json_topic": self.topics["json"],
            **params,
        }
        cmd = [
            sys.executable,
            "-m",
            "ellipsemap.runtime.ros",
            "--ros-args",
            "-r",
            f"__node:={self.node_name}",
        ]
        for name, value in params.items():
            cmd += ["-p", f"{name}:={value}"]
        self.imports = tmp_path / "imports"
        blocked = blocked_modules(tmp_path)
        env = dict(
            os.environ,
            ROS_DOMAIN_ID=str(self.domain),
            PYTHONUNBUFFERED="1",
            BLOCKED_IMPORTS=str(self.imports),
            PYTHONPATH=os.pathsep.join([str(blocked), *sys.path]),
        )
        self.log = tmp_path / "node.log"
        self._log_file = open(self.log, "w")
        self.proc = subprocess.Popen(cmd, stdout=self._log_file, stderr=subprocess.STDOUT, env=env)
        self.context = rclpy.Context()
        try:
            rclpy.init(context=self.context, domain_id=self.domain)
            self.node = rclpy.create_node(f"feeder_{os.getpid()}_{k}", context=self.context)
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
            self.maps, self.markers = [], []
            reliable = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
            self.json_sub = self.node.create_subscription(
                String, self.topics["json"], lambda m: self.maps.append(json.loads(m.data)), reliable
            )
            self.markers_sub = self.node.create_subscription(
                MarkerArray, self.topics["markers"], self.markers.append, reliable
            )
            self.scan_pub = self.node.create_publisher(
                LaserScan, self.topics["scan"], qos_profile_sensor_data
            )
            pose_cls = Odometry if pose_type == "odometry" else PoseStamped
            self.pose_pub = self.node.create_publisher(pose_cls, self.topics["pose"], pose_qos or 10)
        except BaseException:
            # the fixture never saw this rig, so its close() would not stop the node process
            self.proc.kill()
            self.proc.wait()
            self._log_file.close()
            rclpy.try_shutdown(context=self.context)
            raise

    def output(self) -> str:
        return self.log.read_text()

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.01, end - time.monotonic())))

    def wait_until(self, predicate, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not predicate():
            assert self.proc.poll() is None, f"the node exited ({self.proc.returncode}):\n{self.output()}"
            assert time.monotonic() < end, f"timed out waiting for {what}:\n{self.output()}"
            self.spin(0.05)

    def pose_msg(self, stamp, robot_pose):
        return (odometry if self.pose_type == "odometry" else pose_stamped)(stamp, robot_pose)

    def wait_for_node(self, g: LidarGeometry, timeout: float = 60.0) -> None:
        """Until the node's subscriptions and publishers are matched with ours, then handshake()."""
        self.wait_until(
            lambda: (
                self.scan_pub.get_subscription_count() >= 1
                and self.pose_pub.get_subscription_count() >= 1
                and self.json_sub.get_publisher_count() >= 1
                and self.markers_sub.get_publisher_count() >= 1
            ),
            timeout,
            "the node's topics",
        )
        self.handshake(g, timeout)

    def handshake(self, g: LidarGeometry, timeout: float) -> None:
        """Warm-up scans of nothing, one at a time and stamped before ``START`` (ever closer, each
        within the scan clock's step of ``START``: the scene then goes on the warm-ups' time line),
        until one comes back as a map and as markers: matched here need not mean matched on the
        node's side, and a scene's scan sent before that would be lost. A view of nothing makes no
        element."""
        empty = np.full(g.n_beams, np.nan)
        end = time.monotonic() + timeout
        while not (self.maps and self.markers):
            assert self.proc.poll() is None, f"the node exited ({self.proc.returncode}):\n{self.output()}"
            assert time.monotonic() < end, f"timed out waiting for a warm-up map:\n{self.output()}"
            stamp = START - 0.4 / (1 + self.warmups)
            self.pose_pub.publish(self.pose_msg(stamp, (0.0,) * 6))
            self.scan_pub.publish(laser_scan(stamp, empty, g))
            self.warmups += 1
            self.spin(0.25)

    def scene_maps(self) -> list[dict]:
        """The maps of the scene's scans (not of handshake()'s)."""
        return [m for m in self.maps if m["stamp"] >= START]

    def paced(self, stamp: float, timeout: float = 10.0) -> None:
        """Until the node has mapped the scan of ``stamp`` (or a later one): the next scan then meets
        an empty queue however slow the machine. A scan may still be lost (best effort) or skipped
        (its pose came after it): that is tolerated, but not several in a row."""
        end = time.monotonic() + timeout
        while not (self.maps and self.maps[-1]["stamp"] >= stamp - 1e-6):
            assert self.proc.poll() is None, f"the node exited ({self.proc.returncode}):\n{self.output()}"
            if time.monotonic() >= end:
                self.misses += 1
                assert self.misses <= 3, f"no map for the last {self.misses} scans:\n{self.output()}"
                return
            self.spin(0.01)
        self.misses = 0

    def play(self, sim, g: LidarGeometry) -> None:
        """Every frame's pose (of ``pose_type``) and scan in lockstep, then until the last is mapped."""
        for f in sim:
            self.pose_pub.publish(self.pose_msg(f.stamp, f.robot_pose))
            self.scan_pub.publish(laser_scan(f.stamp, f.ranges, g))
            self.paced(f.stamp)
        self.wait_until(
            lambda: self.maps and self.maps[-1]["stamp"] >= sim[-1].stamp - 1e-6, 20.0, "the last map"
        )

    def stop(self, timeout: float = 20.0) -> tuple[int, str]:
        """SIGINT, then the exit status and the node's output."""
        self.proc.send_signal(signal.SIGINT)
        try:
            rc = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            rc = None
        self._log_file.close()
        return rc, self.output()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        if not self._log_file.closed:
            self._log_file.close()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def get_parameters(self, names):
        from rcl_interfaces.srv import GetParameters

        client = self.node.create_client(GetParameters, f"/{self.node_name}/get_parameters")
        self.wait_until(lambda: client.service_is_ready(), 20.0, "the parameter service")
        future = client.call_async(GetParameters.Request(names=list(names)))
        self.wait_until(future.done, 20.0, "the parameter values")
        return future.result().values


@pytest.fixture
def rig(tmp_path, monkeypatch):
    made = []

    def make(*args, **kwargs):
        made.append(Rig(tmp_path, monkeypatch, *args, **kwargs))
        return made[-1]

    yield make
    for r in made:
        r.close()


def domain_id(k: int) -> int:
    """A ROS domain of its own per xdist worker (process) and test ``k`` (0..4), within 1..100:
    Fast DDS derives ports from the domain id, and ids above 101 collide with ephemeral ports."""
    return 1 + (os.getpid() % 20) * 5 + k


def summary_counts(out: str) -> dict:
    """The node's summary line as numbers: scans received, processed, refused, skipped, maps."""
    (line,) = [line for line in out.splitlines() if "scans received" in line]
    pattern = r"(\d+) (?:scans received|processed|refused as messages)"
    received, processed, refused = (int(w) for w in re.findall(pattern, line))
    skipped = sum(int(n) for n in re.findall(r"[a-z_]+=(\d+)", line))
    maps = int(re.search(r"(\d+) maps published", line).group(1))
    return {
        "line": line,
        "received": received,
        "processed": processed,
        "refused": refused,
        "skipped": skipped,
        "maps": maps,
    }


def nearest(element, truth) -> tuple[int, float]:
    d = np.hypot(truth[:, 0] - element["t"][0], truth[:, 1] - element["t"][1])
    return int(np.argmin(d)), float(d.min())


def test_node_maps_a_simulated_scene_from_scans_and_pose_stamped(rig):
    """PoseStamped from a best-effort publisher (as MAVROS sends it); bad messages midway."""
    best_effort_pose = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    confirm_hits = 6  # the default is 3: the parameter shows in when elements are confirmed
    r = rig(
        {
            "classical": "sensor_aware",
            "mapping.confirm_hits": confirm_hits,
            "mapping.confirm_window": 8,
        },
        k=0,
        pose_qos=best_effort_pose,
    )
    sim = frames(scene(), 6.0)
    g = LidarGeometry()
    r.wait_for_node(g)

    # runtime settings are ROS parameters: given on the command line, or the runtime config's
    values = r.get_parameters(["mapping.confirm_hits", "mapping.max_age", "pose_type"])
    assert values[0].integer_value == confirm_hits and values[1].double_value == 1.0
    assert values[2].string_value == "pose"
    # the scan subscription is best effort (sensor-data QoS)
    (sub,) = r.node.get_subscriptions_info_by_topic(r.topics["scan"])
    assert sub.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT

    no_pose = range(70, 80)  # 0.5 s without a pose: scans beyond input.pose_max_age are skipped
    bad = {
        60: ("beams", lambda f: laser_scan(f.stamp, f.ranges[:-40], g)),  # angle_max disagrees
        61: ("increment", lambda f: laser_scan(f.stamp, f.ranges, g, angle_increment=0.0)),
        62: ("nan", lambda f: laser_scan(f.stamp, np.full_like(f.ranges, np.nan), g)),
    }

    # in lockstep (each scan mapped before the next is sent): the node does not pace a publisher,
    # and best effort drops the oldest of a full queue when parallel tests share the cores
    for k, f in enumerate(sim):
        if k not in no_pose:
            r.pose_pub.publish(pose_stamped(f.stamp, f.robot_pose))
        r.scan_pub.publish(bad[k][1](f) if k in bad else laser_scan(f.stamp, f.ranges, g))
        if k in (60, 61) or k in no_pose:  # refused, or maybe skipped: no map to wait for
            r.spin(1.0 / RATE)
        else:
            r.paced(f.stamp)
    r.wait_until(lambda: r.maps and r.maps[-1]["stamp"] >= sim[-1].stamp - 1e-6, 20.0, "the last map")
    truth = {round(f.stamp, 6): f for f in sim}
    maps = r.scene_maps()
    stamps = [m["stamp"] for m in maps]
    assert len(set(stamps)) == len(stamps) and {round(t, 6) for t in stamps} <= set(truth)
    assert len(maps) >= 0.5 * (len(sim) - 2 - len(no_pose)), len(maps)  # a floor: mostly in lockstep

    # the parameter: no element is confirmed before its confirm_hits-th scan
    first = next(i for i, m in enumerate(maps) if m["n_confirmed"])
    assert first == confirm_hits - 1, [m["n_confirmed"] for m in maps[: first + 1]]
    assert not any(m["n_confirmed"] for m in r.maps if m["stamp"] < START)  # a view of nothing

    # the objects, where they are, with the same id throughout once confirmed
    ids = {}
    settled = [m for m in maps if m["stamp"] >= START + 1.0]
    for m in settled:
        f = truth[round(m["stamp"], 6)]
        confirmed = [e for e in m["elements"] if e["confirmed"]]
        assert len(confirmed) == 3, (m["stamp"], m["elements"])
        for e in confirmed:
            obj, dist = nearest(e, f.ellipses)
            assert dist < 0.15, (m["stamp"], obj, e["t"], f.ellipses[obj])
            assert ids.setdefault(obj, e["id"]) == e["id"], f"object {obj} changed id at {m['stamp']}"
    assert sorted(ids) == [0, 1, 2] and len(set(ids.values())) == 3
    moving = truth[round(settled[-1]["stamp"], 6)].truth[2]
    walker = next(e for e in settled[-1]["elements"] if e["id"] == ids[2])
    assert np.allclose(walker["v"], moving[2:4], atol=0.15), (walker["v"], moving[2:4])

    # the markers say the same: a DELETEALL, then a cylinder and a label per element
    last = next(a for a in reversed(r.markers) if stamp_of(a.markers[0].header) == settled[-1]["stamp"])
    assert last.markers[0].action == 3
    cylinders = {m.id: m for m in last.markers if m.type == 3}
    labels = {m.id: m.text for m in last.markers if m.type == 9}
    assert set(cylinders) == set(labels) == {e["id"] for e in settled[-1]["elements"]}
    for e in settled[-1]["elements"]:
        c = cylinders[e["id"]]
        assert c.header.frame_id == "map"  # the pose messages' frame
        assert (c.pose.position.x, c.pose.position.y) == pytest.approx(tuple(e["t"]), abs=1e-6)
        assert (c.scale.x, c.scale.y) == pytest.approx((2 * e["r"][0], 2 * e["r"][1]), abs=1e-6)
        assert labels[e["id"]] == (str(e["id"]) if e["confirmed"] else f"{e['id']}?")

    # bad messages: counted, logged, and the node went on
    assert not {sim[60].stamp, sim[61].stamp} & set(stamps)  # refused as messages
    assert sim[62].stamp in stamps  # misses only: a view of nothing, processed
    assert not any(sim[k].stamp in stamps for k in range(75, 80))  # no pose within 0.2 s
    assert max(stamps) > sim[80].stamp
    rc, out = r.stop()
    assert rc == 0, out
    assert out.count("LaserScan skipped") == 2 and "scan skipped (bad_pose" in out, out
    c = summary_counts(out)
    assert c["received"] == c["processed"] + c["refused"] + c["skipped"], c["line"]
    # at least the scans mapped and the two refused, at most all sent
    assert len(r.maps) + 2 <= c["received"] <= len(sim) + r.warmups, (c["line"], r.warmups, len(r.maps))
    assert c["refused"] == 2 and "bad_pose=" in c["line"], c["line"]
    # a map per processed scan, every one heard here but warm-ups sent before the node matched ours
    warm_heard = len(r.maps) - len(maps)
    assert c["maps"] == c["processed"], c["line"]
    assert len(r.maps) <= c["maps"] <= len(r.maps) + (r.warmups - warm_heard), (c["line"], len(r.maps))
    assert not list(r.imports.iterdir()), "the pose-topic path imported tf2_ros or launch"


def test_node_runs_an_onnx_model_on_odometry(rig, tmp_path):
    """nav_msgs/Odometry from a reliable publisher; the detector an ONNX model given by ``-p``.
    The fixture's graph sees every segment as one ellipse 3 m ahead: the map must put it 3 m
    ahead of the odometry pose, however the robot moves."""
    model, _ = tiny_model(tmp_path, name="tiny")
    r = rig({"model": str(model), "detector.threads": 1}, k=1, pose_type="odometry")
    one = [{"id": 0, "rx": 0.3, "ry": 0.3, "trajectory": {"type": "static", "position": [5.0, 1.0]}}]
    sim = frames(scene(robot_velocity=(0.2, 0.1), objects=one), 3.0)
    g = LidarGeometry()
    r.wait_for_node(g)
    r.play(sim, g)
    poses = {round(f.stamp, 6): f.robot_pose for f in sim}
    settled = [m for m in r.scene_maps() if m["stamp"] >= START + 1.0]
    assert len(settled) >= 0.5 * (len(sim) - RATE), len(settled)  # a floor: mostly in lockstep
    for m in settled:
        (e,) = m["elements"]
        x, y, _, _, _, yaw = poses[round(m["stamp"], 6)]
        ahead = (x + 3.0 * math.cos(yaw), y + 3.0 * math.sin(yaw))
        assert e["confirmed"] and e["t"] == pytest.approx(ahead, abs=0.15), (m["stamp"], e["t"], ahead)
    assert r.markers[-1].markers[1].header.frame_id == "odom"
    rc, out = r.stop()
    assert rc == 0, out
    c = summary_counts(out)
    assert c["received"] == c["processed"] + c["refused"] + c["skipped"], c["line"]
    assert c["refused"] == 0 and len(r.maps) <= c["maps"] == c["processed"], c["line"]
    assert "stands in for the CNN" not in out  # the model was used, not the classical fallback


def test_node_runs_a_one_pass_model_and_keeps_two_touching_objects_apart(rig, tmp_path):
    """A one-pass model given by ``-p model`` (its card says so): the node maps the whole level
    scan at once, so two circles 2 cm apart, one segment for a per-segment detector, are two
    confirmed elements, each within its object's radius, with an id of its own. The hand-set net votes for the
    point one radius behind each return."""
    model = circles_model(tmp_path, radius=0.06)
    r = rig({"model": str(model), "detector.threads": 1}, k=4)
    two = [
        {"id": k, "rx": 0.06, "ry": 0.06, "trajectory": {"type": "static", "position": [3.0, y]}}
        for k, y in enumerate((-0.07, 0.07))
    ]
    sim = frames(scene(robot_velocity=(0.0, 0.0), objects=two), 2.0)
    g = LidarGeometry()
    r.wait_for_node(g)
    r.play(sim, g)
    truth = {round(f.stamp, 6): f for f in sim}
    settled = [m for m in r.scene_maps() if m["stamp"] >= START + 0.5]
    assert len(settled) >= 0.5 * (len(sim) - RATE / 2), len(settled)  # a floor: mostly in lockstep
    ids = {}
    for m in settled:
        f = truth[round(m["stamp"], 6)]
        confirmed = [e for e in m["elements"] if e["confirmed"]]
        assert len(confirmed) == 2, (m["stamp"], m["elements"])
        for e in confirmed:
            obj, dist = nearest(e, f.ellipses)
            assert dist < 0.06, (m["stamp"], obj, e["t"], f.ellipses[obj])  # within its radius
            assert ids.setdefault(obj, e["id"]) == e["id"], f"object {obj} changed id at {m['stamp']}"
    assert sorted(ids) == [0, 1] and len(set(ids.values())) == 2
    rc, out = r.stop()
    assert rc == 0, out
    c = summary_counts(out)
    assert c["refused"] == 0 and c["received"] == c["processed"] + c["skipped"], c["line"]
    assert "stands in for the CNN" not in out


def test_pose_type_tf_without_tf2_is_a_setup_error(rig):
    """tf2_ros is not among the wheels: pose_type=tf stops at once with exit status 2 (no restart)."""
    r = rig({"classical": "direct"}, k=2, pose_type="tf")
    rc = r.proc.wait(60)
    out = r.output()
    assert rc == 2 and "tf2_ros" in out and "pose_type=pose" in out, out
    assert "Traceback" not in out, out


def test_service_wrapper_starts_the_node_from_the_wheels(tmp_path, monkeypatch):
    """deploy/ellipsemap-node.sh (what ellipsemap.service runs) in an install whose venv holds
    rclpy: nothing under /opt/ros is sourced, the node comes up, SIGINT stops it with exit 0."""
    repo = Path(__file__).resolve().parents[1]
    prefix = tmp_path / "opt"
    (prefix / "bin").mkdir(parents=True)
    (prefix / "venv").symlink_to(Path(sys.prefix))  # this venv: rclpy from the wheels
    wrapper = prefix / "bin" / "ellipsemap-node"
    text = (repo / "deploy" / "ellipsemap-node.sh").read_text()
    wrapper.write_text(text.replace("@PREFIX@", str(prefix)).replace("@MODEL@", str(prefix / "none.onnx")))
    wrapper.chmod(0o755)
    env = dict(
        os.environ,
        ROS_DISTRO="no-such-distro",  # no /opt/ros/<distro>/setup.bash to source
        ROS_DOMAIN_ID=str(domain_id(3)),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_LOG_DIR=str(tmp_path / "ros_log"),
        ELLIPSEMAP_CLASSICAL="direct",
        ELLIPSEMAP_POSE_TYPE="none",
        ELLIPSEMAP_CONFIG_DIR=str(repo / "conf" / "runtime"),
        ELLIPSEMAP_SCAN_TOPIC=f"/t{os.getpid()}_3/scan",
        PYTHONUNBUFFERED="1",
    )
    # as systemd starts it: not re-executed by the wheels' bootstrap and without its library path
    for var in (
        "ROS_LOCALHOST_ONLY",
        "ELLIPSEMAP_ROS_SETUP",
        "_ROS_WHEELS_BOOTSTRAP_COMPLETE",
        "LD_LIBRARY_PATH",
    ):
        env.pop(var, None)
    log = tmp_path / "node.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([str(wrapper)], stdout=out, stderr=subprocess.STDOUT, env=env)
        try:
            end = time.monotonic() + 60
            while " -> " not in log.read_text():  # the node's "up" line: its topics
                assert proc.poll() is None and time.monotonic() < end, log.read_text()
                time.sleep(0.1)
            proc.send_signal(signal.SIGINT)
            rc = proc.wait(20)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    text = log.read_text()
    assert rc == 0 and "0 scans received" in text, text
    assert "/opt/ros" not in text and "classical:=direct" in text, text
