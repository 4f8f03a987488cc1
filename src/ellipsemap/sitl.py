"""DVC stage `sitl`: the paper's Tables VI-IX and multi-object scenes, simulated in the loop.

    python -m ellipsemap.sitl profile=smoke sitl.detectors=[sensor_aware]
"""

from __future__ import annotations

import logging
from pathlib import Path

from ellipsemap.config import ConfigError, stage

log = logging.getLogger("ellipsemap.sitl")


def make_factory(name: str, cfg):
    from ellipsemap.runtime import SituationAwareness

    if name in cfg.detectors:
        kw = dict(cfg.detectors[name])
        return lambda: SituationAwareness.with_classical(name, detector_config=kw)
    path = Path(cfg.paths.exports) / f"{name}.onnx"
    if not path.exists():
        raise ConfigError(f"sitl.detectors lists {name!r}: neither a classical detector "
                          f"({', '.join(cfg.detectors)}) nor an exported model ({path} is missing)")
    return lambda: SituationAwareness.from_model(path)


def _switch(w: dict) -> str:
    """One id change in words: object, time, how long it was unseen before, the old id's fate."""
    return (f"object {w['object']} at {w['stamp']:.1f} s after {w['hidden_s']:.2f} s unseen, "
            f"old id {'deleted' if w['old_deleted'] else 'still mapped'}")


@stage
def main(cfg):
    from rich.console import Console
    from rich.progress import Progress

    from ellipsemap.data.store import atomic_write_bytes, atomic_write_json
    from ellipsemap.sim import load_scenario, sweep
    from ellipsemap.sim import report
    from ellipsemap.sim.sitl import run, single_object_row

    s = cfg.sitl
    factories = {name: make_factory(name, cfg) for name in s.detectors}
    console = Console(stderr=True)
    scenarios = [sc for family in s.families for sc in sweep(family)]
    scenes = [load_scenario(name) for name in s.scenes]
    kw = dict(seed=int(s.seed), duration=s.duration, gate=float(s.gate), mot_distance=float(s.mot_distance),
              gospa_c=float(s.gospa_c), gospa_p=float(s.gospa_p), visible_hits=int(s.visible_hits),
              memory=float(s.memory))
    figures = Path(cfg.paths.figures) / "sitl"
    figures.mkdir(parents=True, exist_ok=True)
    results = {"tables": {}, "scenes": {}}
    primary = list(s.detectors)[0]
    animated = None
    with Progress(console=console) as bar:
        task = bar.add_task("sitl", total=len(factories) * (len(scenarios) + len(scenes)))
        for name, factory in factories.items():
            tables = results["tables"].setdefault(name, {})
            for sc in scenarios:
                r = run(sc, factory, **kw)
                family = sc.name.split("/")[0]
                tables.setdefault(family, {})[sc.name] = single_object_row(r)
                if s.figures and name == primary:
                    report.figure_trace(figures / f"sitl_{sc.name.replace('/', '_').replace('=', '')}.png",
                                        r.traces[min(r.traces)], f"{sc.name} ({name})")
                bar.advance(task)
            for sc in scenes:
                keep = name == primary and sc.name == s.animation.scene
                r = run(sc, factory, keep_frames=keep, **kw)
                results["scenes"].setdefault(name, {})[sc.name] = {
                    **r.mot, "gospa": r.gospa_mean, "ms_per_scan": r.ms_per_scan, "scans": r.n_scans,
                    "ids_per_object": {str(k): sorted(set(t.ids)) for k, t in r.traces.items()},
                    "switches": r.switches, "stats": r.stats}
                if keep:
                    animated = (r, sc)
                bar.advance(task)

    from ellipsemap.runtime.config import load_runtime_config

    max_age = float(load_runtime_config()["mapping"]["max_age"])
    metrics = Path(cfg.paths.metrics)
    metrics.mkdir(parents=True, exist_ok=True)
    atomic_write_json(metrics / "sitl.json", results)
    md = ["# Simulation in the loop", "",
          "Our map against the paper's Tables VI-IX (PAPER.md). The paper's cells not recorded in "
          "PAPER.md are left out; its summary claim: radii and position MSE < 7e-4 m^2 and MaAE < "
          "0.09 m, psi MSE < 12 deg^2 and MaAE < 11 deg away from the singular cases.", ""]
    for name, tables in results["tables"].items():
        for family, rows in tables.items():
            md.append(report.family_table(family, rows, name))
            worse = report.summary_check(rows)
            md.append(f"Cells worse than the paper's summary bound: {len(worse)}"
                      + (": " + ", ".join(f"{k} {v:.3g}" for k, v in worse.items()) if worse else "") + "\n")
    md += ["## Multi-object scenes (CLEAR-MOT, GOSPA)", "",
           f"Id changes of an object's estimate, split by whether the object had been unseen for longer "
           f"than the map keeps an unseen element (max_age = {max_age:g} s, its old element deleted by "
           f"then: expected) or not (the map's fault); CLEAR-MOT's own count is `id switches`.", "",
           "| detector | scene | MOTA | MOTP (m) | id switches | after hidden > max_age | other id changes | "
           "fragmentations | FP | misses | GOSPA (m) | ms/scan |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, sc_rows in results["scenes"].items():
        for scene, m in sc_rows.items():
            expected = [w for w in m["switches"] if w["old_deleted"] and w["hidden_s"] > max_age]
            other = [w for w in m["switches"] if w not in expected]
            md.append(f"| {name} | {scene} | {m['mota']:.3f} | {m['motp_m'] or float('nan'):.3f} | "
                      f"{m['num_switches']:.0f} | {len(expected)} | {len(other)}"
                      + (f" ({', '.join(_switch(w) for w in other[:4])}{', ...' if len(other) > 4 else ''})" if other else "")
                      + f" | {m['num_fragmentations']:.0f} | {m['num_false_positives']:.0f} | "
                      f"{m['num_misses']:.0f} | {m['gospa']:.3f} | {m['ms_per_scan']:.2f} |")
    text = "\n".join(md) + "\n"
    reports = figures.parent.parent
    atomic_write_bytes(reports / "sitl.md", lambda f: f.write(text.encode()))
    if animated is not None:
        r, sc = animated
        a = s.animation
        n = int(float(a.seconds) * sc.rate_hz)
        report.animation(figures / f"sitl_{sc.name}.gif", r.frames[:n], sc.world.geometry, int(a.fps),
                         int(a.every), f"{sc.name} ({primary})")
    console.print(text)


if __name__ == "__main__":
    main()
