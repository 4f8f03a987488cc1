"""Training of the one-pass detector on the multi-object scenes, with Lightning.

The same machinery as the per-segment nets (:mod:`ellipsemap.learn.fit`): the Trainer from the
``train`` config's hardware, precision (``auto`` by the machine), logging and progress keys;
the budget-aware lr schedule; checkpoints that resume a killed run of the same config; the
budget watch. The recipe and the budget are the ``scan_net`` config group's.

Batches are whole scenes: raw ranges (NaN = miss), the owner of every beam and the objects.
Val and test report the objective's terms and the per-object eq. (1) of the grouped
detections (:mod:`ellipsemap.grouping`) matched to the labels, with recall and
precision, on the first ``n_val`` / ``n_test`` scenes.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

import lightning as L
import numpy as np
import torch
from omegaconf import OmegaConf
from torch.utils.data import DataLoader, Dataset

from ellipsemap.compose import ConfigError
from ellipsemap.data.scenes import read_scene_card, read_scenes
from ellipsemap.data.store import atomic_write_json
from ellipsemap.grouping import GroupingConfig
from ellipsemap.learn.budget import BudgetWatch
from ellipsemap.learn.datamodule import EpochBatchSampler
from ellipsemap.learn.fit import build_trainer, quiet_lightning, resume_point
from ellipsemap.learn.precision import choose_precision
from ellipsemap.learn.scan_loss import scan_objective
from ellipsemap.learn.scan_net import ScanNet, build_scan_net, macs_of
from ellipsemap.learn.schedule import adam_on_budget
from ellipsemap.sensor import LidarGeometry

log = logging.getLogger("ellipsemap.train_scan")

NET = "scan"
EVALUATION_KEYS = ("grouping", "eval_batch_size", "n_val", "n_test")
HARDWARE_KEYS = (
    "accelerator",
    "devices",
    "strategy",
    "num_nodes",
    "threads",
    "progress_bar",
    "log_every_steps",
)


class SceneBatches(Dataset):
    """``dataset[indices] -> (ranges, owner, objects)`` tensors of whole scenes."""

    def __init__(self, scenes):
        self.ranges = torch.from_numpy(np.ascontiguousarray(scenes.ranges, np.float32))
        self.owner = torch.from_numpy(np.ascontiguousarray(scenes.owner, np.int8))  # long per batch
        self.objects = torch.from_numpy(np.nan_to_num(scenes.objects.astype(np.float32)))

    def __len__(self):
        return len(self.ranges)

    def __getitem__(self, idx):
        idx = torch.as_tensor(idx)
        return self.ranges[idx], self.owner[idx], self.objects[idx]


class SceneDataModule(L.LightningDataModule):
    def __init__(self, root, batch_size, eval_batch_size, epoch_scenes, n_train, n_val, n_test, seed):
        super().__init__()
        self.root, self.batch_size, self.eval_batch_size = root, int(batch_size), int(eval_batch_size)
        self.epoch_scenes, self.seed = epoch_scenes, int(seed)
        self.limits = {"train": n_train, "val": n_val, "test": n_test}
        self.data: dict = {}

    def setup(self, stage=None):
        if not self.data:
            for split, limit in self.limits.items():
                scenes = read_scenes(self.root, split, limit=limit)
                if len(scenes) == 0:
                    raise ConfigError(f"the {split} split of {self.root} is empty")
                self.data[split] = scenes

    def _loader(self, split, batch_size, shuffle):
        trainer = getattr(self, "trainer", None)
        rank, world = (trainer.global_rank, trainer.world_size) if trainer is not None else (0, 1)
        scenes = self.data[split]
        sampler = EpochBatchSampler(
            len(scenes),
            batch_size,
            shuffle=shuffle,
            drop_last=shuffle,
            epoch_scans=min(self.epoch_scenes, len(scenes)) if shuffle and self.epoch_scenes else None,
            seed=self.seed,
            rank=rank,
            world_size=world,
        )
        return DataLoader(SceneBatches(scenes), sampler=sampler, batch_size=None)

    def train_dataloader(self):
        return self._loader("train", self.batch_size, True)

    def val_dataloader(self):
        return self._loader("val", self.eval_batch_size, False)

    def test_dataloader(self):
        return self._loader("test", self.eval_batch_size, False)


class ScanModule(L.LightningModule):
    """The net, Adam with the budget's lr schedule, :func:`scan_objective`, and the metrics."""

    def __init__(self, geometry: dict, recipe: dict, fingerprint: str = ""):
        super().__init__()
        self.save_hyperparameters()
        self.net = build_scan_net(LidarGeometry(**geometry), recipe["net"])
        self.recipe = recipe
        self.grouping = GroupingConfig.from_dict(recipe["grouping"])
        self._eval: list = []

    @property
    def n_params(self) -> int:
        return sum(p.numel() for p in self.net.parameters() if p.requires_grad)

    def forward(self, ranges):
        return self.net(ranges)

    def _objective(self, batch, out=None):
        ranges, owner, objects = batch
        logit, ellipse = self.net(ranges) if out is None else out
        hit = torch.isfinite(ranges) & (ranges > 0)
        loss = self.recipe["loss"]
        return scan_objective(
            logit,
            ellipse,
            hit,
            owner.long(),
            objects,
            loss["objectness"],
            loss["aux_radii"],
            loss["objectness_objects"],
        )

    def training_step(self, batch, batch_idx):
        total, terms = self._objective(batch)
        n = len(batch[0])
        self.log("train/objective", total, prog_bar=True, batch_size=n)
        for k, v in terms.items():
            self.log(f"train/{k}", v, batch_size=n)
        return total

    def configure_optimizers(self):
        r = self.recipe
        return adam_on_budget(self, self.net.parameters(), r["lr"], r["weight_decay"], r["schedule"])

    def _evaluate(self, batch, prefix):
        from ellipsemap.evaluation.scenes import match_scene  # numpy; the grouping's scoring

        ranges, owner, objects = batch
        logit, ellipse = self.net(ranges)
        total, terms = self._objective(batch, (logit, ellipse))
        n = len(ranges)
        self.log(f"{prefix}/objective", total, batch_size=n, sync_dist=True)
        for k, v in terms.items():
            self.log(f"{prefix}/{k}", v, batch_size=n, sync_dist=True)
        prob = torch.sigmoid(logit.float()).cpu().numpy()
        ellipse = ellipse.float().cpu().numpy()
        r, obj = ranges.cpu().numpy(), objects.cpu().numpy()
        own = owner.cpu().numpy()
        for i in range(n):
            self._eval.append(match_scene(prob[i], ellipse[i], r[i], own[i], obj[i], self.grouping))

    def _epoch_metrics(self, prefix):
        from ellipsemap.evaluation.scenes import rates, tally

        counts = torch.as_tensor(tally(self._eval), dtype=torch.float64, device=self.device)
        self._eval = []
        gathered = self.all_gather(counts)  # (world, 5) under DDP: the metrics of the pooled counts
        m = rates((gathered.reshape(-1, 5).sum(0) if gathered.ndim > 1 else gathered).cpu().numpy())
        for k in ("loss", "recall", "precision", "objects"):
            self.log(f"{prefix}/{k}", float(m[k]), rank_zero_only=False)

    def validation_step(self, batch, batch_idx):
        self._evaluate(batch, "val")

    def on_validation_epoch_end(self):
        self._epoch_metrics("val")

    def test_step(self, batch, batch_idx):
        self._evaluate(batch, "test")

    def on_test_epoch_end(self):
        self._epoch_metrics("test")


def recipe_of(cfg) -> dict:
    """The ``scan_net`` node as a plain dict, checked: every key is needed, none has a default."""
    r = OmegaConf.to_container(cfg.scan_net, resolve=True)
    need = (
        "net",
        "loss",
        "grouping",
        "batch_size",
        "eval_batch_size",
        "lr",
        "weight_decay",
        "schedule",
        "max_time",
        "max_samples",
        "max_epochs",
        "epoch_scenes",
        "n_train",
        "n_val",
        "n_test",
    )
    missing = [k for k in need if k not in r]
    if missing:
        raise ConfigError(f"scan_net.{', scan_net.'.join(missing)} missing (conf/scan_net/default.yaml)")
    for key in ("batch_size", "eval_batch_size", "epoch_scenes"):
        if not (isinstance(r[key], int) and r[key] > 0):
            raise ConfigError(f"scan_net.{key}={r[key]!r} must be a positive integer")
    if r["epoch_scenes"] < r["batch_size"]:
        raise ConfigError(
            f"scan_net.epoch_scenes={r['epoch_scenes']} < scan_net.batch_size={r['batch_size']}: an epoch "
            "would have no step"
        )
    if not r["max_time"] and not r["max_samples"] and r["max_epochs"] in (-1, None):
        raise ConfigError(
            "scan_net has no budget (max_time, max_samples and max_epochs all unlimited): set one, e.g. "
            "scan_net.max_time=15 (minutes) or scan_net.max_samples=1000000 (scenes)"
        )
    if not (isinstance(r["lr"], (int, float)) and r["lr"] > 0):
        raise ConfigError(f"scan_net.lr={r['lr']!r} must be a number > 0")
    try:
        GroupingConfig.from_dict(r["grouping"])
    except (TypeError, ValueError) as err:
        raise ConfigError(f"scan_net.grouping: {err}") from None
    return r


def trainer_config(cfg, recipe: dict, precision: str) -> dict:
    """The dict :func:`ellipsemap.learn.fit.build_trainer` reads: the hardware from ``train``,
    the budget from ``scan_net``."""
    t = OmegaConf.to_container(cfg.train, resolve=True)
    out = {k: t[k] for k in HARDWARE_KEYS}
    out.update(
        precision=precision,
        max_epochs=recipe["max_epochs"],
        max_steps=-1,
        max_time=recipe["max_time"],
        max_samples=recipe["max_samples"],
        batch_size=recipe["batch_size"],
    )
    return out


def fit_scan(cfg) -> dict:
    """Train the one-pass detector on ``cfg.paths.scenes``; writes ``models/scan/`` and
    ``metrics/train_scan.json``, returns the metrics."""
    from lightning.pytorch.callbacks import ModelCheckpoint

    recipe = recipe_of(cfg)
    choice = choose_precision(str(cfg.train.precision), str(cfg.train.accelerator))
    t = trainer_config(cfg, recipe, choice.precision)
    quiet_lightning()
    if t["threads"]:
        torch.set_num_threads(int(t["threads"]))
    try:
        card = read_scene_card(cfg.paths.scenes)
    except FileNotFoundError as err:
        raise ConfigError(str(err)) from None
    geometry = card["sensor"]["geometry"]
    # what makes the weights: not the grouping, the evaluation sizes or how the run is shown
    trained = {k: v for k, v in recipe.items() if k not in EVALUATION_KEYS}
    shown = {k: v for k, v in t.items() if k not in ("progress_bar", "log_every_steps", "threads")}
    blob = {"recipe": trained, "t": shown, "seed": int(cfg.seed), "data": card["checksum"]}
    fp = hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()[:16]
    out_dir = Path(cfg.paths.models) / NET
    metrics_path = Path(cfg.paths.metrics) / f"train_{NET}.json"
    from lightning.pytorch.utilities import rank_zero_only

    zero = rank_zero_only.rank == 0  # from the launcher's environment, before the Trainer exists
    ckpt_path, _ = resume_point(out_dir, fp, bool(cfg.train.resume), clean=zero, extra=(metrics_path,))
    out_dir.mkdir(parents=True, exist_ok=True)

    L.seed_everything(int(cfg.seed), workers=True)
    dm = SceneDataModule(
        cfg.paths.scenes,
        recipe["batch_size"],
        recipe["eval_batch_size"],
        recipe["epoch_scenes"],
        recipe["n_train"],
        recipe["n_val"],
        recipe["n_test"],
        int(cfg.seed),
    )
    dm.setup()
    module = ScanModule(geometry, recipe, fp)
    best = ModelCheckpoint(
        dirpath=out_dir,
        filename="best",
        monitor="val/objective",
        mode="min",
        save_top_k=1,
        enable_version_counter=False,
        auto_insert_metric_name=False,
    )
    last = ModelCheckpoint(
        dirpath=out_dir, filename="last", save_top_k=0, save_last=True, enable_version_counter=False
    )
    watch = BudgetWatch(NET, recipe["batch_size"], recipe["max_time"], None, 0.5, None)
    trainer = build_trainer(t, out_dir, callbacks=[best, last, watch])
    log.info(
        "training the one-pass detector (%d parameters) on %d scenes of %s; %s (%s), batch %d, lr %g",
        module.n_params,
        len(dm.data["train"]),
        cfg.paths.scenes,
        choice.precision,
        choice.reason,
        recipe["batch_size"],
        recipe["lr"],
    )
    trainer.fit(module, datamodule=dm, ckpt_path=ckpt_path)
    best_path = best.best_model_path if best.best_model_path and Path(best.best_model_path).exists() else None
    results = trainer.test(module, datamodule=dm, ckpt_path=best_path, verbose=False)
    test = {k.split("/", 1)[1]: float(v) for k, v in results[0].items()}
    seen = int(trainer.global_step) * recipe["batch_size"] * int(trainer.world_size)
    out = {
        "net": NET,
        "params": module.n_params,
        "macs_per_scan": macs_of(module.net),
        "test": test,
        "n_scenes": {k: len(v) for k, v in dm.data.items()},
        "steps": int(trainer.global_step),
        "scenes_seen": seen,
        "scenes_per_s": round(watch.samples_per_s, 1) if watch.samples_per_s else None,
        "precision": choice.precision,
        "precision_reason": choice.reason,
        "checkpoint": "best.ckpt" if best_path else "last weights (no validation yet)",
        "fingerprint": fp,
    }
    if trainer.is_global_zero:
        metrics_path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(metrics_path, out)
    return out


def load_scan_net(checkpoint, map_location="cpu") -> ScanNet:
    """The trained net of a checkpoint, in eval mode (the net alone: its recipe's ``net`` node and
    the weights; the grouping is the export's)."""
    ckpt = torch.load(checkpoint, map_location=map_location, weights_only=False)
    hp = ckpt["hyper_parameters"]
    net = build_scan_net(LidarGeometry(**hp["geometry"]), hp["recipe"]["net"])
    net.load_state_dict({k[4:]: v for k, v in ckpt["state_dict"].items() if k.startswith("net.")})
    return net.eval()
