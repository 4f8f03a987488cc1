"""Test eq. (1) against scans seen, both nets: a power law through finished runs, and what the
paper's 0.01408 m would cost.

    .venv/bin/python benchmarks/scaling.py            # benchmarks/scaling.yaml's runs
    .venv/bin/python benchmarks/scaling.py --gpu-samples-per-s 20000

The runs are listed in ``scaling.yaml``: each either a metrics file of a finished training
(``metrics/train_<net>.json``, an ablation row's, the pipeline's) or numbers recorded from one
(with where they came from), each under its ``recipe``. A line is fitted per net and recipe
through its runs (:mod:`ellipsemap.learn.scaling`) where they have two lengths or more.
The per-epoch validation curves of the pipeline's runs are drawn thin: they lie above a finished
run's point of the same length (the lr was not yet annealed there).

Writes ``reports/figures/scaling.png``, ``reports/scaling.md`` and ``metrics/scaling.json``.
A machine's time is scans over its scans/s: this machine's the fastest rate in the net's metrics
files (the pipeline's); a GPU's only where ``--gpu-samples-per-s`` gives a measured rate.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SPEC = Path(__file__).with_suffix(".yaml")


def load_runs(spec: dict, root: Path) -> list[dict]:
    """Every run of ``spec["runs"]`` as ``{net, recipe, samples, loss, label, precision}``; a run
    given by its metrics file reads ``samples_seen``, ``test.loss`` and ``precision`` there."""
    runs = []
    for r in spec["runs"]:
        run = {
            "net": r["net"],
            "recipe": str(r["recipe"]),
            "label": r["label"],
            "precision": r.get("precision"),
        }
        if "metrics" in r:
            path = root / r["metrics"]
            if not path.exists():
                print(f"scaling: {r['label']}: no {path}, skipped", file=sys.stderr)
                continue
            m = json.loads(path.read_text())
            run.update(
                samples=int(m["samples_seen"]),
                loss=float(m["test"]["loss"]),
                precision=m.get("precision", run["precision"]),
                samples_per_s=m.get("samples_per_s"),
            )
        else:
            run.update(samples=int(r["samples"]), loss=float(r["loss"]))
        runs.append(run)
    return runs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(SPEC))
    ap.add_argument("--root", default=str(ROOT))
    ap.add_argument(
        "--gpu-samples-per-s",
        type=float,
        default=None,
        help="a measured GPU training rate (scans/s) to turn scans into GPU time",
    )
    args = ap.parse_args(argv)
    from ellipsemap.data.store import atomic_write_json
    from ellipsemap.learn.curves import read_csv
    from ellipsemap.learn.scaling import fit_power_law

    root = Path(args.root)
    spec = yaml.safe_load(Path(args.spec).read_text())
    target = float(spec["target_loss"])
    runs = load_runs(spec, root)
    nets = sorted({r["net"] for r in runs})
    out = {"target_loss": target, "runs": runs, "fits": {}}
    groups = sorted({(r["net"], r["recipe"]) for r in runs})
    for net, recipe in groups:
        pts = [r for r in runs if r["net"] == net and r["recipe"] == recipe]
        if len({p["samples"] for p in pts}) < 2:
            continue
        law = fit_power_law([p["samples"] for p in pts], [p["loss"] for p in pts])
        need = law.samples_for(target)
        rate = max((r.get("samples_per_s") or 0 for r in runs if r["net"] == net), default=0) or None
        out["fits"][f"{net} {recipe}"] = {
            "net": net,
            "recipe": recipe,
            "a": law.a,
            "b": law.b,
            "points": law.n_points,
            "rms_log": law.rms_log,
            "samples_for_target": need,
            "this_machine_samples_per_s": rate,
            "this_machine_hours": need / rate / 3600 if rate and math.isfinite(need) else None,
            "gpu_hours": (
                need / args.gpu_samples_per_s / 3600
                if args.gpu_samples_per_s and math.isfinite(need)
                else None
            ),
        }

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(7.0, 4.6), dpi=120)
    recipes = sorted({r["recipe"] for r in runs})
    for i, net in enumerate(nets):
        color = f"C{i}"
        for r in (r for r in runs if r["net"] == net):
            ax.plot(r["samples"], r["loss"], "os^v"[recipes.index(r["recipe"]) % 4], color=color)
            ax.annotate(
                r["label"], (r["samples"], r["loss"]), fontsize=6, xytext=(3, 3), textcoords="offset points"
            )
        curve = root / f"metrics/train_{net}_curves.csv"
        pipeline = next((r for r in runs if r["net"] == net and r["label"].startswith("pipeline")), None)
        if curve.exists() and pipeline:
            rows = read_csv(curve)
            last_step = max((row["step"] for row in rows), default=0)
            if rows and last_step:
                per_step = pipeline["samples"] / last_step
                ax.plot(
                    [row["step"] * per_step for row in rows],
                    [row["val_loss"] for row in rows],
                    "-",
                    color=color,
                    lw=0.7,
                    alpha=0.5,
                )
        for f in (f for f in out["fits"].values() if f["net"] == net):
            need = f["samples_for_target"]
            n_end = max(need if math.isfinite(need) else 1e9, 1e6)
            n = np.geomspace(min(r["samples"] for r in runs if r["net"] == net) / 2, n_end * 1.5, 100)
            ax.plot(
                n,
                f["a"] * n ** f["b"],
                ("--", ":")[recipes.index(f["recipe"]) % 2],
                color=color,
                lw=1.0,
                label=f"{net}, {f['recipe']}: {f['a']:.3g} n^{f['b']:.3f} ({f['points']} runs)",
            )
    ax.axhline(target, color="k", lw=0.8, ls=":", label=f"the paper's {target} m")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("scans seen in training")
    ax.set_ylabel("test eq. (1) (m)")
    ax.set_title(
        "Test eq. (1) against scans seen\n(marker and line style: recipe; thin: the pipeline's val curve)",
        fontsize=9,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    figure = root / "reports" / "figures" / "scaling.png"
    figure.parent.mkdir(parents=True, exist_ok=True)
    tmp = figure.with_name(".scaling.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(figure)

    lines = [
        "# Test eq. (1) against scans seen",
        "",
        f"Written by `python benchmarks/scaling.py` from `{Path(args.spec).name}`. Figure: "
        "`reports/figures/scaling.png`.",
        "",
        "| net | recipe | run | precision | scans seen | test eq. (1) m |",
        "|---|---|---|---|---:|---:|",
    ]
    for r in runs:
        lines.append(
            f"| {r['net']} | {r['recipe']} | {r['label']} | {r['precision'] or ''} | {r['samples']:,} | "
            f"{r['loss']:.4f} |"
        )
    lines += [
        "",
        "| net, recipe | fit | rms scatter | scans for " + f"{target} m | this machine | GPU |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for key, f in out["fits"].items():
        here = (
            f"{f['this_machine_hours']:,.0f} h at {f['this_machine_samples_per_s']:.0f} scans/s"
            if f["this_machine_hours"]
            else ""
        )
        gpu = f"{f['gpu_hours']:,.1f} h" if f["gpu_hours"] else "no measured rate"
        lines.append(
            f"| {key} | {f['a']:.3g} n^{f['b']:.3f} | {100 * (math.exp(f['rms_log']) - 1):.0f} % | "
            f"{f['samples_for_target']:,.3g} | {here} | {gpu} |"
        )
    report = root / "reports" / "scaling.md"
    report.write_text("\n".join(lines) + "\n")
    atomic_write_json(root / "metrics" / "scaling.json", out)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
