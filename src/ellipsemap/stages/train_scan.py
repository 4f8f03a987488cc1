"""DVC stage `train_scan`: train the one-pass detector on the multi-object scenes.

    python -m ellipsemap.stages.train_scan scan_net.max_time=30 scan_net.lr=1e-3
    python -m ellipsemap.stages.train_scan profile=smoke paths.scenes=/tmp/s paths.models=/tmp/m

Writes ``models/scan/`` (checkpoints, TensorBoard logs) and ``metrics/train_scan.json``;
resumes from ``models/scan/last.ckpt`` when it is from the same config.
"""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

from ellipsemap.compose import stage


@stage
def main(cfg):
    from ellipsemap.learn.scan_fit import fit_scan

    out = fit_scan(cfg)
    t = out["test"]
    rate = f", {out['scenes_per_s']:.0f} scenes/s" if out.get("scenes_per_s") else ""
    table = Table(
        title=f"one-pass detector: {out['params']:,} parameters, "
        f"{out['macs_per_scan'] / 1e6:.1f} M MACs per scan, {out['steps']} steps, "
        f"{out['scenes_seen']:,} scenes seen{rate}, {out['precision']} ({out['checkpoint']})"
    )
    for col in ("test scenes", "objects", "recall", "precision", "eq. (1) of found (m)", "objectness BCE"):
        table.add_column(col, justify="right")
    table.add_row(
        f"{out['n_scenes']['test']:,}",
        f"{int(t['objects']):,}",
        f"{t['recall']:.3f}",
        f"{t['precision']:.3f}",
        f"{t['loss']:.4f}",
        f"{t['objectness']:.4f}",
    )
    Console(stderr=True).print(table)


if __name__ == "__main__":
    main()
