"""The sitl stage's multi-object scenes alone, for some detectors and seeds: MOTA, id switches and
GOSPA per scene, and the mean ms per scan. Run it on two checkouts (PYTHONPATH=<other>/src) to
put a runtime change beside the code before it on the same models and seeds.

    python benchmarks/sitl_scenes.py --detectors vgg scan sensor_aware --seeds 0 1 2 --out a.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import yaml
from rich.console import Console
from rich.table import Table

from ellipsemap.compose import conf_dir
from ellipsemap.host import describe
from ellipsemap.sim import load_scenario
from ellipsemap.sim.campaign import DetectorSpec, Job, run_campaign


def spec(name: str, exports: Path) -> DetectorSpec:
    classical = conf_dir() / "detector" / f"{name}.yaml"
    if classical.exists():
        return DetectorSpec(name, classical=yaml.safe_load(classical.read_text()) or {})
    return DetectorSpec(name, onnx=str(exports / f"{name}.onnx"), threads=1)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--detectors", nargs="+", default=["vgg", "scan", "sensor_aware"])
    p.add_argument("--scenes", nargs="+", default=["multi", "multi_moving", "half_hidden", "crowded"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0])
    p.add_argument("--exports", type=Path, default=Path("exports"))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, help="write the rows as JSON here")
    a = p.parse_args(argv)
    sitl = yaml.safe_load((conf_dir() / "sitl" / "default.yaml").read_text())
    kw = {k: sitl[k] for k in ("gate", "mot_distance", "gospa_c", "gospa_p", "visible_hits", "memory")}
    jobs, keys = [], []
    for seed in a.seeds:
        for name in a.detectors:
            for scene in a.scenes:
                jobs.append(Job(spec(name, a.exports), load_scenario(scene), scene=True))
                keys.append((name, scene, seed))
    rows = []
    for seed in a.seeds:  # run_campaign takes one seed for all its jobs
        mine = [i for i, k in enumerate(keys) if k[2] == seed]
        done = run_campaign([jobs[i] for i in mine], {**kw, "seed": seed, "duration": None}, a.workers)
        for j, i in enumerate(mine):
            s = done[j][0]
            rows.append(
                {
                    "detector": keys[i][0],
                    "scene": keys[i][1],
                    "seed": seed,
                    "mota": s["mota"],
                    "switches": int(s["num_switches"]),
                    "gospa": s["gospa"],
                    "ms_per_scan": s["ms_per_scan"],
                }
            )
    table = Table(title=f"sitl scenes ({describe()})")
    for col in ("detector", "scene", "seed", "MOTA", "switches", "GOSPA", "ms/scan"):
        table.add_column(col)
    for r in rows:
        table.add_row(
            r["detector"], r["scene"], str(r["seed"]), f"{r['mota']:.4f}", str(r["switches"]),
            f"{r['gospa']:.3f}", f"{r['ms_per_scan']:.2f}",
        )  # fmt: skip
    Console().print(table)
    if a.out:
        a.out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
