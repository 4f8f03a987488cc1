"""DVC stage `evaluate`: every detector on the same scans (Table V), figures, Markdown table.

    python -m ellipsemap.evaluate profile=smoke evaluate.n_classical=100
"""

from __future__ import annotations

import logging
import platform
from pathlib import Path

import numpy as np

from ellipsemap.config import ConfigError, stage

log = logging.getLogger("ellipsemap.evaluate")


def machine() -> str:
    import os
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"


@stage
def main(cfg):
    from rich.console import Console
    from rich.progress import track

    from ellipsemap import evaluation
    from ellipsemap.baselines import build_detector
    from ellipsemap.data import SparseSplit, read_card
    from ellipsemap.data.store import atomic_write_bytes, atomic_write_json
    from ellipsemap.runtime import Detector

    ev = cfg.evaluate
    root = Path(cfg.paths.data)
    card = read_card(root)
    console = Console(stderr=True)
    splits = list(ev.splits)
    sizes_wanted = {"classical": int(ev.n_classical), "cnn": int(ev.n_cnn)}
    cache = {}

    def data(kind):
        if kind not in cache:
            out = {}
            for split in splits:
                ds = SparseSplit.open(root, split, limit=sizes_wanted[kind])
                out[split] = ds.gather(np.arange(len(ds)), fill=np.nan)
            cache[kind] = out
        return cache[kind]

    geometry = SparseSplit.open(root, "test", limit=1).geometry
    train_params = SparseSplit.open(root, "train", limit=100_000).params
    mean_radii = train_params[:, 3:].mean(0)

    detectors = []
    for name in ev.classical:
        if name not in cfg.detectors:
            raise ConfigError(f"evaluate.classical lists {name!r}, but detectors.{name} is not configured "
                              f"(configured: {', '.join(cfg.detectors)})")
        det = build_detector(name, **cfg.detectors[name])
        detectors.append((name, "classical", lambda s, d=det: d.detect(s, geometry)))
    for net in ev.nets:
        path = Path(cfg.paths.exports) / f"{net}.onnx"
        if not path.exists():
            raise ConfigError(f"evaluate.nets lists {net!r}, but {path} does not exist: run `dvc repro export`")
        det = Detector.from_onnx(path, threads=int(ev.threads) or None)
        det.check_geometry(geometry)
        detectors.append((net, "cnn", det.detect))

    scored, sizes = [], {}
    for name, kind, detect in track(detectors, description="detectors", console=console):
        d = data(kind)
        scored.append(evaluation.score(name, detect, d, geometry, mean_radii, int(ev.timing_repeats)))
        sizes[name] = {split: len(d[split][1]) for split in splits}
        t = scored[-1]
        console.print(f"{name:>14}: test loss {evaluation.metrics.summarize(t.pred['test'], t.target['test'])['loss']:.4f} m, "
                      f"{t.ms_per_scan:.2f} ms/scan")

    results = evaluation.to_json(scored, sizes)
    results["_meta"] = {"dataset_checksum": card["checksum"], "machine": machine(),
                        "scoring": "eq. (1) on canonical predictions; mse/mae over [tx, ty, psi, rx, ry] of "
                                   "canonical forms (raw differences, as the paper and the train stage); "
                                   "*_wrapped with the psi error modulo pi; no-fits scored with the "
                                   "centroid fallback",
                        "ms_per_scan": "median latency of one call on one segment (batch 1)"}
    metrics_dir = Path(cfg.paths.metrics)
    metrics_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(metrics_dir / "detectors.json", results)
    reports = Path(cfg.paths.figures).parent
    reports.mkdir(parents=True, exist_ok=True)
    table = evaluation.markdown_table({k: v for k, v in results.items() if not k.startswith("_")}, machine())
    atomic_write_bytes(reports / "detectors.md", lambda f: f.write(table.encode()))
    figures = Path(cfg.paths.figures)
    figures.mkdir(parents=True, exist_ok=True)
    # figures on the scans every detector saw (the classical subsample)
    n = min(len(s.target["test"]) for s in scored)
    segs = data("classical")["test"][0][:n] if "classical" in cache else data("cnn")["test"][0][:n]
    cut = [evaluation.Scored(s.name, {"test": s.pred["test"][:n]}, {"test": s.target["test"][:n]},
                             s.ms_per_scan, s.ms_batch10, s.no_fit) for s in scored]
    evaluation.figure_examples(figures / "detectors_examples.png", cut, segs, geometry)
    evaluation.figure_breakdown(figures / "detectors_breakdown.png", cut, segs)
    console.print(table)


if __name__ == "__main__":
    main()
