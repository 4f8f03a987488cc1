"""DVC stage `sitl`: the paper's Tables VI-IX and multi-object scenes, simulated in the loop.

python -m ellipsemap.stages.sitl profile=smoke sitl.detectors=[sensor_aware]
"""

from __future__ import annotations

import logging
from pathlib import Path

from rich.console import Console
from rich.progress import Progress

from ellipsemap.compose import ConfigError, stage
from ellipsemap.data.store import atomic_write_bytes, atomic_write_json
from ellipsemap.runtime.config import load_runtime_config
from ellipsemap.sim import load_scenario, report, sweep
from ellipsemap.sim.campaign import DetectorSpec, Job, figure_name, run_campaign

log = logging.getLogger("ellipsemap.sitl")


def detector_spec(name: str, cfg) -> DetectorSpec:
    """A classical fit of conf/detector by name, else the exported model ``<exports>/<name>.onnx``."""
    if name in cfg.detectors:
        return DetectorSpec(name, classical=dict(cfg.detectors[name]))
    path = Path(cfg.paths.exports) / f"{name}.onnx"
    if not path.exists():
        raise ConfigError(
            f"sitl.detectors lists {name!r}: neither a classical detector "
            f"({', '.join(cfg.detectors)}) nor an exported model ({path} is missing)"
        )
    threads = cfg.sitl.threads
    return DetectorSpec(name, onnx=str(path), threads=None if threads is None else int(threads))


@stage
def main(cfg):
    s = cfg.sitl
    workers = int(s.workers)
    if workers < 1:
        raise ConfigError(f"sitl.workers={workers} must be >= 1 (processes running scenarios at once)")
    specs = [detector_spec(name, cfg) for name in s.detectors]
    scenarios = [sc for family in s.families for sc in sweep(family)]
    scenes = [load_scenario(name) for name in s.scenes]
    kw = dict(
        seed=int(s.seed),
        duration=s.duration,
        gate=float(s.gate),
        mot_distance=float(s.mot_distance),
        gospa_c=float(s.gospa_c),
        gospa_p=float(s.gospa_p),
        visible_hits=int(s.visible_hits),
        memory=float(s.memory),
    )
    figures = Path(cfg.paths.figures) / "sitl"
    figures.mkdir(parents=True, exist_ok=True)
    primary = specs[0].name
    jobs = []
    for spec in specs:
        first = spec.name == primary
        jobs += [
            Job(
                spec,
                sc,
                scene=False,
                figure=str(figure_name(figures, sc.name)) if s.figures and first else None,
            )
            for sc in scenarios
        ]
        jobs += [
            Job(spec, sc, scene=True, keep_frames=first and sc.name == s.animation.scene) for sc in scenes
        ]
    console = Console(stderr=True)
    with Progress(console=console) as bar:
        task = bar.add_task(f"sitl ({workers} workers)", total=len(jobs))
        done = run_campaign(jobs, kw, workers, on_done=lambda job: bar.advance(task))

    results = {"tables": {}, "scenes": {}}
    animated = None
    for i, job in enumerate(jobs):  # the jobs' order, whatever order they finished in
        summary, frames = done[i]
        name, sc = job.detector.name, job.scenario
        if job.scene:
            results["scenes"].setdefault(name, {})[sc.name] = summary
            if job.keep_frames:
                animated = (frames, sc)
        else:
            family = sc.name.split("/")[0]
            results["tables"].setdefault(name, {}).setdefault(family, {})[sc.name] = summary

    metrics = Path(cfg.paths.metrics)
    metrics.mkdir(parents=True, exist_ok=True)
    atomic_write_json(metrics / "sitl.json", results)
    text = report.sitl_markdown(results, float(load_runtime_config()["mapping"]["max_age"]))
    atomic_write_bytes(Path(cfg.paths.reports) / "sitl.md", lambda f: f.write(text.encode()))
    if animated is not None:
        frames, sc = animated
        a = s.animation
        n = int(float(a.seconds) * sc.rate_hz)
        report.animation(
            figures / f"sitl_{sc.name}.gif",
            frames[:n],
            sc.world.geometry,
            int(a.fps),
            int(a.every),
            f"{sc.name} ({primary})",
        )
    console.print(text)


if __name__ == "__main__":
    main()
