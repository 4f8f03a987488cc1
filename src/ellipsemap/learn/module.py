"""The LightningModule: one of the paper's nets behind its input normaliser, Adam, the
budget-aware lr schedule, the training objective and the paper's metrics.

``self.net`` is ``nn.Sequential(Normalizer(lo, hi), EllipseNet)``: raw ranges in metres (NaN or 0
for misses) in, ``[tx, ty, psi, rx, ry]`` out, the graph that is exported and shipped.
Every number comes from the config dicts given to ``__init__`` (saved as hyperparameters, so
``EllipseModule.load_from_checkpoint(path)`` rebuilds the same module).

Metrics (val, and the final evaluation of train subsample / val / test), on predictions in
canonical form (``rx >= ry``, psi wrapped to ``[-pi/2, pi/2)``): ``loss`` = eq. (1), the paper's
number; ``loss_symmetric`` = eq. (1) up to psi + pi; ``mse`` and ``mae`` over the five outputs.
Training logs the objective and the same eq. (1) / symmetric losses on its own batches.
"""

from __future__ import annotations

import logging

import hydra.utils
import lightning as L
import torch
from torch import nn

from ellipsemap.learn.datamodule import EVAL_SPLITS
from ellipsemap.learn.loss import ellipse_metrics, objective
from ellipsemap.learn.models import EllipseNet, count_parameters, fold_batchnorm, with_normalizer
from ellipsemap.learn.normalization import MODEL_KEYS, RELATIVE
from ellipsemap.learn.schedule import adam_on_budget

METRICS = ("loss", "loss_symmetric", "mse", "mae")

log = logging.getLogger("ellipsemap.train")


def build_net(model: dict) -> EllipseNet:
    """The net of a ``model`` config (``conf/model/cnn.yaml``: ``name`` picks it) through
    ``hydra.utils.instantiate``, less the input keys (``normalization.MODEL_KEYS``): those are the
    normaliser's, built from the fitted normalisation."""
    return hydra.utils.instantiate(
        {k: v for k, v in dict(model).items() if k not in MODEL_KEYS}, _convert_="all"
    )


class EllipseModule(L.LightningModule):
    """See the module docstring. ``model``, ``train``: the ``cfg.model`` and ``cfg.train`` dicts;
    ``normalization``: the fitted dict of :mod:`ellipsemap.learn.normalization`;
    ``fingerprint``: the run's identity (resume only continues a run with the same one)."""

    def __init__(self, model: dict, train: dict, normalization: dict, fingerprint: str = ""):
        super().__init__()
        self.save_hyperparameters()
        self.net = with_normalizer(
            build_net(model),
            normalization["lo"],
            normalization["hi"],
            normalization.get("miss_value", 0.0),
            normalization["kind"] in RELATIVE,
            normalization["kind"] == "scaled",
        )
        self.loss_name = train["loss"]
        self.aux_radii = float(train["aux"]["radii"])
        self.aux_orientation = float(train["aux"]["orientation"])
        self.__dict__["_compiled_net"] = None  # kept out of the submodules: checkpoints hold self.net
        self._compile_pending = False

    # --- torch.compile ------------------------------------------------------------------------
    def compile_training(self) -> None:
        """Training steps through ``torch.compile(self.net)`` (same parameters, same checkpoint);
        evaluation stays eager (its batch sizes vary). Where the compiler cannot run (no C++
        compiler for Inductor on a CPU, an unsupported platform), the first step says so and the
        run goes on eagerly."""
        self.__dict__["_compiled_net"] = torch.compile(self.net, dynamic=False)
        self._compile_pending = True

    @property
    def compiled(self) -> bool:
        return self.__dict__["_compiled_net"] is not None

    def _train_forward(self, x):
        fast = self.__dict__["_compiled_net"]
        if fast is None:
            return self.net(x)
        if not self._compile_pending:
            return fast(x)
        try:  # the first call compiles: a failure here leaves nothing half-done (no backward yet)
            pred = fast(x)
        except Exception as err:  # noqa: BLE001  (Inductor raises many kinds; any of them means eager)
            log.warning(
                "torch.compile failed (%s: %s); training eagerly (train.compile=false silences this)",
                type(err).__name__,
                str(err).splitlines()[0][:200],
            )
            self.__dict__["_compiled_net"] = None
            pred = self.net(x)
        self._compile_pending = False
        return pred

    @property
    def ellipse_net(self) -> EllipseNet:
        return self.net[1]

    @property
    def n_params(self) -> int:
        """Parameters of the net as shipped (batch norm folded into the convolutions)."""
        folded = sum(
            p.numel()
            for m in self.net.modules()
            if isinstance(m, nn.BatchNorm1d)
            for p in m.parameters()
            if p.requires_grad
        )
        return count_parameters(self.net) - folded

    def forward(self, ranges):
        return self.net(ranges)

    # --- training -----------------------------------------------------------------------------
    def training_step(self, batch, batch_idx):
        x, y = batch
        pred = self._train_forward(x)
        total, terms = objective(pred, y, self.loss_name, self.aux_radii, self.aux_orientation)
        with torch.no_grad():
            m = ellipse_metrics(pred.detach(), y)
        logged = {
            "train/objective": total.detach(),
            "train/loss": m["loss"].mean(),
            "train/loss_symmetric": m["loss_symmetric"].mean(),
        }
        logged.update({f"train/{k}": v.detach() for k, v in terms.items()})
        self.log_dict(logged, on_step=True, on_epoch=True, batch_size=len(x))
        self.log(
            "lr", self.optimizers().param_groups[0]["lr"], on_step=True, on_epoch=False, batch_size=len(x)
        )
        self.log(
            "loss",
            m["loss"].mean(),
            on_step=True,
            on_epoch=False,
            prog_bar=True,
            logger=False,
            batch_size=len(x),
        )
        return {"loss": total, "metrics": {k.split("/", 1)[1]: v for k, v in logged.items()}, "n": len(x)}

    def configure_optimizers(self):
        t = self.hparams.train
        return adam_on_budget(self, self.net.parameters(), t["lr"], t["weight_decay"], t["schedule"])

    # --- evaluation ---------------------------------------------------------------------------
    def _evaluate(self, batch, prefix, with_objective=False):
        x, y = batch
        pred = self.net(x)
        metrics = {f"{prefix}/{k}": v.mean() for k, v in ellipse_metrics(pred, y).items()}
        if with_objective:
            metrics[f"{prefix}/objective"], _ = objective(
                pred, y, self.loss_name, self.aux_radii, self.aux_orientation
            )
        self.log_dict(
            metrics, on_step=False, on_epoch=True, batch_size=len(x), sync_dist=True, add_dataloader_idx=False
        )
        return metrics

    def validation_step(self, batch, batch_idx):
        metrics = self._evaluate(batch, "val", with_objective=True)
        self.log(
            "val_loss",
            metrics["val/loss"],
            on_step=False,
            on_epoch=True,
            prog_bar=True,
            logger=False,
            batch_size=len(batch[0]),
            sync_dist=True,
        )

    def test_step(self, batch, batch_idx, dataloader_idx=0):
        """The final evaluation: dataloader ``i`` is split ``EVAL_SPLITS[i]``."""
        self._evaluate(batch, f"final/{EVAL_SPLITS[dataloader_idx]}")


def load_trained(checkpoint, map_location="cpu") -> EllipseModule:
    """The module of a training checkpoint, in eval mode, its net the paper's: batch norm (a
    ``model.norm=batch`` run) folded into the convolutions."""
    module = EllipseModule.load_from_checkpoint(checkpoint, map_location=map_location)
    module.eval()
    fold_batchnorm(module.net)
    return module


def load_detector(checkpoint, map_location="cpu") -> nn.Sequential:
    """``nn.Sequential(Normalizer, EllipseNet)`` of a training checkpoint, in eval mode (see
    :func:`load_trained`)."""
    return load_trained(checkpoint, map_location).net
