"""``ellipsemap bench``: the end-to-end runtime on simulated scans, beside its parts.

Per scene (1 and 10 objects in view of a hovering LIDAR by default) the same scans go through

- ``end to end``: ``SituationAwareness.process`` then ``.map(stamp)``, as the ROS node does;
- ``front end``: the range limiter, horizontal projection and segmentation alone;
- ``detector``: ``Detector.detect`` on the segments the front end cut from each scan (a
  one-pass model: ``OnePassDetector.detect_scan`` on the level scan, grouping included);
- ``onnxruntime``: a plain ``InferenceSession.run`` on the same input (the baseline).

Each row gives scans/s, the mean and p95 time per scan and its ratio to the baseline. The
scans are simulated before any timing; every stage times the same scans in the same order, and
the scenes take turns a block of scans at a time (:func:`bench_interleaved`), so a burst of
other work on a shared machine slows each scene alike.
A timing needs no trained net: without ``--model`` and without ``exports/vgg.onnx`` an
untrained VGG is exported to a temporary folder (needs torch, the ``train`` extra).

    ellipsemap bench                               # exports/vgg.onnx, 1 and 10 objects
    ellipsemap bench --threads 1 --scans 1000 --json metrics/bench.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from ellipsemap.data.store import atomic_write_json
from ellipsemap.sensor import LidarGeometry
from ellipsemap.sim import Simulation, load_scenario

DEFAULT_MODEL = "exports/vgg.onnx"
TARGET_SCANS_PER_S = 200.0  # with 10 objects in view: 10x the UTM-30LX's 20 Hz, headroom for the laptop


# --- scenes ----------------------------------------------------------------------------------


def scene(n_objects: int, *, noise_sd: float = 0.01) -> dict:
    """A scenario mapping: ``n_objects`` ellipses spread over the field of view of a hovering,
    slightly wobbling LIDAR at the origin; every third one static, the others on slow circles
    or shuttling, none hiding another (bearings >= 20 deg apart for 10 objects)."""
    objects = []
    span_deg = 220.0
    for k in range(n_objects):
        bearing = math.radians(0.0 if n_objects == 1 else -span_deg / 2 + k * span_deg / (n_objects - 1))
        rng = 3.0 + 1.5 * (k % 3)
        x, y = rng * math.cos(bearing), rng * math.sin(bearing)
        rx = 0.2 + 0.05 * (k % 4)
        ry = rx * (0.5 + 0.15 * (k % 3))
        obj = {"id": k, "name": f"object{k}", "rx": rx, "ry": ry, "psi_deg": (37 * k) % 180 - 90}
        if k % 3 == 0:
            obj["trajectory"] = {"type": "static", "position": [x, y]}
        elif k % 3 == 1:
            obj["trajectory"] = {
                "type": "circle",
                "centre": [x, y],
                "radius": 0.4,
                "period": 15.0,
                "phase_deg": 40 * k,
                "orientation": "fixed",
            }
        else:  # shuttles 1.2 m along the line of sight at 0.5 m/s
            obj["trajectory"] = {
                "type": "linear",
                "start": [x, y],
                "velocity": [0.5 * math.cos(bearing), 0.5 * math.sin(bearing)],
                "span": 2.4,
                "orientation": "path",
            }
        objects.append(obj)
    return {
        "name": f"bench{n_objects}",
        "description": f"{n_objects} objects in view (ellipsemap bench)",
        "duration": 60.0,
        "rate_hz": 20.0,
        "noise_sd": noise_sd,
        "robot": {
            "trajectory": {"type": "static", "position": [0.0, 0.0]},
            "yaw_deg": 0.0,
            "z": 1.0,
            "roll": {"amplitude_deg": 2.0, "period": 4.0},
            "pitch": {"amplitude_deg": 2.0, "period": 5.0, "phase_deg": 90},
        },
        "objects": objects,
    }


def simulate(n_objects: int, n_scans: int, seed: int = 0):
    """``Recording`` of ``n_scans`` scans at 20 Hz of :func:`scene` ``(n_objects)``."""
    sc = load_scenario(scene(n_objects))
    return Simulation(sc, seed=seed).run(duration=n_scans / sc.rate_hz)


# --- the model ---------------------------------------------------------------------------------


def untrained_model(directory, name: str = "vgg") -> Path:
    """Export an untrained (Kaiming-initialised) net to ``directory/<name>.onnx`` with its card."""
    try:
        from ellipsemap.learn.export import export_onnx
        from ellipsemap.learn.models import build_model
    except ImportError as err:
        raise SystemExit(
            f"error: no model given and none at {DEFAULT_MODEL}; exporting an untrained one needs "
            f"torch (the `train` extra): {err}. Pass --model PATH."
        ) from None
    import torch

    torch.manual_seed(0)
    geometry = LidarGeometry()
    net = build_model(name, n_beams=geometry.n_beams, head="log_shape", init="kaiming")
    path = Path(directory) / f"{name}.onnx"
    export_onnx(
        net,
        geometry.range_min,
        geometry.range_max,
        path,
        geometry,
        name=name,
        extra={"untrained": True, "note": "ellipsemap bench: weights at initialisation, for timing only"},
    )
    return path


# --- timing ------------------------------------------------------------------------------------


def _row(name: str, seconds: np.ndarray) -> dict:
    ms = 1e3 * seconds
    return {
        "stage": name,
        "scans": int(len(ms)),
        "scans_per_s": float(len(ms) / seconds.sum()),
        "ms_mean": float(ms.mean()),
        "ms_p50": float(np.percentile(ms, 50)),
        "ms_p95": float(np.percentile(ms, 95)),
        "ms_max": float(ms.max()),
    }


class SceneBench:
    """The four stages of one scene and model, timed a block of scans at a time (:meth:`run`), so
    that several benches can take turns (:func:`bench_interleaved`): a burst of other work on a
    shared machine then slows every model and scene alike, not the one timed at that moment.
    Within a block each stage runs over its scans in turn after one untimed call: ONNX Runtime's
    threads spin a while after a run, so the first call after another model's is slow, and a
    stage timed scan by scan between other models' calls would be timed cold. Building it
    simulates the scans, loads the model and runs the warm-up."""

    STAGES = ("end to end", "front end", "detector", "onnxruntime")

    def __init__(
        self, model: Path, n_objects: int, *, n_scans: int, warmup: int, threads, config_dir=None, seed=0
    ):
        from ellipsemap.runtime import SituationAwareness  # slow to import (onnxruntime, scipy)

        self.n_objects, self.n_scans = int(n_objects), int(n_scans)
        rec = simulate(n_objects, n_scans + warmup, seed)
        frames = [(float(s), r, p) for s, r, p in zip(rec.stamps, rec.ranges, rec.robot_pose)]
        overrides = {"threads": int(threads)} if threads is not None else {}
        # end to end: the warm-up scans are part of the stream (a map needs its first scans)
        self.sa = sa = SituationAwareness.from_model(model, config_dir=config_dir, **overrides)
        for frame in frames[:warmup]:
            self._end_to_end(frame)
        self.timed = timed = frames[warmup:]

        # the front end alone, and what it gives the detector: the segments it cuts, or the whole
        # level scan for a one-pass detector
        self.cut = not sa.whole_scan
        fronts = [self._front(f) for f in timed]
        self.n_segments = np.array([len(f.segments) for f in fronts])
        if self.cut:
            self.inputs = [np.asarray(f.segments, np.float32) for f in fronts]
        else:
            self.inputs = [np.asarray(f.level, np.float32)[None] for f in fronts]
        # the baseline: a plain run of the runtime's own engine (its threads and graph optimisation)
        self.engine = sa.detector.engine
        self.name_in = self.engine.get_inputs()[0].name
        self.threads = int(sa.config["detector"].get("threads") or 0) or None
        for frame, x in zip(timed[:warmup], self.inputs[:warmup]):
            self._front(frame)
            self._detector(x)
            self._onnxruntime(x)
        self.in_view = (rec.n_hits[warmup:] >= 5).sum(axis=1)
        self.seconds = np.full((len(self.STAGES), len(timed)), np.nan)

    def _end_to_end(self, frame):
        self.sa.process(*frame)
        self.sa.map(frame[0])

    def _front(self, frame):
        return self.sa.front_end(
            np.asarray(frame[1], np.float64), np.asarray(frame[2], np.float64), segment=self.cut
        )

    def _detector(self, x):
        if not self.cut:
            return self.sa.detector.detect_scan(x[0])
        return self.sa.detector.detect(x) if len(x) else None

    def _onnxruntime(self, x):
        return self.engine.run(None, {self.name_in: x}) if len(x) else None

    def run(self, lo: int, hi: int) -> None:
        """Time scans ``lo..hi-1``: each stage over them in turn, after an untimed call (the
        stream goes on: end to end is warmed by the detector, on the block's first input that
        runs the net)."""
        clock = time.perf_counter
        frames, inputs = self.timed[lo:hi], self.inputs[lo:hi]
        warm = next((x for x in inputs if len(x)), inputs[0])  # a scan with no segment runs no net
        stages = (
            (self._end_to_end, frames),
            (self._front, frames),
            (self._detector, inputs),
            (self._onnxruntime, inputs),
        )
        for row, (fn, items) in enumerate(stages):
            if row == 0:  # a scan processed twice would be skipped as a repeat
                self._detector(warm)
            elif row == 1:
                fn(items[0])
            else:
                fn(warm)
            out = self.seconds[row]
            for k, item in enumerate(items, start=lo):
                t0 = clock()
                fn(item)
                out[k] = clock() - t0

    def result(self) -> dict:
        """The rows of the scans timed so far, and what the runtime adds around the net."""
        done = ~np.isnan(self.seconds[0])
        if not done.any():
            raise ValueError("no scan timed yet: run() a block first")
        rows = [_row(name, self.seconds[i, done]) for i, name in enumerate(self.STAGES)]
        base = rows[-1]["ms_mean"]
        for r in rows:
            r["x_baseline"] = r["ms_mean"] / base if base > 0 else math.nan
        # what the runtime adds around the net: mapping (EKF, association, life cycle) and glue
        rest = rows[0]["ms_mean"] - rows[1]["ms_mean"] - rows[2]["ms_mean"]
        stats = self.sa.stats()
        return {
            "objects": self.n_objects,
            "objects_in_view_mean": float(self.in_view.mean()),
            "segments_per_scan_mean": float(self.n_segments.mean()),
            "threads": self.threads,
            "map_elements_end": int(stats.get("elements", 0)),
            "scans_processed": int(stats.get("scans_processed", 0)),
            "scans_skipped": int(sum(v for k, v in stats.items() if k.startswith("skipped_"))),
            "rows": rows,
            "ms_mapping_and_glue": float(rest),
            "scans_per_s_without_net": float(1e3 / (rows[0]["ms_mean"] - rows[2]["ms_mean"]))
            if rows[0]["ms_mean"] > rows[2]["ms_mean"]
            else math.inf,
        }


def bench_interleaved(benches: list, block: int, progress=None) -> list[dict]:
    """Every bench through its scans, ``block`` scans each in turn; their results.
    ``progress``: wraps the list of blocks (a progress bar)."""
    if block < 1:
        raise ValueError(f"block={block} must be >= 1 scan")
    if not benches:
        return []
    counts = {b.n_scans for b in benches}
    if len(counts) > 1:
        raise ValueError(f"benches of {sorted(counts)} scans: benches in turn time the same number of scans")
    n = counts.pop()
    blocks = [(lo, min(lo + block, n)) for lo in range(0, n, block)]
    for lo, hi in progress(blocks) if progress else blocks:
        for b in benches:
            b.run(lo, hi)
    return [b.result() for b in benches]


# --- CLI ---------------------------------------------------------------------------------------


def build_parser(prog: str = "ellipsemap bench") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog,
        description=__doc__.split("\n\n")[0].split(": ", 1)[-1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Rows: end to end = SituationAwareness.process + .map; front end = "
        "segmentation alone; detector = Detector.detect on those segments; "
        "onnxruntime = a plain InferenceSession.run on them (the baseline).",
    )
    p.add_argument(
        "--model",
        help=f"exported ONNX detector (default {DEFAULT_MODEL}; if missing, an untrained "
        "VGG exported to a temporary folder)",
    )
    p.add_argument(
        "--objects",
        type=int,
        nargs="+",
        default=[1, 10],
        metavar="N",
        help="objects in view, one scene each (default: 1 10)",
    )
    p.add_argument(
        "--scans", type=int, default=400, help="timed scans per scene (default 400, 20 s at 20 Hz)"
    )
    p.add_argument("--warmup", type=int, default=40, help="untimed scans first (default 40)")
    p.add_argument(
        "--threads",
        type=int,
        default=None,
        help="ONNX Runtime intra-op threads (default: the runtime config's detector.threads)",
    )
    p.add_argument("--config-dir", help="runtime config directory (default conf/runtime)")
    p.add_argument(
        "--block", type=int, default=25, help="scans per scene in turn (default 25; the scenes take turns)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--target",
        type=float,
        default=TARGET_SCANS_PER_S,
        help=f"end-to-end scans/s wanted with the most objects (default {TARGET_SCANS_PER_S:g})",
    )
    p.add_argument("--check", action="store_true", help="exit 1 when the end-to-end rate misses --target")
    p.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    return p


def print_results(results: dict, console=None) -> None:
    console = console or Console()
    for sc in results["scenes"]:
        table = Table(
            title=f"{sc['objects']} object(s): {sc['objects_in_view_mean']:.1f} in view, "
            f"{sc['segments_per_scan_mean']:.1f} segments per scan",
            title_justify="left",
        )
        for col in ("stage", "scans/s", "ms/scan", "p95 ms", "x onnxruntime"):
            table.add_column(col, justify="left" if col == "stage" else "right")
        for r in sc["rows"]:
            table.add_row(
                r["stage"],
                f"{r['scans_per_s']:,.0f}",
                f"{r['ms_mean']:.3f}",
                f"{r['ms_p95']:.3f}",
                f"{r['x_baseline']:.2f}",
            )
        console.print(table)
        console.print(
            f"  the runtime around the net (end to end - front end - detector): "
            f"{sc['ms_mapping_and_glue']:.3f} ms/scan; without the net it would run "
            f"{sc['scans_per_s_without_net']:,.0f} scans/s",
            highlight=False,
        )
    t = results["target"]
    verdict = "[green]meets[/]" if t["met"] else "[red]misses[/]"
    console.print(
        f"end to end with {t['objects']} objects: {t['scans_per_s']:,.0f} scans/s, {verdict} the target "
        f"of {t['wanted']:g} scans/s ({results['model']}, threads {results['threads'] or 'default'}, "
        f"{results['cpus']} CPUs)",
        highlight=False,
    )


def bench_main(argv=None) -> int:
    """Run ``ellipsemap bench``; 0 on success (1 with ``--check`` when the target is missed)."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else list(argv))
    if args.scans <= 0 or args.warmup < 0:
        print("error: --scans must be > 0 and --warmup >= 0", file=sys.stderr)
        return 2
    if args.block < 1:
        print("error: --block must be >= 1", file=sys.stderr)
        return 2
    if args.threads is not None and args.threads < 0:
        print("error: --threads must be >= 0 (0: ONNX Runtime's default)", file=sys.stderr)
        return 2
    if not (math.isfinite(args.target) and args.target > 0):
        print(f"error: --target {args.target}: must be a finite number of scans/s > 0", file=sys.stderr)
        return 2
    if any(n < 1 for n in args.objects):
        print(f"error: --objects {' '.join(map(str, args.objects))}: each must be >= 1", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="ellipsemap-bench-") as tmp:
        if args.model:
            model = Path(args.model)
            if not model.exists():
                print(f"error: no model at {model}", file=sys.stderr)
                return 2
        elif Path(DEFAULT_MODEL).exists():
            model = Path(DEFAULT_MODEL)
        else:
            print(
                f"notice: no model at {DEFAULT_MODEL}: timing an untrained VGG exported to {tmp} "
                "(a timing needs no trained net)",
                file=sys.stderr,
            )
            model = untrained_model(tmp)
        card = (
            json.loads(model.with_suffix(".json").read_text()) if model.with_suffix(".json").exists() else {}
        )
        benches = [
            SceneBench(
                model,
                n,
                n_scans=args.scans,
                warmup=args.warmup,
                threads=args.threads,
                config_dir=args.config_dir,
                seed=args.seed,
            )
            for n in args.objects
        ]
        scenes = bench_interleaved(benches, args.block)
    most = max(scenes, key=lambda s: s["objects"])
    rate = most["rows"][0]["scans_per_s"]
    results = {
        "model": str(args.model or DEFAULT_MODEL) if not card.get("untrained") else "untrained vgg",
        "model_sha256": card.get("sha256"),
        "threads": scenes[0]["threads"],
        "cpus": os.cpu_count(),
        "scans": args.scans,
        "block": args.block,
        "warmup": args.warmup,
        "scenes": scenes,
        "target": {
            "objects": most["objects"],
            "scans_per_s": rate,
            "wanted": args.target,
            "met": bool(rate >= args.target),
        },
    }
    print_results(results)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(Path(args.json), results)
        print(f"wrote {args.json}")
    return 1 if args.check and not results["target"]["met"] else 0


if __name__ == "__main__":
    sys.exit(bench_main())
