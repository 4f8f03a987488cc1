"""Clutter on the real recordings: what each model maps where nothing is an ellipse.

Every recording of the real-data folder runs through the runtime (default settings, the
recording's own geometry resampled onto the model's beams, its poses where it has them). Per
scan: the detections, the leg-sized ones, those on a straight wall and those with no return near
their outline (``ellipsemap.evaluation.clutter``), and the same for the confirmed map elements
where the map means something (a still scanner, or poses in the recording). Writes
``reports/real_clutter.md`` and a figure per recording (``reports/figures/real/``): one scan's
returns, each model's ellipses and the hand labels where there are some.

    python benchmarks/real_clutter.py --models vgg=exports/vgg.onnx scan=exports/scan.onnx
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import track

from ellipsemap.data.store import atomic_write_bytes
from ellipsemap.evaluation.clutter import ClutterCriteria, on_wall, scan_points, unsupported
from ellipsemap.host import describe
from ellipsemap.runtime import SituationAwareness
from ellipsemap.runtime.replay import open_recording

LABELLED_TOPIC, LABEL_TOPIC = "/training_scan", "/leg_cluster_positions"
MOVING_WITHOUT_POSE = {"ccny_demo.bag"}  # a map in the sensor frame of a moving scanner means nothing
LEG = (0.02, 0.15)  # m: a leg-sized major radius, as the legs stage's criteria
COLOURS = {"vgg": "tab:blue", "vgg.int8": "tab:cyan", "scan": "tab:red", "scan.int8": "tab:orange"}


def recordings(real: Path) -> list[Path]:
    return sorted(p for p in real.rglob("*") if p.suffix in (".bag", ".gz") and p.is_file())


def frames_of(path: Path, max_scans: int):
    topic = LABELLED_TOPIC if path.parent.name == "labelled" else None
    rec = open_recording(path, topic=topic)
    out = []
    for f in rec.frames():
        out.append(f)
        if len(out) >= max_scans:
            break
    return out


def to_sensor(t_world: np.ndarray, pose) -> np.ndarray:
    """World points (n, 2) into the sensor frame of a robot at planar ``pose``."""
    x, y, yaw = (pose[0], pose[1], pose[-1]) if pose is not None else (0.0, 0.0, 0.0)
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(t_world, dtype=np.float64).reshape(-1, 2) - [x, y]
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


def measure(model: str, frames, with_map: bool, criteria: ClutterCriteria) -> dict:
    sa = SituationAwareness.from_model(model)
    found: dict[float, np.ndarray] = {}
    sa.on_detections = lambda stamp, z: found.__setitem__(stamp, np.asarray(z, np.float64))
    n = {k: 0 for k in ("scans", "det", "leg", "wall", "empty", "map", "map_wall", "map_empty")}
    seconds = 0.0
    by_stamp = {}
    for f in frames:
        t0 = time.perf_counter()
        sa.process(f.stamp, f.ranges, f.pose if f.pose is not None else (0.0, 0.0, 0.0), geometry=f.geometry)
        seconds += time.perf_counter() - t0
        by_stamp[f.stamp] = f
        range_max = sa.front_end.cfg.range_max
        if with_map:
            m = sa.map(confirmed_only=True)
            if m:
                z = np.array([[*to_sensor(e.t, f.pose)[0], e.psi, *e.r] for e in m])
                pts = scan_points(f.ranges, f.geometry, range_max)
                n["map"] += len(z)
                n["map_wall"] += int(on_wall(z, pts, criteria).sum())
                n["map_empty"] += int(unsupported(z, pts, criteria).sum())
    for stamp, z in found.items():
        f = by_stamp[stamp]
        pts = scan_points(f.ranges, f.geometry, sa.front_end.cfg.range_max)
        n["scans"] += 1
        n["det"] += len(z)
        n["leg"] += int(((z[:, 3:5].max(axis=1) >= LEG[0]) & (z[:, 3:5].max(axis=1) <= LEG[1])).sum())
        n["wall"] += int(on_wall(z, pts, criteria).sum())
        n["empty"] += int(unsupported(z, pts, criteria).sum())
    per = max(n["scans"], 1)
    return {
        "scans": n["scans"],
        "detections": n["det"] / per,
        "leg_sized": n["leg"] / per,
        "on_wall": n["wall"] / per,
        "unsupported": n["empty"] / per,
        "map": n["map"] / len(frames) if with_map else None,
        "map_on_wall": n["map_wall"] / len(frames) if with_map else None,
        "map_unsupported": n["map_empty"] / len(frames) if with_map else None,
        "scans_per_s": len(frames) / seconds if seconds > 0 else float("nan"),
        "skipped": {k: v for k, v in sa.stats().items() if k.startswith("skipped_")},
        "found": found,
    }


def figure(path: Path, frame, detections: dict, labels, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ellipsemap.evaluation.clutter import outline

    pts = scan_points(frame.ranges, frame.geometry, 10.0)
    fig, ax = plt.subplots(figsize=(8, 8))
    ax.scatter(pts[:, 0], pts[:, 1], s=3, c="0.3", label="returns")
    for name, z in detections.items():
        for k, o in enumerate(outline(z)):
            ax.plot(
                *np.vstack([o, o[:1]]).T,
                c=COLOURS.get(name, "tab:green"),
                lw=1,
                label=name if k == 0 else None,
            )
    if labels is not None and len(labels):
        ax.scatter(labels[:, 0], labels[:, 1], marker="x", s=60, c="k", label="labelled legs")
    ax.plot([0], [0], "k^", ms=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, sensor frame)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{path.name}, one scan: returns and each model's ellipses")
    lim = 6.0
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, lambda fh: fig.savefig(fh, format="png", dpi=110, bbox_inches="tight"))
    plt.close(fig)


def labels_for(path: Path, frame):
    if path.parent.name != "labelled":
        return None
    from ellipsemap.evaluation.labelled import read_labelled

    for s in read_labelled(path, LABELLED_TOPIC, LABEL_TOPIC):
        if s.frame.stamp == frame.stamp:
            return s.legs
    return None


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--models", nargs="+", default=["vgg=exports/vgg.onnx", "scan=exports/scan.onnx"])
    p.add_argument(
        "--real", type=Path, default=None, help="the real recordings (default: ../shared/data/real)"
    )
    p.add_argument("--max-scans", type=int, default=300, help="the first scans of each recording")
    p.add_argument("--figure-scan", type=int, default=60)
    p.add_argument("--report", type=Path, default=Path("reports/real_clutter.md"))
    p.add_argument("--figures", type=Path, default=Path("reports/figures/real"))
    a = p.parse_args(argv)
    real = a.real or next(
        (d for d in (Path("../shared/data/real"), Path("data/real")) if d.is_dir()), Path("data/real")
    )
    models = dict(m.split("=", 1) for m in a.models)
    criteria = ClutterCriteria()
    rows = []
    for path in recordings(real):
        frames = frames_of(path, a.max_scans)
        with_map = path.name not in MOVING_WITHOUT_POSE
        shown = {}
        k = min(a.figure_scan, len(frames) - 1)
        for name, model in track(list(models.items()), description=path.name):
            r = measure(model, frames, with_map, criteria)
            shown[name] = r.pop("found").get(frames[k].stamp, np.zeros((0, 5)))
            rows.append({"recording": path.name, "model": name, **r})
        figure(
            path, frames[k], shown, labels_for(path, frames[k]), a.figures / f"{path.stem.split('.')[0]}.png"
        )
    c = criteria
    lines = [
        "# Clutter on the real recordings",
        "",
        f"Machine: {describe()}. The default runtime settings (no stage override), each recording's",
        f"first {a.max_scans} scans (fewer where it has fewer), its geometry resampled onto the model's",
        "beams, its poses where it has them (a still scanner otherwise): `benchmarks/real_clutter.py`.",
        "",
        "Per scan the map was given, of its detections:",
        f"- **leg-sized**: major radius {LEG[0]}-{LEG[1]} m;",
        f"- **on a wall**: the return nearest the ellipse's centre (within {c.window} m) lies on a straight"
        f" run: consecutive returns, no step over {c.run_gap} m, spanning at least {c.wall_span} m within"
        f" {c.wall_rms} m (RMS) of one line;",
        f"- **unsupported**: no return within {c.support} m of the ellipse's outline.",
        "",
        "The map columns count the confirmed elements after every scan, put into that scan's sensor frame,",
        "by the same measures (none for a moving scanner without poses).",
        "",
        "| recording | model | scans | detections | leg-sized | on a wall | unsupported | map |"
        " map on a wall | map unsupported | scans/s |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]

    def f(v):
        return "-" if v is None else f"{v:.2f}"

    for r in rows:
        lines.append(
            f"| {r['recording']} | {r['model']} | {r['scans']} | {f(r['detections'])} | {f(r['leg_sized'])} |"
            f" {f(r['on_wall'])} | {f(r['unsupported'])} | {f(r['map'])} | {f(r['map_on_wall'])} |"
            f" {f(r['map_unsupported'])} | {r['scans_per_s']:.1f} |"
        )
    lines += [
        "",
        "Figures: `reports/figures/real/<recording>.png`, one scan each with every model's ellipses.",
        "",
    ]
    text = "\n".join(lines)
    atomic_write_bytes(a.report, lambda fh: fh.write(text.encode()))
    Console().print("\n".join(lines))


if __name__ == "__main__":
    main()
