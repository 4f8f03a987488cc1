"""SITL tables (ours beside the paper's) and figures."""

from __future__ import annotations

import numpy as np

from ellipsemap.sim.metrics import PAPER_CELLS, PAPER_SUMMARY, PARAMS

TITLES = {"table6": "Table VI: psi", "table7": "Table VII: rx", "table8": "Table VIII: rx/ry",
          "table9": "Table IX: trajectory"}


def _fmt(v, psi=False):
    if v is None:
        return "undef."
    return f"{v:.2f}" if psi else f"{v:.2e}"


def family_table(family: str, rows: dict, detector: str) -> str:
    """Markdown: one row per scenario, MSE and MaAE of the five parameters; paper cells beside."""
    head = ("| scenario | " + " | ".join(f"MSE {p}" for p in PARAMS) + " | "
            + " | ".join(f"MaAE {p}" for p in PARAMS) + " | ids | lost |")
    lines = [f"### {TITLES.get(family, family)} ({detector})", "",
             "MSE in m^2 (psi deg^2), MaAE in m (psi deg); `ours (paper)` where PAPER.md has the cell.", "",
             head, "|" + "---|" * (2 * len(PARAMS) + 3)]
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


def figure_trace(path, trace, title: str):
    import matplotlib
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
            a, b = np.degrees(a), np.degrees(a + (b - a + np.pi / 2) % np.pi - np.pi / 2)   # psi modulo pi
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
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    def outline(p, n=60):
        a = np.linspace(0, 2 * np.pi, n)
        c, s = np.cos(p[2]), np.sin(p[2])
        return p[0] + p[3] * np.cos(a) * c - p[4] * np.sin(a) * s, p[1] + p[3] * np.cos(a) * s + p[4] * np.sin(a) * c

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
