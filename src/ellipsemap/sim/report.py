"""SITL tables (ours beside the paper's) and figures."""

from __future__ import annotations

import numpy as np

from ellipsemap.sim.metrics import PAPER_CELLS, PAPER_SUMMARY, PARAMS

TITLES = {
    "table6": "Table VI: psi",
    "table7": "Table VII: rx",
    "table8": "Table VIII: rx/ry",
    "table9": "Table IX: trajectory",
}


def _fmt(v, psi=False):
    if v is None:
        return "undef."
    return f"{v:.2f}" if psi else f"{v:.2e}"


def family_table(family: str, rows: dict, detector: str) -> str:
    """Markdown: one row per scenario, MSE and MaAE of the five parameters; paper cells beside."""
    head = (
        "| scenario | "
        + " | ".join(f"MSE {p}" for p in PARAMS)
        + " | "
        + " | ".join(f"MaAE {p}" for p in PARAMS)
        + " | ids | lost |"
    )
    lines = [
        f"### {TITLES.get(family, family)} ({detector})",
        "",
        "MSE in m^2 (psi deg^2), MaAE in m (psi deg); `ours (paper)` where docs/paper.md has the cell.",
        "",
        head,
        "|" + "---|" * (2 * len(PARAMS) + 3),
    ]
    for name, row in rows.items():
        paper = PAPER_CELLS.get(name, {})
        cells = []
        for kind in ("mse", "maae"):
            for p in PARAMS:
                ours = _fmt(row[kind][p], p == "psi")
                ref = paper.get(kind, {}).get(p)
                cells.append(f"{ours} ({_fmt(ref, p == 'psi')})" if ref is not None else ours)
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {len(row['ids'])} | {row['frames_lost']} |")
    return "\n".join(lines) + "\n"


def summary_check(rows: dict) -> dict:
    """Cells (away from the singular cases: psi = 0 or +-90, circles) above the paper's summary bound."""
    worse = {}
    for name, row in rows.items():
        if name.endswith(("psi=0", "psi=90", "psi=-90", "ratio=1")):
            continue
        for kind in ("mse", "maae"):
            for p in PARAMS:
                v = row[kind][p]
                if v is not None and v > PAPER_SUMMARY[kind][p]:
                    worse[f"{name} {kind} {p}"] = v
    return worse


def _switch(w: dict) -> str:
    """One id change in words: object, time, how long it was unseen before, the old id's fate."""
    return (
        f"object {w['object']} at {w['stamp']:.1f} s after {w['hidden_s']:.2f} s unseen, "
        f"old id {'deleted' if w['old_deleted'] else 'still mapped'}"
    )


def sitl_markdown(results: dict, max_age: float) -> str:
    """``reports/sitl.md``: the paper's tables per detector, then the multi-object scenes."""
    md = [
        "# Simulation in the loop",
        "",
        "Our map against the paper's Tables VI-IX (docs/paper.md). The paper's cells not recorded "
        "there are left out; its summary claim: radii and position MSE < 7e-4 m^2 and MaAE < "
        "0.09 m, psi MSE < 12 deg^2 and MaAE < 11 deg away from the singular cases.",
        "",
    ]
    for name, tables in results["tables"].items():
        for family, rows in tables.items():
            md.append(family_table(family, rows, name))
            worse = summary_check(rows)
            md.append(
                f"Cells worse than the paper's summary bound: {len(worse)}"
                + (": " + ", ".join(f"{k} {v:.3g}" for k, v in worse.items()) if worse else "")
                + "\n"
            )
    md += [
        "## Multi-object scenes (CLEAR-MOT, GOSPA)",
        "",
        f"Id changes of an object's estimate, split by whether the object had been unseen for longer "
        f"than the map keeps an unseen element (max_age = {max_age:g} s, its old element deleted by "
        f"then: expected) or not (the map's fault); CLEAR-MOT's own count is `id switches`.",
        "",
        "| detector | scene | MOTA | MOTP (m) | id switches | after hidden > max_age | other id changes | "
        "fragmentations | FP | misses | GOSPA (m) | ms/scan |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, sc_rows in results["scenes"].items():
        for scene, m in sc_rows.items():
            expected = [w for w in m["switches"] if w["old_deleted"] and w["hidden_s"] > max_age]
            other = [w for w in m["switches"] if w not in expected]
            listed = ", ".join(_switch(w) for w in other[:4]) + (", ..." if len(other) > 4 else "")
            md.append(
                f"| {name} | {scene} | {m['mota']:.3f} | {m['motp_m'] or float('nan'):.3f} | "
                f"{m['num_switches']:.0f} | {len(expected)} | {len(other)}"
                + (f" ({listed})" if other else "")
                + f" | {m['num_fragmentations']:.0f} | {m['num_false_positives']:.0f} | "
                f"{m['num_misses']:.0f} | {m['gospa']:.3f} | {m['ms_per_scan']:.2f} |"
            )
    return "\n".join(md) + "\n"


def figure_trace(path, trace, title: str):
    import matplotlib  # the train extra: the tables need none of it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    est, truth = np.array(trace.estimate).reshape(-1, 5), np.array(trace.truth).reshape(-1, 5)
    t = np.array(trace.stamps)
    fig, axes = plt.subplots(1, 6, figsize=(22, 3.2))
    axes[0].plot(truth[:, 0], truth[:, 1], "k-", lw=2, label="truth")
    axes[0].plot(est[:, 0], est[:, 1], "r-", lw=1, label="map")
    axes[0].set_aspect("equal")
    axes[0].set_title("centre (m)")
    axes[0].legend(fontsize=7)
    labels = ["tx (m)", "ty (m)", "psi (deg)", "rx (m)", "ry (m)"]
    for k, ax in enumerate(axes[1:]):
        a, b = truth[:, k], est[:, k]
        if k == 2:
            a, b = np.degrees(a), np.degrees(a + (b - a + np.pi / 2) % np.pi - np.pi / 2)  # psi modulo pi
        ax.plot(t, a, "k-", lw=2)
        ax.plot(t, b, "r-", lw=1)
        ax.set_title(labels[k])
        ax.set_xlabel("t (s)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)


def animation(path, frames, geometry, fps: int, every: int, title: str):
    """GIF of a multi-object scene: scan points, true outlines (grey), map elements with ids."""
    import matplotlib  # the train extra: the tables need none of it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    def outline(p, n=60):
        a = np.linspace(0, 2 * np.pi, n)
        c, s = np.cos(p[2]), np.sin(p[2])
        return p[0] + p[3] * np.cos(a) * c - p[4] * np.sin(a) * s, p[1] + p[3] * np.cos(a) * s + p[
            4
        ] * np.sin(a) * c

    frames = frames[::every]
    fig, ax = plt.subplots(figsize=(6, 6))

    def draw(i):
        stamp, ranges, pose, elements, truth = frames[i]
        ax.clear()
        pts = geometry.to_points(ranges)
        c, s = np.cos(pose[5]), np.sin(pose[5])
        wx = pose[0] + pts[:, 0] * c - pts[:, 1] * s
        wy = pose[1] + pts[:, 0] * s + pts[:, 1] * c
        ax.plot(wx, wy, ".", ms=2, color="tab:blue")
        for p in truth:
            ax.plot(*outline(p), color="0.6", lw=2)
        for e in elements:
            ax.plot(*outline([e.t[0], e.t[1], e.psi, e.r[0], e.r[1]]), color="tab:red", lw=1)
            ax.text(e.t[0], e.t[1], str(e.id), fontsize=8, color="tab:red")
        ax.plot(pose[0], pose[1], "k^")
        ax.set_xlim(-1, 10)
        ax.set_ylim(-5, 5)
        ax.set_aspect("equal")
        ax.set_title(f"{title}  t = {stamp:.1f} s")

    anim = FuncAnimation(fig, draw, frames=len(frames))
    anim.save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)
