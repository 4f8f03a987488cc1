"""DVC stage `generate`: the synthetic dataset of the paper under `paths.data`.

python -m ellipsemap.stages.generate profile=smoke data.n_scans=2000
"""

from __future__ import annotations

import logging

from rich.console import Console
from rich.table import Table

from ellipsemap.compose import stage, validate_data, validate_sensor
from ellipsemap.data.build import build, spec_from_config
from ellipsemap.data.shards import build_with_progress

log = logging.getLogger("ellipsemap.generate")


@stage
def main(cfg):
    validate_sensor(cfg)
    validate_data(cfg)
    spec = spec_from_config(cfg)
    console = Console(stderr=True)
    log.info(
        "generating %d scans (%s) into %s",
        spec.n_scans,
        ", ".join(f"{k} {v}" for k, v in spec.split_sizes().items()),
        cfg.paths.data,
    )
    card = build_with_progress(build, spec, cfg.paths.data, int(cfg.workers), console)
    table = Table(title=f"dataset {card['checksum'][:12]} in {cfg.paths.data}")
    for col in ("split", "scans", "hits mean", "hits p5-p95", "accepted", "MB"):
        table.add_column(col, justify="right")
    for name, s in card["splits"].items():
        h = s["hits"]
        table.add_row(
            name,
            f"{s['n']:,}",
            f"{h['mean']:.1f}",
            f"{h.get('p5', 0)}-{h.get('p95', 0)}",
            f"{s['n'] / max(1, s['candidates_drawn']):.1%}",
            f"{s['bytes'] / 1e6:.1f}",
        )
    console.print(table)
    console.print(
        f"{spec.n_scans:,} scans in {card['build']['seconds']:.1f} s on "
        f"{card['build']['workers']} workers, {card['storage']['bytes_per_scan']:.1f} bytes/scan, "
        f"{card['storage']['bytes'] / 1e9:.3f} GB"
    )


if __name__ == "__main__":
    main()
