"""The detectors' comparison as a reader sees it: the Markdown table (Table V beside ours) and the
figures (the paper's Fig. 7, the loss broken down by scan property)."""

from __future__ import annotations

import numpy as np

from ellipsemap.evaluation import errors
from ellipsemap.evaluation.compare import PAPER, Scored


def markdown_table(results: dict, machine: str) -> str:
    lines = [
        "# Detectors side by side (test split)",
        "",
        f"eq. (1) loss in metres on canonical predictions; MSE / MAE over the five outputs "
        f"(raw, as the paper; psi modulo pi in brackets). Timing on {machine}.",
        "",
        "| detector | loss | loss (sym.) | MSE | MAE | no fit | ms / scan | ms / 10 segments | "
        "paper loss | scans |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        t = r["test"]
        paper = PAPER.get(name, {}).get("loss")
        lines.append(
            f"| {name} | {t['loss']:.5f} | {t['loss_symmetric']:.5f} | {t['mse']:.5f} "
            f"({t['mse_wrapped']:.5f}) | "
            f"{t['mae']:.5f} ({t['mae_wrapped']:.5f}) | {t['no_fit']:.1%} | {r['ms_per_scan']:.2f} | "
            f"{r['ms_per_10_segments']:.2f} | {paper if paper is not None else '-'} | "
            f"{r['scans_evaluated']['test']} |"
        )
    lines += [
        "",
        "Paper, Table V (test loss): Least Squares 0.34349, RANSAC 0.37044, VGG 0.01408; "
        "Table IV: AlexNet 0.01695 (MSE 0.00874, MAE 0.01528), VGG 0.01408 (MSE 0.00445, MAE 0.01214).",
    ]
    return "\n".join(lines) + "\n"


def _outline(params, n=100):
    tx, ty, psi, rx, ry = params
    a = np.linspace(0, 2 * np.pi, n)
    c, s = np.cos(psi), np.sin(psi)
    return tx + rx * np.cos(a) * c - ry * np.sin(a) * s, ty + rx * np.cos(a) * s + ry * np.sin(a) * c


def figure_examples(path, scored: list[Scored], segments, geometry, n=6):
    """The paper's Fig. 7: test scans with the true and every fitted ellipse."""
    import matplotlib  # the train extra; markdown_table needs none of it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    target = scored[0].target["test"]
    dist = np.hypot(target[:, 0], target[:, 1])
    pick = np.argsort(dist)[np.linspace(0, len(dist) - 1, n).astype(int)]
    fig, axes = plt.subplots(2, (n + 1) // 2, figsize=(4 * ((n + 1) // 2), 8))
    colours = [
        "tab:blue",
        "tab:orange",
        "tab:green",
        "tab:red",
        "tab:purple",
        "tab:cyan",
        "tab:olive",
        "tab:pink",
    ]
    for ax, i in zip(axes.flat, pick):
        pts = geometry.to_points(segments[i])
        ax.plot(pts[:, 0], pts[:, 1], ".", color="k", ms=4, label="scan")
        ax.plot(*_outline(target[i]), "k-", lw=2, label="truth")
        for k, s in enumerate(scored):
            ax.plot(*_outline(s.pred["test"][i]), "-", color=colours[k % len(colours)], lw=1, label=s.name)
        ax.set_aspect("equal")
        ax.set_xlim(target[i, 0] - 0.7, target[i, 0] + 0.7)
        ax.set_ylim(target[i, 1] - 0.7, target[i, 1] + 0.7)
        ax.set_title(f"d = {dist[i]:.1f} m, {np.isfinite(segments[i]).sum()} hits", fontsize=9)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle("Test scans: true and fitted ellipses (sensor frame, m)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def figure_breakdown(path, scored: list[Scored], segments):
    """Median eq. (1) loss per detector by distance, size, axis ratio, psi and number of hits."""
    import matplotlib  # the train extra; markdown_table needs none of it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    target = scored[0].target["test"]
    hits = np.isfinite(segments).sum(1)
    factors = {
        "distance (m)": np.hypot(target[:, 0], target[:, 1]),
        "rx (m)": target[:, 3],
        "rx / ry": target[:, 3] / target[:, 4],
        "psi (deg)": np.degrees(target[:, 2]),
        "hits": hits.astype(float),
    }
    fig, axes = plt.subplots(1, len(factors), figsize=(4 * len(factors), 3.6), sharey=True)
    for ax, (label, x) in zip(axes, factors.items()):
        edges = np.unique(np.quantile(x, np.linspace(0, 1, 9)))
        mid = (edges[:-1] + edges[1:]) / 2
        which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(mid) - 1)
        for s in scored:
            loss = errors.per_scan(s.pred["test"], s.target["test"])["loss"]
            med = [np.median(loss[which == b]) if (which == b).any() else np.nan for b in range(len(mid))]
            ax.plot(mid, med, "o-", ms=3, label=s.name)
        ax.set_xlabel(label)
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("median eq. (1) loss (m)")
    axes[-1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
