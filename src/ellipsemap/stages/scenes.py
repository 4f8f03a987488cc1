"""DVC stage `scenes`: multi-object scenes for a one-pass detector under `paths.scenes`.

python -m ellipsemap.stages.scenes profile=smoke scenes.n_scenes=2000
"""

from __future__ import annotations

import logging

from rich.console import Console
from rich.table import Table

from ellipsemap.compose import stage, validate_data, validate_sensor
from ellipsemap.data.scene_build import build, spec_from_config
from ellipsemap.data.shards import build_with_progress

log = logging.getLogger("ellipsemap.scenes")


@stage
def main(cfg):
    validate_sensor(cfg)
    validate_data(cfg)
    spec = spec_from_config(cfg)
    console = Console(stderr=True)
    log.info(
        "synthesising %d scenes (%s) into %s",
        spec.n_scenes,
        ", ".join(f"{k} {v}" for k, v in spec.split_sizes().items()),
        cfg.paths.scenes,
    )
    card = build_with_progress(build, spec, cfg.paths.scenes, int(cfg.workers), console)
    table = Table(title=f"scenes {card['checksum'][:12]} in {cfg.paths.scenes}")
    table.caption = (
        f"touching: a gap under {spec.scenes.touching} m; "
        "pairs e-e: two ellipses, e-x: an ellipse and a wall or box"
    )
    for col in ("split", "scenes", "ellipses/scene", "touching", "pairs e-e", "pairs e-x", "MB"):
        table.add_column(col, justify="right")
    for name, s in card["splits"].items():
        table.add_row(
            name,
            f"{s['n']:,}",
            f"{s['objects'] / max(1, s['n']):.2f}",
            f"{s['touching_ellipses'] / max(1, s['objects']):.1%}",
            f"{s['touching_ellipse_pairs']:,}",
            f"{s['touching_clutter_pairs']:,}",
            f"{s['bytes'] / 1e6:.1f}",
        )
    console.print(table)
    rate = card["build"]["scenes_per_cpu_second"]
    console.print(
        f"{spec.n_scenes:,} scenes in {card['build']['seconds']:.1f} s on {card['build']['workers']} workers "
        f"({'all shards resumed' if rate is None else f'{rate:,.0f} scenes per CPU second of a worker'}), "
        f"{card['storage']['bytes_per_scene']:.0f} bytes/scene, {card['storage']['bytes'] / 1e6:.1f} MB"
    )
    rejected = card["splits"]["train"]["rejected"]
    console.print(
        "train draws rejected: "
        + "; ".join(
            f"{kind} " + ", ".join(f"{k} {v:,}" for k, v in r.items() if v) for kind, r in rejected.items()
        )
    )


if __name__ == "__main__":
    main()
