"""The leg benchmark's Markdown table and figure (DVC stage `legs`)."""

from __future__ import annotations

import math

import numpy as np

from ellipsemap.evaluation.labelled import LabelledScan

# column, heading, format, which way is better (+1 higher, -1 lower, 0 neither)
COLUMNS = [
    ("scans", "scans", "{:d}", 0),
    ("recall", "leg recall", "{:.3f}", +1),
    ("offset_median", "centre to label, median (m)", "{:.3f}", 0),
    ("depth_median", "centre behind label, median (m)", "{:.3f}", 0),
    ("major_median", "major r (m)", "{:.3f}", 0),
    ("minor_median", "minor r (m)", "{:.3f}", 0),
    ("leg_sized_per_scan", "leg-sized detections / scan", "{:.1f}", 0),
    ("scans_per_s", "scans/s", "{:.1f}", +1),
    ("ids_per_leg_mean", "map ids per leg", "{:.2f}", 0),
    ("legs_one_id", "legs with one id", "{:.2f}", +1),
    ("legs_no_id", "legs never confirmed", "{:.2f}", -1),
]


def _cell(value, fmt) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else fmt.format(value)


def _settings(lead: str, settings: dict | None) -> str:
    return lead + ", ".join(f"{k}={v}" for k, v in settings.items()) + "." if settings else ""


def markdown(
    results: dict, machine: str, criteria: dict, runtime: dict | None = None, resampled: dict | None = None
) -> str:
    """One row per detector (all recordings pooled), then recall per recording, then where each
    detector is best. ``runtime``: the settings over conf/runtime/ that every detector ran with;
    ``resampled``: those over them for the detectors whose scans were resampled onto other beams."""
    names = list(results)
    recs = list(next(iter(results.values()))["recordings"]) if results else []
    lines = [
        "# Leg recall on labelled real scans",
        "",
        f"Machine: {machine}. A label is found by a detection within {criteria['max_offset']:g} m of it "
        f"with a major radius in [{criteria['radius_min']:g}, {criteria['radius_max']:g}] m, one to one. "
        "Every detector runs through the runtime's path (resampling onto its model's beams, front end, "
        "detector, map); scans/s is that whole step's rate, one scan at a time. Map ids: the distinct "
        "confirmed map elements that found a labelled leg over its life (1 is ideal)."
        + _settings(" Runtime settings for these recordings (over conf/runtime/): ", runtime)
        + _settings(" For the detectors of other beams than the recordings' (resampled): ", resampled),
        "",
        "| detector | " + " | ".join(h for _, h, _, _ in COLUMNS) + " |",
        "|---|" + "---:|" * len(COLUMNS),
    ]
    best = {}
    full = max(results[n]["all"]["scans"] for n in names)  # a detector on fewer scans is not ranked
    ranked = [n for n in names if results[n]["all"]["scans"] == full]
    for key, _, _, sign in COLUMNS:
        vals = [results[n]["all"].get(key) for n in ranked]
        vals = [(v, n) for v, n in zip(vals, ranked) if v is not None and not math.isnan(v)]
        if sign and vals:
            best[key] = max(vals)[1] if sign > 0 else min(vals)[1]
    for n in names:
        cells = []
        for key, _, fmt, _ in COLUMNS:
            c = _cell(results[n]["all"].get(key), fmt)
            cells.append(f"**{c}**" if best.get(key) == n else c)
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    lines += ["", "Recall per recording (labels found / labels):", ""]
    lines.append("| detector | " + " | ".join(recs) + " |")
    lines.append("|---|" + "---:|" * len(recs))
    for n in names:
        r = results[n]["recordings"]
        lines.append(
            f"| {n} | "
            + " | ".join(f"{r[k]['recall']:.3f} ({r[k]['found']}/{r[k]['labels']})" for k in recs)
            + " |"
        )
    lines += [
        "",
        "Missed labels by cause (the first that holds): no return within "
        f"{criteria['max_offset']:g} m of the label; no detection that near; only detections of another "
        "size that near; the leg-sized one near it matched another label. Off surface: labels farther "
        f"than {criteria['label_surface']:g} m from every return (a label should lie on the leg's "
        "surface), of the missed and of all.",
        "",
        "| detector | missed | unseen | no detection near | not leg-sized | taken by another label "
        "| missed labels off surface | all labels off surface |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for n in names:
        a = results[n]["all"]
        m = a["misses"]
        lines.append(
            f"| {n} | {a['labels'] - a['found']} | {m['unseen']} | {m['no_detection']} | "
            f"{m['not_leg_sized']} | {m['taken']} | {a['misses_off_surface']} | "
            f"{a['labels_off_surface']} of {a['labels']} |"
        )
    lines += ["", f"Where each detector is best (bold above; among those that saw all {full} scans):", ""]
    for key, heading, _, sign in COLUMNS:
        if key in best:
            lines.append(f"- {heading}: {best[key]}")
    return "\n".join(lines) + "\n"


def _ellipse(ax, z, **kw):
    t = np.linspace(0, 2 * np.pi, 60)
    c, s = math.cos(z[2]), math.sin(z[2])
    x, y = z[3] * np.cos(t), z[4] * np.sin(t)
    ax.plot(z[0] + c * x - s * y, z[1] + s * x + c * y, **kw)


def figure(path, scan: LabelledScan, detections: dict, results: dict, near: float, margin: float) -> None:
    """Left: one scan, its labels and each listed detector's ellipses near them. Right: recall."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 5), gridspec_kw={"width_ratios": [1.2, 1]})
    pts = scan.frame.geometry.to_points(
        np.where(scan.frame.ranges >= scan.frame.geometry.range_min, scan.frame.ranges, np.nan)
    )
    a.plot(pts[:, 0], pts[:, 1], ".", color="0.5", ms=3, label="returns")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (name, z) in enumerate(detections.items()):
        shown = [e for e in z if len(scan.legs) and np.min(np.linalg.norm(scan.legs - e[:2], axis=1)) < near]
        for i, e in enumerate(shown):
            _ellipse(a, e, color=colours[k % len(colours)], lw=1.2, label=name if i == 0 else None)
    a.plot(scan.legs[:, 0], scan.legs[:, 1], "x", color="red", ms=9, mew=2, label="labelled legs")
    if len(scan.legs):
        lo, hi = scan.legs.min(0) - margin, scan.legs.max(0) + margin
        a.set_xlim(lo[0], hi[0])
        a.set_ylim(lo[1], hi[1])
    a.set_aspect("equal")
    a.set_xlabel("x (m, laser frame)")
    a.set_ylabel("y (m)")
    a.legend(loc="best", fontsize=8)
    a.set_title("one scan: labels and detections")
    names = list(results)
    recs = list(results[names[0]]["recordings"])
    w = 0.8 / max(len(recs), 1)
    for j, rec in enumerate(recs):
        b.bar(
            np.arange(len(names)) + j * w,
            [results[n]["recordings"][rec]["recall"] for n in names],
            w,
            label=rec,
        )
    b.set_xticks(np.arange(len(names)) + w * (len(recs) - 1) / 2, names, rotation=30, ha="right")
    b.set_ylim(0, 1)
    b.set_ylabel("leg recall")
    b.legend(fontsize=8)
    b.set_title("recall per detector and recording")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
