"""DVC stage `train@<net>`: train one of the paper's nets on the synthetic dataset.

    python -m ellipsemap.stages.train model.name=vgg train.lr=3e-4
    python -m ellipsemap.stages.train model.name=alexnet profile=smoke paths.data=/tmp/d paths.models=/tmp/m

Writes ``models/<net>/`` (checkpoints, normalization.json, TensorBoard logs),
``metrics/train_<net>.json``, ``metrics/train_<net>_curves.csv`` and
``reports/figures/loss_curves_<net>.png``; resumes from ``models/<net>/last.ckpt`` when it
is from the same config (see ``ellipsemap.learn.fit``).
"""

from __future__ import annotations

from ellipsemap.compose import stage


@stage
def main(cfg):
    from ellipsemap.learn.fit import fit

    fit(cfg)


if __name__ == "__main__":
    main()
