"""The paper's Fig. 5: both nets' train and val eq. (1) loss per epoch on one PNG (DVC stage ``fig5``).

    python -m ellipsemap.stages.fig5                                # the two train stages' curves
    python -m ellipsemap.stages.fig5 a_curves.csv b_curves.csv --out fig.png

Each CSV is a train stage's per-epoch curve (``metrics/train_<net>_curves.csv``,
:mod:`ellipsemap.learn.curves`); the net's name is read from the file name.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_CSV = ("metrics/train_alexnet_curves.csv", "metrics/train_vgg_curves.csv")
DEFAULT_OUT = "reports/figures/loss_curves.png"


def net_name(path: Path) -> str:
    """``train_vgg_curves.csv`` -> ``vgg``."""
    return path.stem.removeprefix("train_").removesuffix("_curves")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ellipsemap.stages.fig5", description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="*", default=list(DEFAULT_CSV), help="per-epoch curves, one per net")
    ap.add_argument("--out", default=DEFAULT_OUT, help=f"PNG to write (default {DEFAULT_OUT})")
    args = ap.parse_args(argv)
    missing = [p for p in args.csv if not Path(p).is_file()]
    if missing:
        print(f"fig5: no curve at {', '.join(missing)}: run `dvc repro train` first", file=sys.stderr)
        return 2
    from ellipsemap.learn.curves import plot_loss_curves, read_csv  # torch, Lightning: after the quick checks

    curves = {net_name(Path(p)): read_csv(p) for p in args.csv}
    empty = [net for net, rows in curves.items() if not rows]
    if empty:
        print(
            f"fig5: the curve of {', '.join(empty)} has no rows (a training stopped before its first "
            "validation): rerun its train stage",
            file=sys.stderr,
        )
        return 2
    path = plot_loss_curves(curves, args.out, title="Fig. 5: eq. (1) loss per epoch")
    print(f"fig5: {', '.join(f'{n} ({len(r)} epochs)' for n, r in curves.items())} -> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
