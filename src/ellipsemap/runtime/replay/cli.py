"""``ellipsemap replay FILE ...``: a recording through the runtime (``replay_main(argv)``)."""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path

import yaml
from rich.console import Console
from rich.markup import escape

from ellipsemap.runtime.replay.loop import open_recording, print_summary, replay
from ellipsemap.runtime.replay.types import ReplayError
from ellipsemap.runtime.situation_awareness import SituationAwareness

DEFAULT_MODEL = "exports/vgg.onnx"


def build_parser(prog: str = "ellipsemap replay") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog,
        description="Replay a LIDAR recording (ROS 1 bag, ROS 2 bag directory, CARMEN .log/.log.gz) "
        "through the runtime: the map over time, and a summary of what could not be used.",
    )
    p.add_argument("file", help="the recording")
    det = p.add_mutually_exclusive_group()
    det.add_argument("--model", help=f"exported ONNX detector (default: {DEFAULT_MODEL} if it exists)")
    det.add_argument(
        "--classical",
        metavar="NAME",
        help="a classical fit instead of the CNN: sensor_aware (the default stand-in), direct, "
        "least_squares, ransac, ...",
    )
    p.add_argument(
        "--native-geometry",
        action="store_true",
        help="with --classical: fit on the recording's own beams instead of resampling them onto "
        "the model's (UTM-30LX) layout as the CNN needs",
    )
    p.add_argument("--topic", help="LaserScan topic (default: the first / only one in the bag)")
    pose = p.add_mutually_exclusive_group()
    pose.add_argument(
        "--pose-topic", metavar="T", help="PoseStamped / PoseWithCovarianceStamped / Odometry topic"
    )
    pose.add_argument(
        "--pose",
        choices=["auto", "none", "log", "odom", "tf"],
        default=None,
        help="pose source: auto (default: found from the file), none (static scanner), "
        "log / odom (CARMEN corrected pose / raw odometry), tf",
    )
    p.add_argument("--base-frame", help="tf: the frame whose pose is the robot's (default: the scan's frame)")
    p.add_argument("--world-frame", help="tf: the fixed frame (default: the root of the tf tree)")
    p.add_argument(
        "--period",
        type=float,
        default=1.0,
        help="CARMEN: seconds between scans where the log has no timestamps (default 1.0)",
    )
    p.add_argument("--out-jsonl", metavar="P", help="write the map after each scan as JSON lines")
    p.add_argument("--out-bag", metavar="P", help="write a ROS 2 bag of MarkerArrays (+ scans, tf)")
    p.add_argument("--bag-storage", choices=["mcap", "sqlite3"], default="mcap")
    p.add_argument("--max-scans", type=int, metavar="N", help="stop after N scans")
    p.add_argument("--config-dir", help="runtime config directory (default: conf/runtime)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a runtime setting, e.g. --set confirm_hits=4 --set range_max=8 (repeatable)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON (no table)")
    p.add_argument("-v", "--verbose", action="store_true", help="log every skipped scan warning")
    return p


def _overrides(items) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set {item!r}: expected KEY=VALUE")
        out[key.strip()] = yaml.safe_load(value)
    return out


def _build_sa(args, rec, console):
    overrides = _overrides(args.set)
    if args.model:
        if not Path(args.model).exists():
            raise FileNotFoundError(f"no model at {args.model}")
        return SituationAwareness.from_model(
            args.model, config_dir=args.config_dir, **overrides
        ), f"model {args.model}"
    name = args.classical
    if not name:
        if Path(DEFAULT_MODEL).exists():
            return (
                SituationAwareness.from_model(DEFAULT_MODEL, config_dir=args.config_dir, **overrides),
                f"model {DEFAULT_MODEL}",
            )
        name = "sensor_aware"
        console.print(
            f"[yellow]notice:[/] no model at {DEFAULT_MODEL}: the classical '{name}' fit stands in "
            "for the CNN (train and export one, or pass --model / --classical)",
            highlight=False,
            soft_wrap=True,
        )
    geometry = rec.first_geometry() if args.native_geometry else None
    sa = SituationAwareness.with_classical(name, geometry=geometry, config_dir=args.config_dir, **overrides)
    return sa, f"classical {name}" + (" (native geometry)" if geometry else "")


def replay_main(argv=None) -> int:
    """Run ``ellipsemap replay``; 0 on success, 2 for a recording or an option that cannot be used, or
    a recording none of whose scans could be used (the summary says why)."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else list(argv))
    console, err = Console(), Console(stderr=True)
    # quiet unless -v: what the runtime skips (even an internal error on one scan) is counted in the summary
    logging.basicConfig(
        level=logging.WARNING if args.verbose else logging.CRITICAL, format="%(levelname)s %(message)s"
    )

    def fail(message: str) -> int:
        err.print(f"[red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
        return 2

    if args.max_scans is not None and args.max_scans <= 0:
        return fail(f"--max-scans {args.max_scans}: must be > 0")
    # argparse's float takes inf and nan (and 1e999 as inf): neither is a time between scans
    if not (math.isfinite(args.period) and args.period > 0):
        return fail(f"--period {args.period}: must be a finite number of seconds > 0")
    try:
        pose = "topic" if args.pose_topic else args.pose
        rec = open_recording(
            args.file,
            topic=args.topic,
            pose=pose,
            pose_topic=args.pose_topic,
            base_frame=args.base_frame,
            world_frame=args.world_frame,
            period=args.period,
        )
    except ReplayError as e:
        return fail(str(e))
    try:
        for notice in rec.notices:
            err.print(f"[yellow]notice:[/] {escape(notice)}", highlight=False, soft_wrap=True)
        try:
            sa, detector = _build_sa(args, rec, err)
        except ReplayError as e:
            return fail(str(e))
        except Exception as e:  # a bad --set, an unknown detector, a model ONNX Runtime cannot load
            return fail(f"{args.file}: cannot build the runtime ({type(e).__name__}: {e})")
        rec.notices.clear()
        try:
            summary = replay(
                rec,
                sa,
                out_jsonl=args.out_jsonl,
                out_bag=args.out_bag,
                bag_storage=args.bag_storage,
                max_scans=args.max_scans,
            )
        except ReplayError as e:
            return fail(str(e))
        except OSError as e:
            return fail(f"cannot write the output: {e}")
        except KeyboardInterrupt:
            return fail(f"{args.file}: interrupted (no output written)")
    finally:
        rec.close()
    summary.notices.insert(0, f"detector: {detector}")
    if args.json:
        print(json.dumps(summary.as_dict(), indent=2, default=str))
    else:
        print_summary(summary, console)
    if summary.scans_processed == 0:
        skipped = (
            ", ".join(f"{k} {v}" for k, v in sorted(summary.scans_skipped.items()))
            or "the recording has no scan"
        )
        first = "; ".join(f"first {k}: {v}" for k, v in summary.skip_examples.items())
        return fail(
            f"{args.file}: no scan of the {summary.scans_read} read could be used ({skipped})"
            + (f"; {first}" if first else "")
            + ": nothing was mapped (run with -v for each reason)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(replay_main())
