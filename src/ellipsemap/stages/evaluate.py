"""DVC stage `evaluate`: every detector on the same scans (Table V), figures, Markdown table.

python -m ellipsemap.stages.evaluate profile=smoke evaluate.n_classical=100
"""

from __future__ import annotations

import logging
import os
import platform
from pathlib import Path

from omegaconf import DictConfig, OmegaConf
from rich.console import Console
from rich.progress import track

from ellipsemap.compose import ConfigError, stage
from ellipsemap.data import read_card
from ellipsemap.data.store import atomic_write_bytes, atomic_write_json
from ellipsemap.evaluation import compare, errors, report

log = logging.getLogger("ellipsemap.evaluate")


def machine() -> str:
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"


LIMITS = {"classical": "n_classical", "cnn": "n_cnn"}  # scans each kind of detector sees


def _per_split(value, splits, key: str) -> dict:
    """``{split: count}`` of a count of scans for every split in ``splits``, or a mapping with one
    for each."""
    value = OmegaConf.to_container(value, resolve=True) if isinstance(value, DictConfig) else value
    counts = value if isinstance(value, dict) else {split: value for split in splits}
    missing = [split for split in splits if split not in counts]
    if missing:
        raise ConfigError(f"{key} has no count for split(s) {', '.join(missing)} (got {sorted(counts)})")
    bad = {s: n for s, n in counts.items() if isinstance(n, bool) or not isinstance(n, int) or n < 1}
    if bad:
        raise ConfigError(f"{key}={value!r}: a count of scans must be a whole number >= 1 (got {bad})")
    return {split: int(counts[split]) for split in splits}


@stage
def main(cfg):
    from ellipsemap.baselines import build_detector  # scipy (so does the runtime): only a run needs it
    from ellipsemap.runtime import Detector

    ev = cfg.evaluate
    card = read_card(cfg.paths.data)
    console = Console(stderr=True)
    scans = compare.ScanCache(
        cfg.paths.data,
        ev.splits,
        {kind: _per_split(ev[key], ev.splits, f"evaluate.{key}") for kind, key in LIMITS.items()},
    )
    geometry = scans.geometry
    mean_radii = scans.mean_radii(int(ev.n_mean_radii))

    detectors = []
    for name in ev.classical:
        if name not in cfg.detectors:
            raise ConfigError(
                f"evaluate.classical lists {name!r}, but detectors.{name} is not configured "
                f"(configured: {', '.join(cfg.detectors)})"
            )
        det = build_detector(name, **cfg.detectors[name])
        detectors.append((name, "classical", lambda s, d=det: d.detect(s, geometry)))
    for net in ev.nets:
        path = Path(cfg.paths.exports) / f"{net}.onnx"
        if not path.exists():
            raise ConfigError(
                f"evaluate.nets lists {net!r}, but {path} does not exist: run `dvc repro export`"
            )
        det = Detector.from_onnx(path, threads=int(ev.threads) or None)
        det.check_geometry(geometry)
        detectors.append((net, "cnn", det.detect))

    scored, sizes = [], {}
    for name, kind, detect in track(detectors, description="detectors", console=console):
        d = scans(kind)
        scored.append(compare.score(name, detect, d, geometry, mean_radii, int(ev.timing_repeats)))
        sizes[name] = {split: len(d[split][1]) for split in d}
        t = scored[-1]
        console.print(
            f"{name:>14}: test loss {errors.summarize(t.pred['test'], t.target['test'])['loss']:.4f} m, "
            f"{t.ms_per_scan:.2f} ms/scan"
        )

    results = compare.to_json(scored, sizes)
    results["_meta"] = {
        "dataset_checksum": card["checksum"],
        "machine": machine(),
        "scoring": "eq. (1) on canonical predictions; mse/mae over [tx, ty, psi, rx, ry] of "
        "canonical forms (raw differences, as the paper and the train stage); "
        "*_wrapped with the psi error modulo pi; no-fits scored with the "
        "centroid fallback",
        "ms_per_scan": "median latency of one call on one segment (batch 1)",
    }
    metrics_dir = Path(cfg.paths.metrics)
    metrics_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(metrics_dir / "detectors.json", results)
    reports = Path(cfg.paths.reports)
    reports.mkdir(parents=True, exist_ok=True)
    table = report.markdown_table({k: v for k, v in results.items() if not k.startswith("_")}, machine())
    atomic_write_bytes(reports / "detectors.md", lambda f: f.write(table.encode()))
    figures = Path(cfg.paths.figures)
    figures.mkdir(parents=True, exist_ok=True)
    cut, segments = scans.figure_cut(scored)  # the scans every detector saw
    report.figure_examples(figures / "detectors_examples.png", cut, segments, geometry)
    report.figure_breakdown(figures / "detectors_breakdown.png", cut, segments)
    console.print(table)


if __name__ == "__main__":
    main()
