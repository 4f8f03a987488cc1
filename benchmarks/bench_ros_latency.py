"""Latency of the ROS 2 node: a scan's publication to the arrival of its MarkerArray, through real
rclpy (this process publishes LaserScan + PoseStamped at 20 Hz and subscribes to the markers; the
node runs as its own process, ``python -m ellipsemap.runtime.ros``), beside the in-process
``SituationAwareness`` step (``process`` + ``map``) on the same scans, measured in the same run.

    python benchmarks/bench_ros_latency.py --model exports/vgg.int8.onnx --model exports/vgg.onnx
    python benchmarks/bench_ros_latency.py --model exports/vgg.onnx --objects 1 10 --scans 400

Scenes: ``ellipsemap bench``'s (``sim.throughput.scene``), 1 and 10 objects in view of a hovering
LIDAR. Needs the ``ros2`` extra. Prints p50 / p99 in ms and their ratio to the in-process step.
"""

from __future__ import annotations

import argparse
import array
import math
import os
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

from ellipsemap.host import describe


def percentiles(ms) -> tuple[float, float]:
    ms = np.asarray(ms, np.float64)
    return float(np.percentile(ms, 50)), float(np.percentile(ms, 99))


def in_process(model, rec, warmup: int, threads) -> list[float]:
    """ms per ``process`` + ``map`` of each scan after the first ``warmup``."""
    from ellipsemap.runtime import SituationAwareness

    sa = SituationAwareness.from_model(model, **({} if threads is None else {"threads": threads}))
    out = []
    for k, (stamp, ranges, pose) in enumerate(zip(rec.stamps, rec.ranges, rec.robot_pose)):
        t0 = time.perf_counter()
        sa.process(100.0 + float(stamp), ranges, pose)
        sa.map(100.0 + float(stamp))
        if k >= warmup:
            out.append(1e3 * (time.perf_counter() - t0))
    return out


def through_ros(model, rec, warmup: int, threads, domain: int, rate: float) -> tuple[list[float], str]:
    """ms from each scan's publication to its markers' arrival, after the first ``warmup``;
    and the node's summary line."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan
    from visualization_msgs.msg import MarkerArray

    from ellipsemap.runtime.poses import rpy_to_quat

    g = rec.geometry
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    params = {
        "model": model,
        "scan_topic": "/bench/scan",
        "pose_topic": "/bench/pose",
        "pose_type": "pose",
        "markers_topic": "/bench/markers",
        "json_topic": "/bench/map_json",
    }
    if threads is not None:
        params["detector.threads"] = threads
    cmd = [sys.executable, "-m", "ellipsemap.runtime.ros", "--ros-args"]
    for k, v in params.items():
        cmd += ["-p", f"{k}:={v}"]
    log = tempfile.TemporaryFile(mode="w+")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("bench_feeder", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    sent: dict[tuple[int, int], float] = {}
    latency: dict[tuple[int, int], float] = {}

    def on_markers(msg):
        now = time.perf_counter()
        s = msg.markers[0].header.stamp
        if (s.sec, s.nanosec) in sent:
            latency[(s.sec, s.nanosec)] = 1e3 * (now - sent[(s.sec, s.nanosec)])

    reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(MarkerArray, "/bench/markers", on_markers, reliable)
    scan_pub = node.create_publisher(LaserScan, "/bench/scan", qos_profile_sensor_data)
    pose_pub = node.create_publisher(PoseStamped, "/bench/pose", 10)

    def spin_until(deadline):
        while time.perf_counter() < deadline:
            ex.spin_once(timeout_sec=max(0.0, min(0.005, deadline - time.perf_counter())))

    try:
        end = time.perf_counter() + 120
        while not (scan_pub.get_subscription_count() and node.count_publishers("/bench/markers")):
            if proc.poll() is not None or time.perf_counter() > end:
                log.seek(0)
                raise SystemExit(f"the node did not come up:\n{log.read()}")
            spin_until(time.perf_counter() + 0.05)
        spin_until(time.perf_counter() + 1.0)
        keys = []
        tick = time.perf_counter()
        for stamp, ranges, pose in zip(rec.stamps, rec.ranges, rec.robot_pose):
            t = 100.0 + float(stamp)
            sec = int(math.floor(t))
            nsec = min(int(round((t - sec) * 1e9)), 999_999_999)
            p = PoseStamped()
            p.header.stamp.sec, p.header.stamp.nanosec, p.header.frame_id = sec, nsec, "map"
            p.pose.position.x, p.pose.position.y, p.pose.position.z = (float(v) for v in pose[:3])
            q = rpy_to_quat(*(float(v) for v in pose[3:]))
            p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w = (
                float(v) for v in q
            )
            pose_pub.publish(p)
            m = LaserScan()
            m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = sec, nsec, "laser"
            m.angle_min, m.angle_max, m.angle_increment = g.angle_min, g.angle_max, g.angle_increment
            m.range_min, m.range_max = g.range_min, g.range_max
            r32 = np.where(np.isnan(ranges), np.inf, ranges).astype(np.float32)  # a driver's "no return"
            m.ranges = array.array("f", r32.tobytes())
            sent[(sec, nsec)] = time.perf_counter()
            scan_pub.publish(m)
            keys.append((sec, nsec))
            tick += 1.0 / rate
            spin_until(tick)
        spin_until(time.perf_counter() + 2.0)
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    log.seek(0)
    summary = next((line for line in log.read().splitlines() if "scans received" in line), "no summary")
    timed = [latency[k] for k in keys[warmup:] if k in latency]
    return timed, summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", action="append", required=True, help="an exported ONNX model (repeatable)")
    ap.add_argument("--objects", type=int, nargs="+", default=[1, 10])
    ap.add_argument("--scans", type=int, default=400, help="timed scans per scene (after the warm-up)")
    ap.add_argument("--warmup", type=int, default=40)
    ap.add_argument("--threads", type=int, help="detector threads (default: conf/runtime/detector.yaml)")
    ap.add_argument("--rate", type=float, default=20.0, help="scans per second sent to the node")
    ap.add_argument("--domain", type=int, default=1 + os.getpid() % 100, help="ROS_DOMAIN_ID")
    args = ap.parse_args(argv)
    from ellipsemap.sim.throughput import simulate

    threads = "from conf/runtime" if args.threads is None else args.threads
    print(f"CPU: {describe()}; detector threads {threads}; {args.rate:g} Hz; {args.scans} scans")
    print(
        f"{'model':24s} {'objects':>7s} {'in-process p50/p99 ms':>22s} {'ROS p50/p99 ms':>16s} "
        f"{'ratio p50/p99':>14s} {'maps':>8s}"
    )
    for model in args.model:
        for n in args.objects:
            rec = simulate(n, args.scans + args.warmup)
            base = percentiles(in_process(model, rec, args.warmup, args.threads))
            ros, summary = through_ros(model, rec, args.warmup, args.threads, args.domain, args.rate)
            if len(ros) < 0.9 * args.scans:
                print(f"warning: {len(ros)} of {args.scans} markers came back; node: {summary}")
            p = percentiles(ros)
            print(
                f"{os.path.basename(model):24s} {n:7d} {base[0]:10.2f} / {base[1]:8.2f} "
                f"{p[0]:7.2f} / {p[1]:6.2f} {p[0] / base[0]:6.1f} / {p[1] / base[1]:5.1f} "
                f"{len(ros):4d}/{args.scans}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
