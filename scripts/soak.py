#!/usr/bin/env python
"""Soak test of the runtime: a simulated hour at 20 Hz (72,000 scans) through SituationAwareness.

The multi-object scene (conf/sim/scenario/multi.yaml: six static, spinning, orbiting and
walking ellipses that occlude each other) runs on in continuous time: its motions are periodic
(a 60 s cycle), so the scene loops without a jump. Scans are simulated in batches, fed to the
runtime as fast as it takes them (faster than real time), and every ``--sample-every`` scans
the process's resident memory (RSS), the map size and the id changes are recorded.

Id stability: per true object in view (>= 5 returns), the confirmed element nearest to it
within ``--gate`` m is its element; an id change is that element's id differing from the one
matched last time. A change is a *switch* when the old element is still in the map (the object
was handed to another element) and a *re-acquisition* when the old one was deleted meanwhile
(typically after an occlusion longer than the mapping's coasting bound).

Writes ``reports/soak.json`` and ``reports/figures/soak.png`` (memory, map size and id changes
over time). Exit 1 when memory grows by more than ``--max-growth-mb`` after the warm-up, or the
map grows beyond ``--max-map`` elements.

    python scripts/soak.py                       # an hour; exports/vgg.onnx, else the sensor_aware fit
    python scripts/soak.py --minutes 2           # a quick check
    python scripts/soak.py --untrained           # the ONNX path with an untrained VGG (memory only)
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

DEFAULT_MODEL = "exports/vgg.onnx"


def rss_mb() -> float:
    """Resident memory of this process (MB), from /proc (Linux), else psutil, else the peak."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    try:
        import psutil

        return psutil.Process().memory_info().rss / 2**20
    except ImportError:
        import resource

        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak / (2**20 if sys.platform == "darwin" else 1024.0)


def parse(argv=None):
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--minutes", type=float, default=60.0, help="simulated minutes (default 60)")
    p.add_argument("--rate", type=float, default=20.0, help="scans per simulated second (default 20)")
    p.add_argument("--scenario", default="multi", help="a scenario name or YAML file (default multi)")
    det = p.add_mutually_exclusive_group()
    det.add_argument("--model", help=f"exported ONNX model (default {DEFAULT_MODEL} if it exists)")
    det.add_argument(
        "--classical",
        metavar="NAME",
        help="a classical fit instead (default when there is no model: "
        "sensor_aware, the runtime's own stand-in)",
    )
    det.add_argument(
        "--untrained",
        action="store_true",
        help="an untrained VGG exported to a temporary folder (needs torch): exercises the ONNX "
        "path for memory; its detections are noise, so ids mean nothing",
    )
    p.add_argument(
        "--threads", type=int, default=None, help="ONNX Runtime threads (default: the runtime config)"
    )
    p.add_argument("--config-dir", help="runtime config directory (default conf/runtime)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sample-every", type=int, default=200, help="scans between samples (default 200 = 10 s)")
    p.add_argument("--print-every", type=float, default=5.0, help="simulated minutes between progress lines")
    p.add_argument("--gate", type=float, default=1.0, help="m: a truth object's element is within this")
    p.add_argument(
        "--warmup",
        type=float,
        default=2.0,
        help="simulated minutes before the memory baseline (default 2; at most a tenth of the run)",
    )
    p.add_argument("--max-growth-mb", type=float, default=25.0, help="RSS growth allowed after the warm-up")
    p.add_argument(
        "--max-map", type=int, default=None, help="elements allowed (default 4 x the scene's objects)"
    )
    p.add_argument("--out", default="reports/soak.json")
    p.add_argument("--figure", default="reports/figures/soak.png")
    return p.parse_args(argv)


def build_runtime(args, tmp: str):
    from ellipsemap.runtime import SituationAwareness

    overrides = {"threads": args.threads} if args.threads is not None else {}
    if args.untrained:  # exported in a child process: torch stays out of the memory measured here
        subprocess.run(
            [
                sys.executable,
                "-c",
                "import sys; from ellipsemap.sim.throughput import untrained_model; "
                "untrained_model(sys.argv[1])",
                tmp,
            ],
            check=True,
        )
        path = Path(tmp) / "vgg.onnx"
        return SituationAwareness.from_model(
            path, config_dir=args.config_dir, **overrides
        ), "untrained vgg (onnx)"
    model = args.model or (DEFAULT_MODEL if not args.classical and Path(DEFAULT_MODEL).exists() else None)
    if model:
        return SituationAwareness.from_model(model, config_dir=args.config_dir, **overrides), f"model {model}"
    name = args.classical or "sensor_aware"
    if not args.classical:
        print(
            f"notice: no model at {DEFAULT_MODEL}: the classical {name!r} fit stands in for the CNN",
            flush=True,
        )
    return SituationAwareness.with_classical(name, config_dir=args.config_dir), f"classical {name}"


class IdTracker:
    """Per true object: the id of the confirmed element matched to it, and how often it changed."""

    def __init__(self, ids, gate: float):
        self.gate = gate
        self.last = {int(i): None for i in ids}
        self.changes = {int(i): 0 for i in ids}
        self.switches = {int(i): 0 for i in ids}
        self.ids = {int(i): set() for i in ids}
        self.visible = {int(i): 0 for i in ids}
        self.matched = {int(i): 0 for i in ids}

    def update(self, frame, elements) -> None:
        conf = [e for e in elements if e.confirmed]
        present = {e.id for e in elements}
        xy = np.array([e.t for e in conf]).reshape(-1, 2)
        hits = frame.n_hits
        for k, oid in enumerate(frame.ids):
            oid = int(oid)
            if hits[k] < 5:
                continue
            self.visible[oid] += 1
            if not len(conf):
                continue
            d = np.hypot(*(xy - frame.truth[k, 0:2]).T)
            j = int(d.argmin())
            if d[j] > self.gate:
                continue
            eid = conf[j].id
            self.matched[oid] += 1
            if self.last[oid] is not None and eid != self.last[oid]:
                self.changes[oid] += 1
                self.switches[oid] += self.last[oid] in present
            self.last[oid] = eid
            self.ids[oid].add(eid)

    @property
    def total_changes(self) -> int:
        return sum(self.changes.values())

    @property
    def total_switches(self) -> int:
        return sum(self.switches.values())

    def summary(self, names) -> dict:
        return {
            str(oid): {
                "name": names.get(oid, ""),
                "id_changes": self.changes[oid],
                "switches": self.switches[oid],
                "reacquisitions": self.changes[oid] - self.switches[oid],
                "distinct_ids": len(self.ids[oid]),
                "frames_visible": self.visible[oid],
                "frames_matched": self.matched[oid],
                "coverage": self.matched[oid] / self.visible[oid] if self.visible[oid] else None,
            }
            for oid in self.changes
        }


def figure(path: Path, samples: list, result: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([s["sim_min"] for s in samples])
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    ax[0].plot(t, [s["rss_mb"] for s in samples], color="tab:blue")
    ax[0].axvline(result["memory"]["warmup_min"], color="grey", ls=":", lw=1)
    ax[0].set_ylabel("RSS (MB)")
    ax[0].set_title(
        f"soak: {result['scans']:,} scans ({result['sim_minutes']:g} simulated min) of "
        f"{result['scenario']}, {result['detector']}\n"
        f"RSS {result['memory']['growth_mb']:+.1f} MB after warm-up "
        f"({result['memory']['slope_mb_per_hour']:+.1f} MB/h); {result['machine']}",
        fontsize=9,
    )
    ax[1].plot(t, [s["map_max"] for s in samples], label="elements (max over the window)", color="tab:orange")
    ax[1].plot(
        t, [s["map_mean"] for s in samples], label="elements (mean)", color="tab:orange", ls="--", lw=0.8
    )
    ax[1].plot(t, [s["confirmed_mean"] for s in samples], label="confirmed (mean)", color="tab:green")
    ax[1].axhline(result["objects"], color="grey", ls=":", lw=1, label="objects in the scene")
    ax[1].set_ylabel("map size")
    ax[1].legend(loc="upper right", fontsize=8)
    ax[2].plot(t, [s["id_changes"] for s in samples], color="tab:red", label="id changes (all objects)")
    ax[2].plot(t, [s["id_switches"] for s in samples], color="tab:purple", label="of which switches")
    ax2 = ax[2].twinx()
    ax2.plot(t, [s["ms_per_scan"] for s in samples], color="tab:grey", lw=0.8, label="ms/scan")
    ax2.set_ylabel("ms per scan", color="tab:grey")
    ax[2].set_ylabel("id changes (cumulative)")
    ax[2].set_xlabel("simulated time (min)")
    ax[2].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def main(argv=None) -> int:
    args = parse(argv)
    from ellipsemap.data.store import atomic_write_json
    from ellipsemap.sim import Simulation, load_scenario

    if args.minutes <= 0 or args.rate <= 0 or args.sample_every <= 0:
        print("error: --minutes, --rate and --sample-every must be > 0", file=sys.stderr)
        return 2
    scenario = load_scenario(args.scenario)
    duration = 60.0 * args.minutes
    n_total = int(round(duration * args.rate))
    if n_total < 1:
        print("error: --minutes x --rate gives no scan", file=sys.stderr)
        return 2
    warmup_min = min(args.warmup, args.minutes / 10)
    max_map = args.max_map or 4 * len(scenario.world.objects)
    names = {o.id: o.name for o in scenario.world.objects}
    with tempfile.TemporaryDirectory(prefix="ellipsemap-soak-") as tmp:
        sa, detector = build_runtime(args, tmp)
        tracker = IdTracker(scenario.world.ids, args.gate)
        sim = Simulation(scenario, seed=args.seed)
        print(
            f"soak: {n_total:,} scans ({args.minutes:g} simulated min at {args.rate:g} Hz) of "
            f"{scenario.name} "
            f"({len(names)} objects), {detector}, sample every {args.sample_every} scans",
            flush=True,
        )
        samples, window, sizes, spent, spent_cpu = [], [], [], 0.0, 0.0
        max_size = 0
        rss0 = rss_mb()
        start, start_cpu = time.perf_counter(), time.process_time()
        next_print = args.print_every
        clock, cpu = time.perf_counter, time.process_time
        for k, frame in enumerate(sim.frames(duration, args.rate), start=1):
            t0, c0 = clock(), cpu()
            sa.process(frame.stamp, frame.ranges, frame.robot_pose)
            elements = sa.map(frame.stamp)
            dt = clock() - t0
            spent += dt
            spent_cpu += cpu() - c0
            window.append(dt)
            tracker.update(frame, elements)
            max_size = max(max_size, len(elements))
            sizes.append((len(elements), sum(e.confirmed for e in elements)))
            if k % args.sample_every == 0 or k == n_total:
                wall = clock() - start
                s = {
                    "scan": k,
                    "sim_min": k / args.rate / 60.0,
                    "wall_s": wall,
                    "rss_mb": rss_mb(),
                    "map_size": len(elements),
                    "confirmed": sum(e.confirmed for e in elements),
                    "map_max": max(n for n, _ in sizes),
                    "map_mean": float(np.mean([n for n, _ in sizes])),
                    "confirmed_mean": float(np.mean([c for _, c in sizes])),
                    "id_changes": tracker.total_changes,
                    "id_switches": tracker.total_switches,
                    "ms_per_scan": 1e3 * float(np.mean(window)),
                    "ms_p50": 1e3 * float(np.median(window)),
                    "ms_p95": 1e3 * float(np.percentile(window, 95)),
                    "cpu_s": cpu() - start_cpu,
                }
                samples.append(s)
                window, sizes = [], []
                if s["sim_min"] >= next_print - 1e-9 or k == n_total:
                    next_print += args.print_every
                    print(
                        f"  sim {s['sim_min']:6.1f} min | {k:>7,} scans | {k / wall:6.0f} scans/s "
                        f"({k / args.rate / wall:5.1f}x real time) | rss {s['rss_mb']:7.1f} MB | "
                        f"map {s['map_size']:2d} "
                        f"({s['confirmed']} confirmed, max {max_size}) | id changes {s['id_changes']} "
                        f"({s['id_switches']} switches)",
                        flush=True,
                    )
        wall, cpu_total = time.perf_counter() - start, time.process_time() - start_cpu

    stats = sa.stats()
    after = [s for s in samples if s["sim_min"] >= warmup_min] or samples
    base = after[0]["rss_mb"]
    rss = np.array([s["rss_mb"] for s in after])
    tmin = np.array([s["sim_min"] for s in after])
    slope = float(np.polyfit(tmin / 60.0, rss, 1)[0]) if len(after) >= 3 and np.ptp(tmin) > 0 else 0.0
    # the sawtooth of the simulator's batches rides on top: compare the peaks of the first and
    # the last tenth of the run after the warm-up
    tenth = max(1, len(rss) // 10)
    growth = float(rss[-tenth:].max() - rss[:tenth].max())
    per_object = tracker.summary(names)
    result = {
        "scenario": scenario.name,
        "objects": len(names),
        "detector": detector,
        "sim_minutes": args.minutes,
        "rate_hz": args.rate,
        "scans": samples[-1]["scan"],
        "wall_s": wall,
        "scans_per_s": samples[-1]["scan"] / wall,
        "real_time_factor": duration / wall,
        "ms_per_scan": 1e3 * spent / max(1, samples[-1]["scan"]),
        "ms_per_scan_median": float(np.median([s["ms_p50"] for s in samples])),
        # CPU time: what the run cost even if the process was descheduled or stopped meanwhile
        "cpu_s": cpu_total,
        "scans_per_cpu_s": samples[-1]["scan"] / cpu_total,
        "runtime_cpu_ms_per_scan": 1e3 * spent_cpu / max(1, samples[-1]["scan"]),
        "machine": f"{os.cpu_count()} CPUs, {sys.platform}",
        "memory": {
            "rss_start_mb": rss0,
            "warmup_min": warmup_min,
            "rss_after_warmup_mb": base,
            "rss_end_mb": float(rss[-1]),
            "rss_max_mb": float(max(s["rss_mb"] for s in samples)),
            "growth_mb": growth,
            "slope_mb_per_hour": slope,
            "max_growth_mb": args.max_growth_mb,
        },
        "map": {
            "max": max_size,
            "mean": float(np.mean([s["map_mean"] for s in samples])),
            "end": samples[-1]["map_size"],
            "max_allowed": max_map,
            "initiated": stats.get("map_initiated", 0),
            "deleted": stats.get("map_deleted", 0),
            "merged": stats.get("map_merged", 0),
        },
        "ids": {
            "changes_total": tracker.total_changes,
            "switches_total": tracker.total_switches,
            "changes_per_object_per_hour": tracker.total_changes / len(names) / (args.minutes / 60.0),
            "per_object": per_object,
        },
        "stats": stats,
        "samples": samples,
    }
    problems = []
    if growth > args.max_growth_mb:
        problems.append(f"RSS grew {growth:.1f} MB after the warm-up (> {args.max_growth_mb:g})")
    if max_size > max_map:
        problems.append(f"the map reached {max_size} elements (> {max_map})")
    result["passed"], result["problems"] = not problems, problems
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out, result)
    figure(Path(args.figure), samples, result)
    m = result["memory"]
    print(
        f"soak: {result['scans']:,} scans in {wall:.0f} s ({result['scans_per_s']:.0f} scans/s, "
        f"{result['real_time_factor']:.1f}x real time, {result['ms_per_scan']:.2f} ms/scan in the runtime, "
        f"median {result['ms_per_scan_median']:.2f})"
    )
    print(
        f"  cpu: {cpu_total:.0f} s ({result['scans_per_cpu_s']:.0f} scans per CPU second, "
        f"{result['runtime_cpu_ms_per_scan']:.2f} CPU ms/scan in the runtime)"
    )
    if wall > 1.5 * cpu_total:
        print(
            f"  notice: wall time {wall:.0f} s is {wall / cpu_total:.1f}x the CPU time: the process waited "
            "(a busy machine, or stopped); the wall-clock rates understate the runtime"
        )
    print(
        f"  memory: {m['rss_start_mb']:.1f} MB at the start, {m['rss_after_warmup_mb']:.1f} after "
        f"{warmup_min:g} min, {m['rss_end_mb']:.1f} at the end (max {m['rss_max_mb']:.1f}): "
        f"{growth:+.1f} MB, {slope:+.2f} MB/h"
    )
    print(
        f"  map: max {max_size}, mean {result['map']['mean']:.2f}, end {result['map']['end']} "
        f"({result['map']['initiated']} initiated, {result['map']['deleted']} deleted, "
        f"{result['map']['merged']} merged)"
    )
    print(
        f"  ids: {tracker.total_changes} changes ({tracker.total_switches} switches, "
        f"{tracker.total_changes - tracker.total_switches} re-acquisitions), "
        f"{result['ids']['changes_per_object_per_hour']:.1f} per object per hour"
    )
    print(
        "  per object: "
        + ", ".join(
            f"{v['name'] or k} {v['id_changes']} ({v['switches']} sw) / {v['distinct_ids']} ids "
            f"({v['coverage']:.0%} matched)"
            if v["coverage"] is not None
            else f"{k} never seen"
            for k, v in per_object.items()
        )
    )
    skipped = {k: v for k, v in stats.items() if k.startswith("skipped_")}
    print(f"  skipped: {skipped or 'none'}; wrote {out} and {args.figure}")
    print("soak: " + ("passed" if not problems else "FAILED: " + "; ".join(problems)))
    return 0 if not problems else 1


if __name__ == "__main__":
    sys.exit(main())
