"""Replay of recordings through the runtime: the five real recordings, the CARMEN reader by hand,
pose sources (pose topic, odometry, tf chain), and the outputs read back."""

import gzip
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from ellipsemap.runtime import SituationAwareness  # noqa: E402
from ellipsemap.runtime.replay import (
    ReplayError,
    carmen_geometry,
    open_recording,  # noqa: E402
    replay,
    synth,
)

REPO = Path(__file__).resolve().parents[1]


def _real_dir():
    for d in (
        os.environ.get("ELLIPSEMAP_REAL_DATA"),
        REPO / "shared/data/real",
        REPO.parent / "shared/data/real",
    ):
        if d and Path(d).is_dir():
            return Path(d)
    return None


REAL = _real_dir()
REAL_FILES = [
    "demo_stationary_simple_environment.bag",
    "positive_1.bag",
    "ccny_demo.bag",
    "intel-corrected.log.gz",
    "freiburg-campus-corrected.log.gz",
]
needs_real = pytest.mark.skipif(REAL is None, reason="the real recordings (shared/data/real) are not here")


def direct_sa(**kw):
    """The fastest classical fit stands in for the CNN (the model's UTM-30LX geometry: every
    recording is resampled onto it, as for the CNN)."""
    return SituationAwareness.with_classical("direct", **kw)


def check_counts(s):
    assert s.consistent(), (s.scans_read, s.scans_processed, s.scans_skipped)
    assert s.scans_read == s.scans_processed + sum(s.scans_skipped.values())
    assert s.elements_final == s.elements_created - s.elements_deleted
    assert s.elements_confirmed <= s.elements_created
    assert s.confirmed_final <= s.elements_final <= s.max_map_size or s.elements_final == 0


# --- the real recordings ------------------------------------------------------------------------
@needs_real
@pytest.mark.parametrize("name", REAL_FILES)
def test_real_recording_replays(name):
    n = 150
    s = replay(REAL / name, direct_sa(), max_scans=n)
    check_counts(s)
    assert s.scans_read == n and s.stopped == "max_scans"
    assert s.scans_processed >= 0.9 * n, s.scans_skipped
    assert s.detections > 0 and s.elements_created > 0
    assert s.max_map_size < 100  # bounded: the life cycle deletes what is not seen
    assert 0 < s.ms_per_scan < 500
    if name.endswith(".bag"):
        assert s.pose_source.startswith("none") and s.format == "ros1"
    else:
        assert s.pose_source.startswith("log") and s.format == "carmen"
    if name.startswith("freiburg"):  # its log has no timestamps: they are synthesised
        assert s.notes["stamps_synthesised"] == n


@needs_real
def test_real_bag_geometry_and_topic():
    rec = open_recording(REAL / "positive_1.bag")
    g = rec.first_geometry()
    assert rec.topic == "right_scan" and g.n_beams == 768
    assert math.degrees(g.angle_min) == pytest.approx(-135.0, abs=1e-4)
    assert math.degrees(g.angle_increment) == pytest.approx(0.3516, abs=1e-4)
    assert g.range_max == pytest.approx(11.0)
    f = next(rec.frames())
    assert f.frame_id == "right_laser" and f.ranges.dtype == np.float64 and f.pose == (0.0, 0.0, 0.0)
    rec.close()


@needs_real
def test_intel_first_line_by_hand():
    """The first FLASER line of the Intel log, read by eye: 180 beams, 1.09 1.08 1.08 ... 1.23,
    ``81.83`` (no return) at beams 110-113, 115-120, 122-126, pose 0.600266 -0.0320327 -0.354665,
    ipc timestamp 32.9068."""
    rec = open_recording(REAL / "intel-corrected.log.gz")
    f = next(rec.frames())
    g = f.geometry
    assert g.n_beams == 180
    assert g.angle_min == pytest.approx(-math.pi / 2)
    assert g.angle_increment == pytest.approx(math.radians(1.0))
    assert math.degrees(g.angle_max) == pytest.approx(89.0)  # the SICK's 181st beam is not logged
    assert f.ranges[:3].tolist() == [1.09, 1.08, 1.08] and f.ranges[-1] == 1.23
    nan = np.flatnonzero(np.isnan(f.ranges)).tolist()
    assert nan == [110, 111, 112, 113, 115, 116, 117, 118, 119, 120, 122, 123, 124, 125, 126]
    assert f.ranges[114] == 8.59 and f.ranges[121] == 7.73
    assert f.pose == pytest.approx((0.600266, -0.0320327, -0.354665))
    assert f.stamp == pytest.approx(32.9068)
    rec.close()


@needs_real
def test_freiburg_geometry():
    f = next(open_recording(REAL / "freiburg-campus-corrected.log.gz").frames())
    assert f.geometry.n_beams == 360
    assert f.geometry.angle_increment == pytest.approx(math.radians(0.5))
    assert math.degrees(f.geometry.angle_max) == pytest.approx(89.5)


# --- CARMEN reader -------------------------------------------------------------------------------
def test_carmen_geometry_reading():
    assert carmen_geometry(180).angle_increment == pytest.approx(math.radians(1))
    assert carmen_geometry(181).angle_max == pytest.approx(math.pi / 2)
    assert carmen_geometry(360).angle_increment == pytest.approx(math.radians(0.5))
    assert carmen_geometry(361).angle_max == pytest.approx(math.pi / 2)
    g = carmen_geometry(91)  # anything else: 180 deg, both ends included
    assert g.angle_min == pytest.approx(-math.pi / 2) and g.angle_max == pytest.approx(math.pi / 2)


def test_carmen_line_by_hand(tmp_path):
    ranges = ["1.5"] * 180
    ranges[0], ranges[90], ranges[179] = "2.25", "81.91", "80.0"
    line = f"FLASER 180 {' '.join(ranges)} 1.5 -2.0 0.25 1.4 -2.1 0.2 1234.5 host 1234.6\n"
    path = tmp_path / "one.log"
    path.write_text(
        "# a comment\nPARAM robot_frontlaser_offset 0.0 nohost 0\nODOM 0 0 0 0 0 0 1 h 1\n" + line
    )
    frames = list(open_recording(path).frames())
    assert len(frames) == 1
    f = frames[0]
    assert f.stamp == 1234.5 and f.pose == (1.5, -2.0, 0.25) and f.frame_id == "laser"
    assert f.ranges[0] == 2.25 and np.isnan(f.ranges[90]) and np.isnan(f.ranges[179])
    assert np.isfinite(f.ranges).sum() == 178
    assert f.geometry.angles[0] == pytest.approx(-math.pi / 2)  # beam 0: right
    assert f.geometry.angles[90] == pytest.approx(0.0)  # beam 90: forward
    odom = next(open_recording(path, pose="odom").frames())
    assert odom.pose == (1.4, -2.1, 0.2)
    assert next(open_recording(path, pose="none").frames()).pose == (0.0, 0.0, 0.0)


def test_carmen_robotlaser1_line(tmp_path):
    n = 5
    line = (
        "ROBOTLASER1 0 -1.0 2.0 0.5 30.0 0.01 0 5 1 2 3 4 90 0 "
        "1.0 2.0 0.5 1.1 2.1 0.6 0.0 0.0 0.3 0.3 0 99.5 host 99.6\n"
    )
    path = tmp_path / "new.clf"
    path.write_text(line)
    f = next(open_recording(path).frames())
    assert f.geometry.n_beams == n and f.geometry.angle_min == -1.0 and f.geometry.angle_increment == 0.5
    assert f.ranges[:4].tolist() == [1, 2, 3, 4] and np.isnan(f.ranges[4])  # 90 m: beyond range
    assert f.pose == (1.0, 2.0, 0.5) and f.stamp == 99.5


def test_carmen_missing_stamps_are_synthesised(tmp_path):
    frames = synth.scans([(0.0, 0.0, 0.0)] * 3, [[2, 0, 0, 0.3, 0.3]], geometry=carmen_geometry(180))
    text = "\n".join(synth.carmen_line(f) for f in frames)
    text = text.replace(f"{frames[0].stamp:.6f}", "0").replace(f"{frames[1].stamp:.6f}", "0")
    text = text.replace(f"{frames[2].stamp:.6f}", "0")
    path = tmp_path / "nostamps.log"
    path.write_text(text + "\n")
    rec = open_recording(path, period=0.5)
    assert [f.stamp for f in rec.frames()] == [0.0, 0.5, 1.0]
    assert rec.counts.notes["stamps_synthesised"] == 3


def test_carmen_gz_and_bad_line_skipped(tmp_path):
    frames = synth.scans(
        [(0.1 * k, 0.0, 0.0) for k in range(6)], [[2, 0.5, 0, 0.3, 0.3]], geometry=carmen_geometry(180)
    )
    lines = [synth.carmen_line(f) for f in frames]
    lines[2] = lines[2][: len(lines[2]) // 2]  # a line cut in the middle
    lines[4] = "FLASER 180 not numbers at all"
    path = tmp_path / "bad_middle.log.gz"
    path.write_bytes(gzip.compress(("\n".join(lines) + "\n").encode()))
    s = replay(path, direct_sa())
    check_counts(s)
    assert s.scans_read == 6 and s.scans_skipped["bad_line"] == 2 and s.scans_processed == 4
    assert "line 3" in s.skip_examples["bad_line"]


# --- pose sources -------------------------------------------------------------------------------
WORLD = [[3.0, 1.0, 0.4, 0.35, 0.2]]  # one ellipse in the world
POSES = [(0.05 * k, -0.02 * k, 0.03 * k) for k in range(12)]


def _world_element(s, sa):
    assert s.scans_processed == len(POSES)
    confirmed = [e for e in sa.map() if e.confirmed]
    assert len(confirmed) == 1, sa.map()
    return confirmed[0]


@pytest.mark.parametrize(
    "writer,pose",
    [
        ("ros2", "odometry"),
        ("ros2", "pose"),
        ("ros1", "tf"),
        ("ros1", "odometry"),
        ("ros2", "tf"),
        ("mcap", "pose"),
    ],
)
def test_pose_sources_put_the_map_in_the_world(tmp_path, writer, pose):
    frames = synth.scans(POSES, WORLD)
    path = tmp_path / ("rec.bag" if writer == "ros1" else "rec")
    base = "base_link" if pose == "tf" else None
    if writer == "ros1":
        synth.write_ros1_bag(path, frames, pose=pose, base=base)
    else:
        synth.write_ros2_bag(
            path, frames, pose=pose, base=base, storage="mcap" if writer == "mcap" else "sqlite3"
        )
    sa = direct_sa()
    s = replay(path, sa)
    check_counts(s)
    kind = {
        "odometry": "nav_msgs/msg/Odometry",
        "pose": "geometry_msgs/msg/PoseStamped",
        "tf": "tf odom -> laser",
    }
    assert kind[pose] in s.pose_source and s.world_frame == "odom"
    e = _world_element(s, sa)
    assert e.t == pytest.approx([3.0, 1.0], abs=0.15)  # the world position, not the sensor's view


def test_tf_explicit_frames(tmp_path):
    frames = synth.scans(POSES, WORLD)
    path = synth.write_ros2_bag(tmp_path / "rec", frames, pose="tf", base="base_link", storage="mcap")
    inner = next(path.glob("*.mcap"))  # the storage file opens its bag directory
    rec = open_recording(inner, pose="tf", base_frame="base_link", world_frame="odom")
    assert rec.pose_source == "tf odom -> base_link" and rec.format == "ros2"
    f = list(rec.frames())[5]
    assert f.pose == pytest.approx((POSES[5][0], POSES[5][1], 0, 0, 0, POSES[5][2]), abs=1e-9)
    with pytest.raises(ReplayError, match="tf does not connect"):
        open_recording(path, pose="tf", world_frame="map")


def test_static_scanner_without_pose(tmp_path):
    frames = synth.scans([(0.0, 0.0, 0.0)] * 8, WORLD)
    path = synth.write_ros2_bag(tmp_path / "static", frames)
    sa = direct_sa()
    s = replay(path, sa)
    assert s.pose_source.startswith("none") and s.world_frame == "laser"
    assert sa.map(confirmed_only=True)[0].t == pytest.approx([3.0, 1.0], abs=0.15)
    s2 = replay(path, direct_sa(), pose="none")
    assert s2.scans_processed == 8


def test_explicit_pose_topic_and_missing_pose(tmp_path):
    frames = synth.scans(POSES, WORLD)
    path = synth.write_ros2_bag(tmp_path / "rec", frames, pose="odometry", pose_topic="/robot/odom")
    s = replay(path, direct_sa(), pose_topic="/robot/odom")
    assert s.pose_source.startswith("topic /robot/odom") and s.scans_processed == len(POSES)
    assert open_recording(path, pose="none").pose_source.startswith("none")
    # poses for the first half only: the later scans have none and are skipped as bad_pose
    half = synth.write_ros2_bag(tmp_path / "half", frames, pose="odometry", pose_frames=6)
    s = replay(half, direct_sa())
    check_counts(s)
    assert s.scans_processed == 6 + 1  # one more within pose_max_age (0.2 s) of the last pose
    assert s.scans_skipped == {"bad_pose": len(POSES) - 7}
    assert s.notes["scans_without_pose"] == len(POSES) - 7


def test_poses_interpolated_to_the_scan_stamp(tmp_path):
    frames = synth.scans([(float(k), 0.0, 0.0) for k in range(4)], WORLD, dt=0.1)
    path = synth.write_ros2_bag(tmp_path / "rec", frames, pose="odometry")
    rec = open_recording(path)
    assert rec._track.at(100.05)[0] == pytest.approx([0.5, 0.0, 0.0])  # halfway between two poses
    assert rec._track.at(100.0 + 0.3 + 0.19)[0] == pytest.approx([3.0, 0.0, 0.0])  # nearest, within max age
    assert rec._track.at(100.0 + 0.3 + 0.25) is None  # too far past the last
    rec.close()


# --- outputs ------------------------------------------------------------------------------------
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_outputs_read_back(tmp_path, storage):
    from rosbags.highlevel import AnyReader

    frames = synth.scans(POSES, WORLD)
    path = synth.write_ros1_bag(tmp_path / "in.bag", frames, pose="odometry")
    jsonl, bag = tmp_path / "out" / "map.jsonl", tmp_path / "out" / "map_bag"
    s = replay(path, direct_sa(), out_jsonl=jsonl, out_bag=bag, bag_storage=storage)
    assert s.outputs == {"jsonl": str(jsonl), "bag": str(bag)}
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["map.jsonl", "map_bag"]  # no temp left
    lines = [json.loads(x) for x in jsonl.read_text().splitlines()]
    assert len(lines) == s.scans_processed
    assert [x["stamp"] for x in lines] == pytest.approx([f.stamp for f in frames])
    last = lines[-1]["elements"]
    keys = {
        "id",
        "t",
        "v",
        "psi",
        "w",
        "r",
        "confirmed",
        "cov_t",
        "cov_v",
        "var_psi",
        "var_w",
        "cov_r",
        "last_update",
        "status",
    }
    assert last and set(last[0]) == keys
    with AnyReader([bag]) as reader:
        topics = {t: (i.msgtype, i.msgcount) for t, i in reader.topics.items()}
        assert topics["/ellipsemap/markers"] == ("visualization_msgs/msg/MarkerArray", s.scans_processed)
        assert topics["/scan"] == ("sensor_msgs/msg/LaserScan", s.scans_processed)
        assert topics["/tf"] == ("tf2_msgs/msg/TFMessage", s.scans_processed)
        conns = [c for c in reader.connections if c.topic == "/ellipsemap/markers"]
        arrays = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
    msg = arrays[-1]
    assert msg.markers[0].action == 3  # DELETEALL, then the elements
    cylinders = [m for m in msg.markers if m.type == 3]
    texts = [m for m in msg.markers if m.type == 9]
    assert len(cylinders) == len(texts) == len(last)
    by_id = {e["id"]: e for e in last}
    for c, t in zip(cylinders, texts):
        e = by_id[c.id]
        assert c.header.frame_id == "odom"
        assert (c.scale.x, c.scale.y) == pytest.approx((2 * e["r"][0], 2 * e["r"][1]))
        assert 2 * math.atan2(c.pose.orientation.z, c.pose.orientation.w) == pytest.approx(e["psi"])
        assert (c.pose.position.x, c.pose.position.y) == pytest.approx(tuple(e["t"]))
        assert t.text.rstrip("?") == str(c.id)


def test_outputs_replace_old_ones_and_vanish_on_error(tmp_path):
    frames = synth.scans(POSES[:4], WORLD)
    path = synth.write_ros2_bag(tmp_path / "in", frames)
    jsonl, bag = tmp_path / "map.jsonl", tmp_path / "map_bag"
    jsonl.write_text("old\n")
    bag.mkdir()
    (bag / "stale").write_text("x")
    replay(path, direct_sa(), out_jsonl=jsonl, out_bag=bag)
    assert jsonl.read_text() != "old\n" and not (bag / "stale").exists()
    before = sorted(p.name for p in tmp_path.iterdir())
    bad = tmp_path / "bad.log"
    bad.write_text("FLASER 3 x y z\n")
    with pytest.raises(ReplayError):
        replay(bad, direct_sa(), out_jsonl=tmp_path / "new.jsonl", out_bag=tmp_path / "new_bag")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(before + ["bad.log"])  # nothing half-written


def test_summary_dict_and_print(tmp_path, capsys):
    frames = synth.scans(POSES[:5], WORLD)
    path = synth.write_ros2_bag(tmp_path / "in", frames)
    s = replay(path, direct_sa(), show=True)
    d = s.as_dict()
    json.dumps(d)
    for key in (
        "scans_read",
        "scans_processed",
        "scans_skipped",
        "elements_created",
        "elements_confirmed",
        "max_map_size",
        "ms_per_scan",
    ):
        assert key in d
    out = capsys.readouterr().out
    assert "5 read, 5 processed" in out


def test_stale_and_duplicate_stamps_counted(tmp_path):
    frames = synth.scans(POSES[:6], WORLD)
    frames[3] = frames[3].__class__(**{**frames[3].__dict__, "stamp": frames[1].stamp})  # back in time
    frames[4] = frames[4].__class__(**{**frames[4].__dict__, "stamp": frames[2].stamp})
    path = synth.write_ros2_bag(tmp_path / "in", frames)
    s = replay(path, direct_sa(), pose="none")
    check_counts(s)
    assert s.scans_skipped == {"stale_stamp": 1, "duplicate_stamp": 1}  # 100.1 < 100.2, then 100.2 again
