"""DVC stage `legs`: leg recall on labelled real scans for every detector, through the runtime.

python -m ellipsemap.stages.legs                          # exports/ and conf/detector/
python -m ellipsemap.stages.legs legs.runtime='{max_gap: 1}'
"""

from __future__ import annotations

import logging
from pathlib import Path

from omegaconf import OmegaConf
from rich.console import Console
from rich.progress import track

from ellipsemap.compose import ConfigError, stage
from ellipsemap.data.store import atomic_write_bytes, atomic_write_json
from ellipsemap.evaluation import legs, legs_report
from ellipsemap.evaluation.labelled import read_labelled
from ellipsemap.host import describe
from ellipsemap.sensor import LidarGeometry

log = logging.getLogger("ellipsemap.legs")


def overrides(node) -> dict:
    """A ``legs.runtime``-like node (runtime settings, as from_model takes them) as a dict; {} for none."""
    return OmegaConf.to_container(node, resolve=True) if node else {}


def detectors(cfg) -> dict:
    """name -> a function of a recording's geometry that builds a fresh runtime for that detector:
    ``legs.runtime``'s settings for every one, and ``legs.resampled_runtime``'s too where the
    detector's beams are not the recording's (its scans are resampled onto the model's beams)."""
    import json

    from ellipsemap.runtime import SituationAwareness  # onnxruntime, scipy: only a run needs them
    from ellipsemap.runtime.detector import card_path_for

    lg = cfg.legs
    runtime, resampled = overrides(lg.runtime), overrides(lg.resampled_runtime)

    def settings(geometry: LidarGeometry, recorded: LidarGeometry) -> dict:
        # the runtime's own test of another geometry (SituationAwareness._scan)
        return {**runtime, **(resampled if not geometry.same_as(recorded) else {})}

    out = {}
    models = {}
    for net in lg.nets:
        models[net] = Path(cfg.paths.exports) / f"{net}.onnx"
        if lg.int8:
            models[f"{net}.int8"] = Path(cfg.paths.exports) / f"{net}.int8.onnx"
    models.update({k: Path(v) for k, v in (lg.models or {}).items()})
    for name, path in models.items():
        if not path.exists():
            raise ConfigError(
                f"legs lists the model {name!r}, but {path} does not exist: run `dvc repro export`"
            )
        own = LidarGeometry(**json.loads(card_path_for(path).read_text())["sensor"])
        out[name] = lambda recorded, p=path, o=own: SituationAwareness.from_model(
            p, threads=int(lg.threads), **settings(o, recorded)
        )
    geometry = LidarGeometry.from_config(cfg.sensor)
    for name in lg.classical:
        if name not in cfg.detectors:
            raise ConfigError(
                f"legs.classical lists {name!r}, but detectors.{name} is not configured "
                f"(configured: {', '.join(cfg.detectors)})"
            )
        dc = OmegaConf.to_container(cfg.detectors[name], resolve=True)
        out[name] = lambda recorded, n=name, d=dc: SituationAwareness.with_classical(
            n, geometry=geometry, detector_config=d, **settings(geometry, recorded)
        )
    return out


def check(lg, builds: dict, known: set) -> None:
    """Impossible ``legs`` values, named before any work."""
    if not builds:
        raise ConfigError("legs.nets, legs.classical and legs.models are all empty: nothing to score")
    if not float(lg.max_offset) > 0:
        raise ConfigError(f"legs.max_offset={lg.max_offset} must be > 0 (m)")
    if not 0 <= float(lg.radius_min) < float(lg.radius_max):
        raise ConfigError(
            f"legs.radius_min={lg.radius_min} and radius_max={lg.radius_max}: need 0 <= min < max"
        )
    for key, value in {"max_scans": lg.max_scans, **(lg.scan_limit or {})}.items():
        if value is not None and int(value) < 1:
            raise ConfigError(f"legs {key}={value} must be >= 1 scan (or null: all)")
    unknown = sorted(set(lg.scan_limit or {}) - set(builds) - known)
    if unknown:
        raise ConfigError(f"legs.scan_limit names {unknown}, no detector (known: {', '.join(sorted(known))})")


@stage
def main(cfg):
    lg = cfg.legs
    console = Console(stderr=True)
    criteria = legs.LegCriteria.from_config(lg)
    builds = detectors(cfg)
    nets = {n for net in lg.nets for n in (net, f"{net}.int8")}
    check(lg, builds, set(cfg.detectors) | nets)
    recordings = {}
    for path in lg.recordings:
        try:
            scans = read_labelled(path, lg.scan_topic, lg.label_topic)
        except (OSError, ValueError) as err:
            raise ConfigError(f"legs.recordings: {err}") from err
        if not scans:
            raise ConfigError(f"{path} holds no labelled scan on {lg.scan_topic} / {lg.label_topic}")
        recordings[Path(path).stem] = (
            scans,
            legs.link_legs(scans, float(lg.track_gate), float(lg.track_max_gap)),
        )

    results = {}
    for name, build in track(builds.items(), description="detectors", console=console):
        per, pooled = {}, legs.LegScore()  # every recording's scans together
        limits = [x for x in ((lg.scan_limit or {}).get(name), lg.max_scans) if x is not None]
        for rec, (scans, leg_ids) in recordings.items():
            n = min([len(scans), *map(int, limits)])
            s = legs.score(build(scans[0].frame.geometry), scans[:n], criteria, leg_ids[:n])
            per[rec] = s.summary(int(lg.min_leg_scans))
            pooled.add(s)
        results[name] = {"all": pooled.summary(int(lg.min_leg_scans)), "recordings": per}
        a = results[name]["all"]
        console.print(
            f"{name:>14}: recall {a['recall']:.3f}, centre {a['offset_median']:.3f} m from the label, "
            f"{a['scans_per_s']:.1f} scans/s, {a['ids_per_leg_mean']:.2f} map ids per leg"
        )

    crit = {
        "max_offset": criteria.max_offset,
        "radius_min": criteria.radius_min,
        "radius_max": criteria.radius_max,
        "label_surface": criteria.label_surface,
    }
    out = {
        **results,
        "_meta": {
            "machine": describe(),
            "criteria": crit,
            "runtime_overrides": overrides(lg.runtime),
            "resampled_runtime_overrides": overrides(lg.resampled_runtime),
            "recordings": {
                k: {"scans": len(v[0]), "labels": int(sum(len(s.legs) for s in v[0]))}
                for k, v in recordings.items()
            },
        },
    }
    metrics = Path(cfg.paths.metrics)
    metrics.mkdir(parents=True, exist_ok=True)
    atomic_write_json(metrics / "legs.json", out)
    table = legs_report.markdown(
        results, out["_meta"]["machine"], crit, overrides(lg.runtime), overrides(lg.resampled_runtime)
    )
    reports = Path(cfg.paths.reports)
    reports.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(reports / "legs.md", lambda f: f.write(table.encode()))

    first = next(iter(recordings.values()))[0]
    labelled = [s for s in first[int(lg.example_scan) :] if len(s.legs)] or [s for s in first if len(s.legs)]
    scan = labelled[0] if labelled else first[0]
    shown = {
        n: builds[n](scan.frame.geometry).detect(scan.frame.ranges, geometry=scan.frame.geometry)
        for n in lg.figure_detectors
        if n in builds
    }
    figures = Path(cfg.paths.figures)
    figures.mkdir(parents=True, exist_ok=True)
    legs_report.figure(
        figures / "legs.png", scan, shown, results, float(lg.figure_near), float(lg.figure_margin)
    )
    console.print(table)


if __name__ == "__main__":
    main()
