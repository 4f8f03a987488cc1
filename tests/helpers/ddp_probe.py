"""Two-rank DDP on CPU (gloo) with the project's Trainer and module: each rank writes the
indices of its first training batch and, rank 0, the weights before and the averaged gradient
of the first step. Run as a script (Lightning's ddp re-launches it per rank):

    python tests/helpers/ddp_probe.py DATA OUT
"""

import sys
from pathlib import Path

import lightning as L
import numpy as np
import torch
from hydra import compose, initialize_config_dir

from ellipsemap.compose import conf_dir
from ellipsemap.learn.fit import build_datamodule, build_trainer, validate_train
from ellipsemap.learn.module import EllipseModule


class Probe(L.Callback):
    def __init__(self, out: Path):
        self.out = out

    def on_train_batch_start(self, trainer, module, batch, batch_idx):
        if trainer.global_step == 0:
            np.save(self.out / f"batch_rank{trainer.global_rank}.npy", batch[1].numpy())
            if trainer.global_rank == 0:
                torch.save(module.state_dict(), self.out / "weights0.pt")

    def on_before_optimizer_step(self, trainer, module, optimizer):
        if trainer.global_step == 0 and trainer.global_rank == 0:
            torch.save(
                {n: p.grad.detach().clone() for n, p in module.named_parameters()}, self.out / "grad0.pt"
            )


def main(data: str, out: str):
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    with initialize_config_dir(str(conf_dir()), version_base=None):
        cfg = compose(
            "config",
            overrides=[
                "profile=smoke",
                "model.name=vgg",
                f"paths.data={data}",
                "train.strategy=ddp",
                "train.devices=2",
                "train.accelerator=cpu",
                "train.max_epochs=-1",
                "train.max_steps=1",
            ],
        )
    t = validate_train(cfg)
    L.seed_everything(0)
    dm = build_datamodule(cfg, t)
    dm.setup("fit")
    from omegaconf import OmegaConf

    module = EllipseModule(
        model=OmegaConf.to_container(cfg.model, resolve=True), train=t, normalization=dm.normalization
    )
    trainer = build_trainer(
        t,
        out_dir,
        callbacks=[Probe(out_dir)],
        logger=False,
        enable_checkpointing=False,
        num_sanity_val_steps=0,
        limit_val_batches=0,
    )
    trainer.fit(module, datamodule=dm)


if __name__ == "__main__":
    main(*sys.argv[1:3])
