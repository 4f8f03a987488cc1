"""Bad recordings: a clear one-line ReplayError naming the file, exit code 2 from the CLI, no
traceback; a bad scan inside a good file is skipped and counted."""

import gzip
import math
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rosbags")

from ellipsemap.runtime import SituationAwareness  # noqa: E402
from ellipsemap.runtime.replay import ReplayError, carmen_geometry, replay, replay_main, synth  # noqa: E402
from ellipsemap.runtime.ros import frame_to_laser_scan_spec  # noqa: E402

WORLD = [[2.5, 0.5, 0.2, 0.3, 0.2]]


def sa():
    return SituationAwareness.with_classical("direct")


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A small good ROS 1 bag, ROS 2 bag and CARMEN log (plain and gzipped)."""
    d = tmp_path_factory.mktemp("good")
    frames = synth.scans([(0.05 * k, 0.0, 0.0) for k in range(10)], WORLD)
    cframes = synth.scans([(0.05 * k, 0.0, 0.0) for k in range(10)], WORLD, geometry=carmen_geometry(180))
    return {
        "bag": synth.write_ros1_bag(d / "good.bag", frames, pose="odometry"),
        "ros2": synth.write_ros2_bag(d / "good_ros2", frames),
        "log": synth.write_carmen_log(d / "good.log", cframes),
        "gz": synth.write_carmen_log(d / "good.log.gz", cframes, gz=True),
    }


def raises(path, match=None, **kw):
    with pytest.raises(ReplayError) as info:
        replay(path, sa(), **kw)
    msg = str(info.value)
    assert msg.startswith(str(path)) and "\n" not in msg
    if match:
        assert match in msg, msg
    return msg


def test_good_files_replay(good):
    for path in good.values():
        s = replay(path, sa())
        assert s.scans_read == 10 and s.consistent()


def test_truncated(good, tmp_path):
    data = good["bag"].read_bytes()
    for frac in (0.1, 0.5, 0.95):
        cut = tmp_path / f"cut{frac}.bag"
        cut.write_bytes(data[: int(len(data) * frac)])
        raises(cut, "cannot read as a ROS 1 bag")
    gz = good["gz"].read_bytes()
    cut = tmp_path / "cut.log.gz"
    cut.write_bytes(gz[: len(gz) // 2])
    raises(cut, "truncated gzip")


def test_truncated_plain_log_loses_its_last_line(good, tmp_path):
    text = good["log"].read_text()
    cut = tmp_path / "cut.log"
    cut.write_text(text[: len(text) - 200])
    s = replay(cut, sa())
    assert s.scans_skipped == {"bad_line": 1} and s.scans_read == 10 and s.consistent()
    assert "truncated?" in s.skip_examples["bad_line"]


def test_empty(tmp_path):
    for name in ("empty.bag", "empty.log", "empty.log.gz", "empty"):
        (tmp_path / name).write_bytes(b"")
        raises(tmp_path / name, "empty file")
    (tmp_path / "comments.log").write_text("# nothing\nPARAM a 1 h 0\nODOM 0 0 0 0 0 0 0 h 0\n")
    raises(tmp_path / "comments.log", "no FLASER")
    (tmp_path / "empty.gz").write_bytes(gzip.compress(b""))
    raises(tmp_path / "empty.gz", "no FLASER")


def test_bag_without_scans(tmp_path):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    path = tmp_path / "odom_only.bag"
    with Writer(path) as w:
        w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=get_typestore(Stores.ROS1_NOETIC))
    raises(path, "no sensor_msgs/msg/LaserScan topic (topics: /odom [nav_msgs/msg/Odometry])")
    empty = tmp_path / "no_topics.bag"
    with Writer(empty):
        pass
    raises(empty, "no sensor_msgs/msg/LaserScan topic (the bag has no topics)")
    frames = synth.scans([(0.0, 0.0, 0.0)], WORLD)
    scanless = synth.write_ros2_bag(tmp_path / "scan_topic_no_messages", frames[:0])
    raises(scanless, "no messages on /scan")


def test_corrupt(good, tmp_path):
    data = bytearray(good["bag"].read_bytes())
    head = tmp_path / "head.bag"
    head.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 8)
    raises(head, "cannot read as a ROS 1 bag")
    notbag = tmp_path / "text.bag"
    notbag.write_text("hello")
    raises(notbag, "not a ROS 1 bag")
    tail = tmp_path / "tail.bag"
    tail.write_bytes(bytes(data[:-300]) + b"\xff" * 300)  # the index at the end: garbage
    raises(tail)
    binary = tmp_path / "binary.log"
    binary.write_bytes(bytes(range(256)) * 20)
    raises(binary, "not a CARMEN log?")
    gz = bytearray(good["gz"].read_bytes())
    gz[30:60] = b"\x00" * 30
    bad_gz = tmp_path / "bad.log.gz"
    bad_gz.write_bytes(bytes(gz))
    raises(bad_gz, "gzip")
    ros2 = tmp_path / "ros2_corrupt"
    ros2.mkdir()
    for f in good["ros2"].iterdir():
        (ros2 / f.name).write_bytes(f.read_bytes() if f.name == "metadata.yaml" else b"garbage" * 50)
    raises(ros2, "cannot read as a ROS 2 bag")
    nometa = tmp_path / "no_metadata"
    nometa.mkdir()
    raises(nometa, "without metadata.yaml")


def test_missing_things(good, tmp_path):
    raises(tmp_path / "nope.bag", "no such file or directory")
    raises(
        good["bag"],
        "no topic '/laser' (topics: /odom [nav_msgs/msg/Odometry], /scan [sensor_msgs/msg/LaserScan])",
        topic="/laser",
    )
    raises(
        good["bag"],
        "topic '/odom' carries nav_msgs/msg/Odometry, not sensor_msgs/msg/LaserScan",
        topic="/odom",
    )
    raises(good["bag"], "no pose topic '/pose'", pose_topic="/pose")
    raises(good["bag"], "pose topic '/scan' carries sensor_msgs/msg/LaserScan", pose_topic="/scan")
    raises(good["bag"], "no tf topic", pose="tf")
    raises(good["bag"], "'log' is for CARMEN logs", pose="log")
    raises(good["log"], "a CARMEN log has no topic '/scan'", topic="/scan")
    raises(good["log"], "a CARMEN log has no tf", pose="tf")


def _inconsistent(frame):
    spec = frame_to_laser_scan_spec(frame)
    spec["angle_max"] += math.radians(10)  # 10 deg past where the beams end
    return spec


def test_inconsistent_laser_scan(tmp_path):
    frames = synth.scans([(0.0, 0.0, 0.0)] * 4, WORLD)
    bad = synth.write_ros1_bag(tmp_path / "bad.bag", frames, scan_spec=_inconsistent)
    msg = raises(bad, "none of the 4 scans is usable (inconsistent_scan:")
    assert "inconsistent LaserScan" in msg and "angle_max" in msg

    calls = {"n": 0}

    def one_bad(frame):
        calls["n"] += 1
        return _inconsistent(frame) if calls["n"] == 3 else frame_to_laser_scan_spec(frame)

    mixed = synth.write_ros2_bag(
        tmp_path / "mixed", synth.scans([(0.0, 0.0, 0.0)] * 6, WORLD), scan_spec=one_bad
    )
    s = replay(mixed, sa())
    assert s.scans_read == 6 and s.scans_processed == 5 and s.scans_skipped == {"inconsistent_scan": 1}
    assert s.consistent()


def test_bad_message_in_the_middle_is_skipped(tmp_path):
    """A scan whose bytes are cut (undecodable) in an otherwise good bag."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    src = synth.write_ros1_bag(tmp_path / "src.bag", synth.scans([(0.0, 0.0, 0.0)] * 5, WORLD))
    from rosbags.highlevel import AnyReader

    out = tmp_path / "cut_message.bag"
    ts = get_typestore(Stores.ROS1_NOETIC)
    with AnyReader([src]) as r, Writer(out) as w:
        conn = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        for k, (_, t, raw) in enumerate(r.messages()):
            w.write(conn, t, raw[:40] if k == 2 else raw)
    s = replay(out, sa())
    assert s.scans_read == 5 and s.scans_skipped == {"undecodable": 1} and s.consistent()


# --- the CLI ------------------------------------------------------------------------------------
def test_cli_errors_exit_2_one_line(good, tmp_path, capsys):
    empty = tmp_path / "empty.bag"
    empty.write_bytes(b"")
    cases = [
        [str(empty)],
        [str(tmp_path / "missing.log")],
        [str(good["bag"]), "--topic", "/nope"],
        [str(good["log"]), "--pose", "tf"],
        [str(good["bag"]), "--max-scans", "0"],
        [str(good["bag"]), "--model", str(tmp_path / "no.onnx")],
        [str(good["bag"]), "--classical", "no_such_fit"],
        [str(good["bag"]), "--set", "no_such_setting=1"],
    ]
    for argv in cases:
        assert (
            replay_main(
                argv + ["--classical", "direct"]
                if "--classical" not in argv and "--model" not in argv
                else argv
            )
            == 2
        ), argv
        err = capsys.readouterr().err
        lines = [x for x in err.splitlines() if x.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), err
        assert "Traceback" not in err


def test_cli_runs_and_writes(good, tmp_path, capsys):
    out = tmp_path / "map.jsonl"
    assert (
        replay_main(
            [
                str(good["bag"]),
                "--classical",
                "direct",
                "--out-jsonl",
                str(out),
                "--out-bag",
                str(tmp_path / "bag"),
                "--max-scans",
                "6",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "6 read, 6 processed" in text and out.exists() and (tmp_path / "bag" / "metadata.yaml").exists()
    assert replay_main([str(good["log"]), "--classical", "direct", "--json", "--set", "confirm_hits=2"]) == 0
    assert '"scans_read": 10' in capsys.readouterr().out


def test_cli_default_model_notice(good, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # no exports/vgg.onnx here
    assert replay_main([str(good["gz"]), "--max-scans", "3"]) == 0
    assert "classical 'sensor_aware' fit stands in" in capsys.readouterr().err


def test_cli_subprocess_no_traceback(tmp_path):
    bad = tmp_path / "corrupt.bag"
    bad.write_bytes(b"#ROSBAG V2.0\n" + b"\x00\xff" * 500)
    proc = subprocess.run(
        [sys.executable, "-m", "ellipsemap.runtime.replay.cli", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=Path(__file__).parent,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and str(bad) in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
