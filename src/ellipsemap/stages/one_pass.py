"""DVC stage `one_pass`: the one-pass detector beside the per-segment VGG and the classical fit.

    python -m ellipsemap.stages.one_pass one_pass.n_scenes=500

Writes ``metrics/one_pass.json``, ``reports/one_pass.md`` and ``reports/figures/one_pass.png``
(:mod:`ellipsemap.evaluation.one_pass` says what is scored and how).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import track

from ellipsemap.compose import ConfigError, stage


@stage
def main(cfg):
    from ellipsemap.data.scenes import read_scenes
    from ellipsemap.data.store import SparseSplit, atomic_write_json
    from ellipsemap.evaluation.one_pass import score_single
    from ellipsemap.evaluation.one_pass_report import figure, markdown
    from ellipsemap.host import describe
    from ellipsemap.sim.campaign import DetectorSpec

    c = cfg.one_pass
    specs = {}
    for name in c.detectors:
        if name in cfg.detectors:
            specs[name] = DetectorSpec(name, classical=dict(cfg.detectors[name]))
            continue
        path = Path(cfg.paths.exports) / f"{name}.onnx"
        if not path.exists():
            raise ConfigError(
                f"one_pass.detectors lists {name!r}: neither a classical detector "
                f"({', '.join(cfg.detectors)}) nor an exported model ({path} is missing: `dvc repro export`)"
            )
        specs[name] = DetectorSpec(name, onnx=str(path), threads=int(c.timing.threads))
    runtimes = {name: spec() for name, spec in specs.items()}

    scenes = read_scenes(cfg.paths.scenes, "test", limit=int(c.n_scenes))
    multi = {}
    for name, sa in runtimes.items():
        multi[name] = _score(c, name, sa.detect, scenes)

    apart = _apart_scores(cfg, c, runtimes, multi, len(scenes))

    split = SparseSplit.open(cfg.paths.data, "test", limit=int(c.n_single))
    scans, truth = split.gather(np.arange(len(split)), fill=np.nan)
    single = score_single({name: sa.detect for name, sa in runtimes.items()}, scans, truth, float(c.gate_min))

    timing = _timing(
        c.timing,
        {name: Path(specs[name].onnx) for name in c.timing.models if name in specs and specs[name].onnx},
    )

    results = {
        "machine": describe(),
        "multi": {
            k: {
                "overall": v.overall,
                "by_gap": v.by_gap,
                "by_hidden": v.by_hidden,
                "ms_per_scan": v.ms_per_scan,
            }
            for k, v in multi.items()
        },
        "single": single,
        "apart": apart,
        "timing": timing,
        "timing_scans": int(c.timing.scans),
        "timing_block": int(c.timing.block),
        "reference": str(c.reference),
        "one_pass": str(c.one_pass),
        "n_scenes": len(scenes),
        "n_single": len(scans),
        "min_visible": int(c.min_visible),
        "gate_min": float(c.gate_min),
        "targets": {k: float(v) for k, v in c.targets.items()},
    }
    metrics = Path(cfg.paths.metrics) / "one_pass.json"
    metrics.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(metrics, results)
    report = Path(cfg.paths.reports) / "one_pass.md"
    report.parent.mkdir(parents=True, exist_ok=True)
    text = markdown(results)
    tmp = report.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(report)
    figure(Path(cfg.paths.figures) / "one_pass.png", results)
    Console(stderr=True).print(text, markup=False, highlight=False)


def _bar(description: str):
    """A progress bar over an iterable, on stderr beside the stage's log."""
    console = Console(stderr=True)
    return lambda items: track(items, description=description, console=console)


def _score(c, name: str, detect, scenes, what: str = "", start: int = 0):
    """``name``'s :func:`score_scenes` on ``scenes`` (from ``start``) with the stage's settings,
    behind a progress bar."""
    from ellipsemap.evaluation.one_pass import score_scenes

    bar = _bar(f"{name}: {len(scenes) - start} test scenes{what}")
    return score_scenes(
        name,
        detect,
        scenes,
        min_visible=int(c.min_visible),
        gate_min=float(c.gate_min),
        progress=bar,
        start=start,
    )


def _apart_scores(cfg, c, runtimes: dict, multi: dict, n_tables: int) -> dict:
    """The one-pass and reference detectors' recall by gap on ``apart_scenes`` test scenes (the
    whole split for null), for the apart target: ``{"n_scenes": N, "by_gap": {name: rows}}``. At
    most the tables' ``n_tables`` scenes, it is the tables' own scoring, on those; beyond them,
    the scenes after the tables' are scored and pooled with the tables' rows (the first
    ``n_tables`` scenes are the tables', scored once)."""
    from ellipsemap.data.scenes import read_scenes
    from ellipsemap.evaluation.one_pass import pooled_rows

    names = [n for n in (str(c.one_pass), str(c.reference)) if n in runtimes]
    limit = None if c.apart_scenes is None else int(c.apart_scenes)
    if limit is not None and limit < 1:
        raise ConfigError(f"one_pass.apart_scenes={limit} must be >= 1 (or null: the whole test split)")
    tables = {"n_scenes": n_tables, "by_gap": {n: multi[n].by_gap for n in names}}
    if limit is not None and limit <= n_tables:
        return tables
    scenes = read_scenes(cfg.paths.scenes, "test", limit=limit)
    if len(scenes) <= n_tables:  # the split holds no more than the tables scored
        return tables
    by_gap = {
        name: pooled_rows(
            multi[name].by_gap,
            _score(c, name, runtimes[name].detect, scenes, ", apart target", start=n_tables).by_gap,
        )
        for name in names
    }
    return {"n_scenes": len(scenes), "by_gap": by_gap}


def _timing(t, models: dict) -> dict:
    """Per model, per object count: ms per scan of the detector (the median scan, and the mean),
    of the bare ONNX Runtime call and end to end (the mean: the throughput). Every model and scene
    takes its turn, a block of scans at a time: the machine is shared, and a burst of other work
    then slows them all alike, so the ratios the targets compare hold; the median resists the
    burst itself."""
    from ellipsemap.sim.throughput import SceneBench, bench_interleaved  # onnxruntime: only a timing

    if int(t.scans) < 1 or int(t.block) < 1 or int(t.warmup) < 0:
        raise ConfigError(
            f"one_pass.timing: scans={t.scans} and block={t.block} must be >= 1, warmup={t.warmup} >= 0"
        )
    if not models or not t.objects:
        return {}
    keys = [(name, int(n)) for name in models for n in t.objects]
    benches = [
        SceneBench(models[name], n, n_scans=int(t.scans), warmup=int(t.warmup), threads=int(t.threads))
        for name, n in keys
    ]
    progress = _bar(f"timing: {len(benches)} benches in turn")
    results = dict(zip(keys, bench_interleaved(benches, int(t.block), progress)))
    out = {}
    for name in models:
        out[name] = []
        for n in t.objects:
            rows = results[(name, int(n))]["rows"]
            out[name].append(
                {
                    "objects": int(n),
                    "end_to_end_ms": rows[0]["ms_mean"],
                    "detector_ms": rows[2]["ms_p50"],
                    "detector_ms_mean": rows[2]["ms_mean"],
                    "onnxruntime_ms": rows[3]["ms_p50"],
                    "end_to_end_scans_per_s": rows[0]["scans_per_s"],
                }
            )
    return out


if __name__ == "__main__":
    main()
