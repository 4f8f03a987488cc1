"""ROS message conversion (with the rosbags message types) and the ROS 2 node's callbacks against a
stand-in for rclpy (fast, and each callback called directly); tests/test_ros_node.py runs the node
for real."""

import json
import math
import re
import sys
import types

import numpy as np
import pytest

pytest.importorskip("rosbags")
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from ellipsemap.runtime import (  # noqa: E402
    MapElement,
    SituationAwareness,
    ros,  # noqa: E402
)
from ellipsemap.runtime.replay import synth  # noqa: E402

TS = get_typestore(Stores.ROS2_HUMBLE)


def laser_scan(
    ranges, angle_min=-1.0, inc=0.01, angle_max=None, stamp=(12, 500_000_000), frame="/laser", ts=TS
):
    n = len(ranges)
    spec = {
        "header": {"stamp": {"sec": stamp[0], "nanosec": stamp[1]}, "frame_id": frame},
        "angle_min": angle_min,
        "angle_max": angle_min + (n - 1) * inc if angle_max is None else angle_max,
        "angle_increment": inc,
        "range_min": 0.05,
        "range_max": 20.0,
        "ranges": np.asarray(ranges, np.float32),
    }
    return ros.build_message(ts, "sensor_msgs/msg/LaserScan", spec)


def element(ident=7, t=(1.0, 2.0), psi=0.3, r=(0.5, 0.2), confirmed=True):
    z2 = np.zeros((2, 2))
    return MapElement(
        id=ident,
        t=np.array(t),
        v=np.array([0.1, 0.0]),
        psi=psi,
        w=0.0,
        r=np.array(r),
        confirmed=confirmed,
        cov_t=np.eye(2) * 0.01,
        cov_v=z2 + 0.0,
        var_psi=0.01,
        var_w=1.0,
        cov_r=np.eye(2) * 1e-4,
        last_update=12.5,
    )


# --- LaserScan ---------------------------------------------------------------------------------
def test_laser_scan_to_frame():
    msg = laser_scan([1.0, np.inf, np.nan, 0.0, 2.5])
    f = ros.laser_scan_to_frame(msg)
    assert f.stamp == 12.5 and f.frame_id == "laser" and f.pose is None
    assert (
        f.ranges.dtype == np.float64
        and f.ranges[0] == 1.0
        and np.isinf(f.ranges[1])
        and np.isnan(f.ranges[2])
    )
    assert f.ranges[3] == 0.0
    g = f.geometry
    assert g.n_beams == 5 and g.angle_min == pytest.approx(-1.0) and g.angle_increment == pytest.approx(0.01)
    assert g.range_max == pytest.approx(20.0)


def test_laser_scan_zero_stamp_falls_back():
    f = ros.laser_scan_to_frame(laser_scan([1.0] * 3, stamp=(0, 0)), fallback_stamp=99.0)
    assert f.stamp == 99.0


def test_laser_scan_ros1_message():
    ts1 = get_typestore(Stores.ROS1_NOETIC)
    f = ros.laser_scan_to_frame(laser_scan([1.0] * 4, ts=ts1))
    assert f.geometry.n_beams == 4


@pytest.mark.parametrize("kw", [dict(angle_max=2.0), dict(inc=0.0), dict(inc=-0.01), dict(inc=float("nan"))])
def test_laser_scan_inconsistent(kw):
    with pytest.raises(ValueError):
        ros.laser_scan_to_frame(laser_scan([1.0] * 10, **kw))
    with pytest.raises(ValueError):
        ros.laser_scan_to_frame(laser_scan([]))


def test_frame_round_trip_through_cdr():
    frame = synth.scans([(0.0, 0.0, 0.0)], [[2, 0, 0, 0.3, 0.3]])[0]
    msg = ros.build_message(TS, "sensor_msgs/msg/LaserScan", ros.frame_to_laser_scan_spec(frame))
    back = ros.laser_scan_to_frame(
        TS.deserialize_cdr(TS.serialize_cdr(msg, "sensor_msgs/msg/LaserScan"), "sensor_msgs/msg/LaserScan")
    )
    assert back.geometry.same_as(frame.geometry, tol=1e-6)
    np.testing.assert_allclose(back.ranges, frame.ranges, rtol=1e-6)
    assert back.stamp == pytest.approx(frame.stamp)


# --- markers -----------------------------------------------------------------------------------
def test_map_to_marker_array():
    elements = [element(7, confirmed=True), element(9, t=(-1, 0), psi=-1.2, r=(0.3, 0.3), confirmed=False)]
    msg = ros.map_to_marker_array(elements, 12.25, "world")
    assert msg.__msgtype__ == "visualization_msgs/msg/MarkerArray"
    first, *rest = msg.markers
    assert first.action == 3 and len(rest) == 4
    cyl = [m for m in rest if m.type == 3]
    txt = [m for m in rest if m.type == 9]
    assert [m.id for m in cyl] == [7, 9] and [m.text for m in txt] == ["7", "9?"]
    c = cyl[0]
    assert c.header.frame_id == "world" and (c.header.stamp.sec, c.header.stamp.nanosec) == (12, 250_000_000)
    assert (c.scale.x, c.scale.y) == pytest.approx((1.0, 0.4))
    q = c.pose.orientation
    assert (q.x, q.y) == (0.0, 0.0) and 2 * math.atan2(q.z, q.w) == pytest.approx(0.3)
    assert (c.pose.position.x, c.pose.position.y) == (1.0, 2.0)
    assert c.color.g > c.color.r and cyl[1].color.a < c.color.a  # tentative: orange, translucent
    raw = TS.serialize_cdr(msg, ros.MARKER_TYPE)
    back = TS.deserialize_cdr(raw, ros.MARKER_TYPE)
    assert [m.id for m in back.markers] == [m.id for m in msg.markers]
    assert back.markers[1].scale.x == pytest.approx(1.0)


def test_marker_specs_skip_non_finite_and_empty_map():
    specs = ros.marker_specs([element(1, t=(np.nan, 0.0))], 1.0, "map")
    assert len(specs) == 1 and specs[0]["action"] == ros.DELETEALL
    assert len(ros.map_to_marker_array([], 1.0, "map").markers) == 1


# --- JSON --------------------------------------------------------------------------------------
def test_map_to_json_is_as_dict():
    e = element()
    record = json.loads(ros.map_to_json([e], 12.5))
    assert record["stamp"] == 12.5 and record["n"] == 1 and record["n_confirmed"] == 1
    assert record["elements"][0] == json.loads(json.dumps(e.as_dict()))
    assert ros.element_dict(e) == e.as_dict()


def test_map_to_json_non_finite_and_numpy_types():
    e = element(ident=np.int64(3), confirmed=np.bool_(True), psi=np.float64("nan"))
    line = ros.map_to_json([e], np.float64(1.5))
    assert "\n" not in line and "NaN" not in line
    record = json.loads(line)
    assert record["elements"][0]["psi"] is None and record["elements"][0]["id"] == 3
    assert record["elements"][0]["confirmed"] is True
    assert json.loads(ros.map_to_json([], None)) == {"stamp": None, "n": 0, "n_confirmed": 0, "elements": []}


# --- the node, against a stand-in for rclpy -----------------------------------------------------
def _fake_msg_class(typename):
    """An rclpy-like message class: attributes with defaults, nested messages pre-built."""
    fields = TS.fielddefs[typename][1]

    def init(self):
        for name, (nodetype, desc) in fields:
            if nodetype == 2:
                setattr(self, name, _fake_msg_class(desc)())
            else:
                setattr(self, name, ros.messages._default(TS, nodetype, desc))

    return type(typename.rsplit("/", 1)[-1], (), {"__init__": init})


class _Node:
    def __init__(self, name, parameter_overrides=()):
        self.name, self.params = name, {}
        self.overrides = dict(parameter_overrides)
        self.subs, self.pubs = {}, {}

    def has_parameter(self, name):
        return name in self.params

    def declare_parameter(self, name, default, descriptor=None):
        self.params[name] = self.overrides.get(name, default)

    def get_parameter(self, name):
        return types.SimpleNamespace(value=self.params[name])

    def get_logger(self):
        return types.SimpleNamespace(info=lambda *a: None, warning=lambda *a: None)

    def create_publisher(self, cls, topic, qos):
        pub = types.SimpleNamespace(cls=cls, topic=topic, sent=[])
        pub.publish = pub.sent.append
        self.pubs[topic] = pub
        return pub

    def create_subscription(self, cls, topic, callback, qos):
        self.subs[topic] = (cls, callback)


@pytest.fixture
def fake_rclpy(monkeypatch):
    def module(name, **attrs):
        m = types.ModuleType(name)
        m.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, m)
        return m

    msgs = {
        "std_msgs.msg": ["std_msgs/msg/String"],
        "sensor_msgs.msg": ["sensor_msgs/msg/LaserScan"],
        "visualization_msgs.msg": ["visualization_msgs/msg/Marker", "visualization_msgs/msg/MarkerArray"],
        "geometry_msgs.msg": ["geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped"],
        "nav_msgs.msg": ["nav_msgs/msg/Odometry"],
    }
    for mod, names in msgs.items():
        module(mod.split(".")[0])
        module(mod, **{n.rsplit("/", 1)[-1]: _fake_msg_class(n) for n in names})
    module("rclpy")
    module("rclpy.node", Node=_Node)
    module("rclpy.parameter", Parameter=lambda name, value=None: (name, value))
    module("rclpy.qos", qos_profile_sensor_data="sensor_data")
    module("rcl_interfaces")
    module("rcl_interfaces.msg", ParameterDescriptor=lambda **kw: kw)
    return sys.modules


def test_node_end_to_end(fake_rclpy):
    params = {
        "classical": "direct",
        "scan_topic": "/scan",
        "pose_topic": "/odom",
        "pose_type": "odometry",
        "mapping.confirm_hits": 2,
        "input.calibration.yaw_deg": 0.0,
    }
    node = ros.SituationAwarenessNode(parameter_overrides=params)
    assert node.sa.map_config.confirm_hits == 2  # a ROS parameter reached the runtime
    assert "mapping.max_age" in node.node.params and "perception.min_hits" in node.node.params
    _, on_scan = node.node.subs["/scan"]
    _, on_pose = node.node.subs["/odom"]
    poses = [(0.05 * k, 0.0, 0.0) for k in range(6)]
    frames = synth.scans(poses, [[2.5, 0.4, 0.2, 0.3, 0.2]])
    for frame in frames:
        odom = ros.build_message(
            TS, "nav_msgs/msg/Odometry", synth._pose_specs(frame, "odom", "laser", "odometry")
        )
        on_pose(odom)
        assert on_scan(
            ros.build_message(TS, "sensor_msgs/msg/LaserScan", ros.frame_to_laser_scan_spec(frame))
        )
    markers = node.node.pubs["ellipsemap/markers"].sent
    texts = node.node.pubs["ellipsemap/map_json"].sent
    assert len(markers) == len(texts) == 6
    last = markers[-1].markers
    assert last[0].action == 3 and last[1].type == 3 and last[1].header.frame_id == "odom"
    record = json.loads(texts[-1].data)
    assert record["n_confirmed"] == 1
    assert record["elements"][0]["t"] == pytest.approx([2.5, 0.4], abs=0.15)
    bad = laser_scan([1.0] * 10, angle_max=3.0)
    assert on_scan(bad) is False and node.bad_scans == 1


def test_node_static_scanner(fake_rclpy):
    sa = SituationAwareness.with_classical("direct")
    node = ros.SituationAwarenessNode(sa=sa, parameter_overrides={"pose_type": "none"})
    assert node.sa is sa and "/odom" not in node.node.subs
    _, on_scan = node.node.subs["scan"]
    for frame in synth.scans([(0.0, 0.0, 0.0)] * 3, [[2.5, 0.4, 0.2, 0.3, 0.2]]):
        assert on_scan(
            ros.build_message(TS, "sensor_msgs/msg/LaserScan", ros.frame_to_laser_scan_spec(frame))
        )
    assert node.node.pubs["ellipsemap/markers"].sent[-1].markers[1].header.frame_id == "laser"


def test_node_needs_rclpy(monkeypatch, capsys):
    # as where neither ROS nor the wheels are: an earlier test may have imported rclpy.node and
    # friends, and a submodule left in sys.modules would import without its parent
    for name in {"rclpy", *(m for m in sys.modules if m.startswith("rclpy."))}:
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(ImportError):
        ros.SituationAwarenessNode()
    assert ros.node_main([]) == 2
    assert "rclpy not found" in capsys.readouterr().err


def test_bad_pose_messages_are_counted(fake_rclpy):
    node = ros.SituationAwarenessNode(parameter_overrides={"classical": "direct", "pose_type": "pose"})
    _, on_pose = node.node.subs["pose"]

    def pose_msg(stamp, w, x=0.0):
        spec = {
            "header": ros.header_spec(stamp, "map"),
            "pose": {"position": {"x": x}, "orientation": {"w": w}},
        }
        return ros.build_message(TS, "geometry_msgs/msg/PoseStamped", spec)

    assert on_pose(pose_msg(5.0, 1.0))
    assert not on_pose(pose_msg(5.1, 0.0))  # an all-zero quaternion: refused by the node
    assert node.counts["poses"] == 2 and node.counts["pose_messages_refused"] == 1
    assert "2 poses received, 1 refused" in node.summary()
    # finite but beyond input.max_abs_position: refused by the runtime, and counted once
    assert not on_pose(pose_msg(5.2, 1.0, x=1e9))
    assert node.sa.stats()["poses_rejected"] == 1 and node.counts["pose_messages_refused"] == 1
    assert on_pose(pose_msg(5.3, 1.0))
    summary = node.summary()
    assert "4 poses received, 2 refused" in summary
    received, refused = (int(n) for n in re.search(r"(\d+) poses received, (\d+) refused", summary).groups())
    assert received - refused == 2  # the poses that were taken


@pytest.mark.parametrize("context_down", [True, False])
def test_a_shutdown_landing_while_the_executor_waits_is_a_clean_stop(
    fake_rclpy, monkeypatch, capsys, context_down
):
    """SIGINT's handler shuts the context down; landing while the executor builds its wait set,
    rclpy raises RCLError ("the given context is not valid"), not ExternalShutdownException: the
    node still stops with exit 0 and its summary. The same error with the context alive is a
    real failure and propagates."""
    from ellipsemap.runtime.ros import node as node_module

    class RCLError(RuntimeError):
        pass

    alive = {"ok": True}

    def spin(_node):
        alive["ok"] = not context_down
        raise RCLError("failed to initialize wait set: the given context is not valid")

    executors = types.ModuleType("rclpy.executors")
    executors.ExternalShutdownException = type("ExternalShutdownException", (Exception,), {})
    monkeypatch.setitem(sys.modules, "rclpy.executors", executors)
    rclpy = fake_rclpy["rclpy"]
    for name, fn in {
        "init": lambda args=None: None,
        "spin": spin,
        "ok": lambda: alive["ok"],
        "try_shutdown": lambda: None,
    }.items():
        monkeypatch.setattr(rclpy, name, fn, raising=False)

    class Node:
        node = types.SimpleNamespace(destroy_node=lambda: None)

        def summary(self):
            return "ellipsemap: 3 scans received"

    monkeypatch.setattr(node_module, "SituationAwarenessNode", Node)
    if context_down:
        assert node_module.node_main([]) == 0
    else:
        with pytest.raises(RCLError):
            node_module.node_main([])
    assert "3 scans received" in capsys.readouterr().err  # the summary, either way


def _fields(msg):
    """A fake message's fields as nested plain values, to compare two messages."""
    if hasattr(msg, "__dict__"):
        return {k: _fields(v) for k, v in vars(msg).items()}
    return msg.tolist() if isinstance(msg, np.ndarray) else msg


def test_reused_markers_carry_nothing_of_the_map_before(fake_rclpy):
    """The node refills the Marker objects of the last map for the next: each published marker
    equals one made fresh from its spec, after a map of more elements and of other kinds."""
    node = ros.SituationAwarenessNode(parameter_overrides={"classical": "direct", "pose_type": "none"})
    Marker = fake_rclpy["visualization_msgs.msg"].Marker
    element = {"t": [2.0, 1.0], "r": [0.4, 0.2], "psi": 0.3}
    before = [{**element, "id": i, "confirmed": i % 2 == 0} for i in range(3)]
    after = [{**element, "id": 7, "t": [-1.0, 4.0], "psi": -1.2, "confirmed": False}]
    node._markers(ros.marker_specs(before, 1.0, "map", height=0.5))
    specs = ros.marker_specs(after, 2.0, "odom", height=1.5)
    reused = node._markers(specs)
    assert len(reused) == len(specs) == 3 and reused[1] is node._marker_pool[1]  # reused, not made
    for m, spec in zip(reused, specs):
        assert _fields(m) == _fields(ros.node._fill(Marker(), spec))
