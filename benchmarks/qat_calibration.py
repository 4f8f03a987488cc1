"""The int8 activation ranges swept: which quantile of the per-batch maxima fixes them.

For each net's trained checkpoint (``models/<net>/best.ckpt``) and each ``--quantiles`` value:
the net prepared for quantisation-aware training as the export prepares it
(``export.qat``: weight bits, float first conv), its activation ranges calibrated on
``calibration_batches`` training batches at that quantile (``export.qat.range_quantile``), and its
fake-quantised eq. (1) (the loss of ``export.qat.loss``) on the first ``n_val`` validation scans,
against the float net's. ``--finetune`` then runs the export's fine-tune (``export.qat.steps``)
from each of the quantiles it names and reports the best validation loss it reached.

    python benchmarks/qat_calibration.py --nets alexnet vgg --quantiles 0.5 0.75 0.9 0.98 1 --finetune 0.5 0.9
"""

from __future__ import annotations

import argparse
import copy
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf
from rich.console import Console
from rich.table import Table

from ellipsemap.data import SparseSplit
from ellipsemap.host import describe
from ellipsemap.learn import loss as losses
from ellipsemap.learn import qat
from ellipsemap.learn.int8 import finetune_as_configured
from ellipsemap.learn.module import load_detector


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--nets", nargs="+", default=["alexnet", "vgg"])
    p.add_argument("--quantiles", nargs="+", type=float, default=[0.5, 0.75, 0.9, 0.98, 1.0])
    p.add_argument("--finetune", nargs="*", type=float, default=[], help="quantiles to fine-tune from")
    p.add_argument("--models", default="models")
    p.add_argument("--params", default="params.yaml", help="the composed config (ellipsemap params)")
    args = p.parse_args(argv)

    cfg = OmegaConf.load(args.params)
    q = cfg.export.qat
    loss_fn = losses.OBJECTIVES[q.loss]
    train = SparseSplit.open(cfg.paths.data, "train", limit=int(q.n_train))
    val_split = SparseSplit.open(cfg.paths.data, "val", limit=int(q.n_val))
    val = val_split.gather(np.arange(len(val_split)), fill=np.nan)
    console = Console()
    table = Table(title=f"int8 calibration quantile ({describe()})")
    for col in ("net", "range quantile", "float eq. (1) m", "calibrated m", "fine-tuned best m", "seconds"):
        table.add_column(col, justify="right" if col != "net" else "left")
    for net in args.nets:
        ckpt = Path(args.models) / net / "best.ckpt"
        trained = load_detector(ckpt)
        float_loss = qat._loss_on(trained, val, loss_fn)
        for quantile in args.quantiles:
            t0 = time.perf_counter()
            torch.manual_seed(int(q.seed))
            det = qat.prepare(copy.deepcopy(trained), int(q.weight_bits), bool(q.float_first_conv))
            tuned = "-"
            if quantile in args.finetune:
                run = finetune_as_configured(det, train, loss_fn, q, val, quantile, net)
                calibrated = run["val_loss"][0]
                tuned = f"{run['val_loss'][run['best_step']]:.4f} (step {run['best_step']})"
            else:
                rng = np.random.default_rng(int(q.seed))
                qat.calibrate(det, train, int(q.calibration_batches), int(q.batch_size), rng, quantile)
                calibrated = qat._loss_on(det, val, loss_fn)
            table.add_row(
                net,
                f"{quantile:g}",
                f"{float_loss:.4f}",
                f"{calibrated:.4f}",
                tuned,
                f"{time.perf_counter() - t0:.0f}",
            )
            console.print(f"{net} q={quantile:g}: calibrated {calibrated:.4f} m, fine-tuned {tuned}")
    console.print(table)


if __name__ == "__main__":
    main()
