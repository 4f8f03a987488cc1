"""Training of one net from the composed config: what ``python -m ellipsemap.stages.train`` runs.

Outputs, at fixed paths (``<net>`` = ``cfg.model.name``):
- ``paths.models/<net>/``: ``last.ckpt`` (every epoch, or every ``train.checkpoint_every_steps``),
  ``best.ckpt`` (lowest ``train.monitor``), ``normalization.json``, ``tb/`` (TensorBoard, with
  ``hparams.yaml``);
- ``paths.metrics/train_<net>.json``: ``{"params", "train"|"val"|"test": {"loss",
  "loss_symmetric", "mse", "mae"}, ...}`` of the best checkpoint; ``train`` on a subsample;
- ``paths.metrics/train_<net>_curves.csv``: one row per epoch (DVC plots);
- ``paths.figures/loss_curves_<net>.png``: train and val eq. (1) loss per epoch (Fig. 5).

Resume: when ``last.ckpt`` exists and its run fingerprint (model, train recipe and budget, seed,
dataset checksum) equals this run's, training continues from it (global step, optimiser, lr
schedule, time budget and curves all restored). Otherwise the folder's previous checkpoints and
logs are removed and the run starts afresh: a changed config never continues a stale run.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import shutil
import warnings
from dataclasses import dataclass, fields
from datetime import timedelta
from pathlib import Path

import torch
from omegaconf import OmegaConf
from rich.console import Console
from rich.table import Table

from ellipsemap.compose import ConfigError
from ellipsemap.data.store import atomic_write_json, read_card
from ellipsemap.learn import normalization
from ellipsemap.learn.loss import OBJECTIVES
from ellipsemap.learn.models import FRAMES, HEADS, INITS, MODEL_NAMES, NORMS, PSI_FRAMES
from ellipsemap.learn.normalization import KINDS, MISSES
from ellipsemap.learn.precision import choose_precision
from ellipsemap.learn.schedule import SCHEDULES

log = logging.getLogger("ellipsemap.train")

LAST, BEST = "last.ckpt", "best.ckpt"
PRECISIONS = ("auto", "32-true", "32", "bf16-mixed", "16-mixed", "bf16-true", "64-true")
# Keys of cfg.train that change how a run is executed or reported, not what it learns.
RUNTIME_KEYS = (
    "num_workers",
    "progress_bar",
    "log_every_steps",
    "resume",
    "eval_batch_size",
    "n_eval_train",
    "n_test",
    "checkpoint_every_steps",
    "threads",
    "tuned_samples",
    "budget_warning",
    "reference_loss",
    "compile",
)


# --- config -------------------------------------------------------------------------------------

MODEL_FILE, TRAIN_FILE = "conf/model/cnn.yaml", "conf/train/default.yaml"
# Every key of conf/train/default.yaml (nested ones dotted): validate_train reads them as they are,
# the code holds no default for any (a test checks that this list is the YAML's).
TRAIN_KEYS = (
    "batch_size",
    "lr",
    "weight_decay",
    "gradient_clip_val",
    "schedule.name",
    "schedule.warmup",
    "schedule.div_start",
    "schedule.div_final",
    "loss",
    "aux.radii",
    "aux.orientation",
    "precision",
    "max_epochs",
    "max_steps",
    "max_time",
    "max_samples",
    "tuned_samples",
    "budget_warning",
    "reference_loss",
    "n_train",
    "epoch_scans",
    "n_val",
    "n_test",
    "n_eval_train",
    "eval_batch_size",
    "num_workers",
    "accelerator",
    "devices",
    "strategy",
    "num_nodes",
    "threads",
    "compile",
    "monitor",
    "checkpoint_every_steps",
    "resume",
    "log_every_steps",
    "progress_bar",
)


@dataclass(frozen=True)
class ModelConfig:
    """``cfg.model`` (``conf/model/cnn.yaml``), checked: ``name`` picks the net, the layers' options
    go to :func:`ellipsemap.learn.models.build_model`, the input choices (``normalization``,
    ``miss``, ``relative`` as ``(offset, span)``) to the normalisation fitted on the training scans.
    No field has a default: the YAML is the one source, and a missing key is an error naming it.
    See the YAML for what each one means."""

    name: str
    n_beams: int
    angle_min_deg: float
    angle_increment_deg: float
    head: str
    init: str
    psi_frame: str
    frame: str
    norm: str
    normalization: str
    miss: str
    relative: tuple

    def __post_init__(self):
        for key, allowed in (
            ("name", MODEL_NAMES),
            ("head", HEADS),
            ("init", INITS),
            ("norm", NORMS),
            ("psi_frame", PSI_FRAMES),
            ("frame", FRAMES),
            ("normalization", KINDS),
            ("miss", MISSES),
        ):
            if getattr(self, key) not in allowed:
                raise ConfigError(f"model.{key}={getattr(self, key)!r} must be one of: {', '.join(allowed)}")
        frame, kind = self.frame, self.normalization
        if kind == "relative" and frame not in ("segment", "centred"):
            raise ConfigError(
                f"model.normalization=relative drops the absolute range: use it with model.frame=segment "
                f"or centred, whose anchor gives the position back (got model.frame={frame})"
            )
        if (kind == "scaled") != (frame == "scaled"):
            raise ConfigError(
                f"model.frame=scaled and model.normalization=scaled go together (lengths in units of "
                f"the nearest range, in and out): got model.frame={frame}, model.normalization={kind}"
            )
        if frame != "sensor" and self.psi_frame != "world":
            raise ConfigError(
                f"model.frame={frame} already measures psi from the segment's bearing: "
                "use it with model.psi_frame=world"
            )

    @classmethod
    def from_dict(cls, d) -> "ModelConfig":
        """From ``cfg.model`` (an OmegaConf node or a dict; Hydra's ``_target_`` is not a field)."""
        values = OmegaConf.to_container(OmegaConf.create(dict(d)) if isinstance(d, dict) else d, resolve=True)
        values.pop("_target_", None)
        names = [f.name for f in fields(cls)]
        missing = [k for k in names if k not in values]
        if missing:
            raise ConfigError(
                f"{', '.join('model.' + k for k in missing)} missing: the key(s) belong in "
                f"{MODEL_FILE} (the code holds no default for them)"
            )
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ConfigError(
                f"unknown model key(s) {', '.join('model.' + k for k in unknown)}: "
                f"{MODEL_FILE} has {', '.join(names)}"
            )
        rel = values["relative"]
        if (
            not isinstance(rel, dict)
            or set(rel) != {"offset", "span"}
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in rel.values())
            or not rel["span"] > 0
        ):
            raise ConfigError(
                f"model.relative={rel!r} must be {{offset: number, span: number > 0}} (m, or tenths "
                "of the nearest range when scaled)"
            )
        values["relative"] = (float(rel["offset"]), float(rel["span"]))
        return cls(**values)


def per_net(value, net: str, key: str):
    """``value``, or ``value[net]`` when it is a mapping by net name."""
    if isinstance(value, dict):
        if net not in value:
            raise ConfigError(f"{key} has no entry for net {net!r} (got {sorted(value)})")
        return value[net]
    return value


def _missing(d: dict, keys) -> list:
    """The dotted ``keys`` that ``d`` lacks."""
    out = []
    for key in keys:
        node, *rest = key.split(".")
        if node not in d or (rest and (not isinstance(d[node], dict) or rest[0] not in d[node])):
            out.append(key)
    return out


def _positive_or_null(t, key, *, integer=True):
    v = t[key]
    if v is None:
        return
    ok = isinstance(v, int) if integer else isinstance(v, (int, float))
    if isinstance(v, bool) or not ok or v <= 0:
        raise ConfigError(
            f"train.{key}={v!r} must be null or a positive {'integer' if integer else 'number'}"
        )


def validate_train(cfg) -> dict:
    """The resolved ``cfg.train`` of this net as a plain dict, or a :class:`ConfigError`; ``cfg.model``
    is checked too (:class:`ModelConfig`), and the choices that tie the two."""
    if "model" not in cfg or "train" not in cfg:
        raise ConfigError("the config has no `model` or `train` node (conf/config.yaml defaults)")
    m = ModelConfig.from_dict(cfg.model)  # the model's own checks; what follows is the recipe's
    t = OmegaConf.to_container(cfg.train, resolve=True)
    missing = _missing(t, TRAIN_KEYS)
    if missing:
        raise ConfigError(
            f"{', '.join('train.' + k for k in missing)} missing: the key(s) belong in "
            f"{TRAIN_FILE} (the code holds no default for them)"
        )
    if m.head == "log_shape" and t["loss"] == "eq1":
        raise ConfigError(
            f"model.head=log_shape gives psi in a half turn of its own (about the segment's bearing "
            "in the segment frames), not the labels' canonical range: train it with "
            "train.loss=symmetric (got train.loss="
            f"{t['loss']}), or eq. (1)'s jump at +-90 deg comes back"
        )
    net = m.name
    t["max_time"] = per_net(t["max_time"], net, "train.max_time")
    t["batch_size"] = per_net(t["batch_size"], net, "train.batch_size")
    for key in ("batch_size", "eval_batch_size"):
        v = t[key]
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise ConfigError(f"train.{key}={v!r} must be a positive integer")
    t["tuned_samples"] = per_net(t["tuned_samples"], net, "train.tuned_samples")
    t["compile"] = per_net(t["compile"], net, "train.compile")
    if not isinstance(t["compile"], bool):
        raise ConfigError(
            f"train.compile={t['compile']!r} must be true or false (or one per net: "
            "{alexnet: false, vgg: true})"
        )
    t["max_samples"] = per_net(t["max_samples"], net, "train.max_samples")
    ref = t["reference_loss"]
    t["reference_loss"] = (
        ref if ref is None or "samples" in ref else per_net(ref, net, "train.reference_loss")
    )
    for key in (
        "n_train",
        "epoch_scans",
        "n_val",
        "n_test",
        "n_eval_train",
        "checkpoint_every_steps",
        "threads",
        "max_samples",
        "tuned_samples",
    ):
        _positive_or_null(t, key)
    _positive_or_null(t, "max_time", integer=False)
    clip = t["gradient_clip_val"] = per_net(t["gradient_clip_val"], net, "train.gradient_clip_val")
    if clip is not None and (isinstance(clip, bool) or not isinstance(clip, (int, float)) or not clip > 0):
        raise ConfigError(
            f"train.gradient_clip_val={clip!r} must be a positive number (a norm) or null (no clipping)"
        )
    lr = t["lr"] = per_net(t["lr"], net, "train.lr")
    if isinstance(lr, bool) or not isinstance(lr, (int, float)) or not (lr > 0 and math.isfinite(lr)):
        raise ConfigError(f"train.lr={lr!r} must be a positive number")
    if t["loss"] not in OBJECTIVES:
        raise ConfigError(f"train.loss={t['loss']!r} must be one of: {', '.join(OBJECTIVES)}")
    for key in ("radii", "orientation"):
        w = t["aux"][key]
        if isinstance(w, bool) or not isinstance(w, (int, float)) or w < 0:
            raise ConfigError(f"train.aux.{key}={w!r} must be a number >= 0")
    s = t["schedule"]
    s["warmup"] = per_net(s["warmup"], net, "train.schedule.warmup")
    if s["name"] not in SCHEDULES:
        raise ConfigError(f"train.schedule.name={s['name']!r} must be one of: {', '.join(SCHEDULES)}")
    if not (0.0 <= float(s["warmup"]) < 1.0):
        raise ConfigError(f"train.schedule.warmup={s['warmup']!r} must be in [0, 1)")
    for key in ("div_start", "div_final"):
        if not float(s[key]) > 0:
            raise ConfigError(f"train.schedule.{key}={s[key]!r} must be > 0")
    if str(t["precision"]) not in PRECISIONS:
        raise ConfigError(f"train.precision={t['precision']!r} must be one of: {', '.join(PRECISIONS)}")
    if not 0.0 <= float(t["budget_warning"]) <= 1.0:
        raise ConfigError(
            f"train.budget_warning={t['budget_warning']!r} must be in [0, 1] (the share of "
            "train.tuned_samples below which a time-budgeted run warns; 0 = never)"
        )
    unlimited_steps = t["max_epochs"] in (-1, None) and t["max_steps"] in (-1, None) and not t["max_samples"]
    if unlimited_steps and t["max_time"] is None:
        raise ConfigError(
            "train.max_epochs, train.max_steps, train.max_samples and train.max_time are all "
            "unlimited: set at least one (the lr schedule spans the budget)"
        )
    if t["epoch_scans"] is not None and t["epoch_scans"] < t["batch_size"]:
        raise ConfigError(
            f"train.epoch_scans={t['epoch_scans']} must be >= train.batch_size={t['batch_size']}"
        )
    pb = t["progress_bar"]
    if not isinstance(pb, int) or pb < 0:
        raise ConfigError(
            f"train.progress_bar={pb!r} must be an integer >= 0 (refresh every n steps, 0 = off)"
        )
    if not isinstance(t["num_workers"], int) or t["num_workers"] < 0:
        raise ConfigError(f"train.num_workers={t['num_workers']!r} must be an integer >= 0")
    return t


def fingerprint(model: dict, train: dict, seed: int, dataset_checksum: str) -> str:
    """The identity of a run: what it learns from and how (not how it is run or reported)."""
    recipe = {k: v for k, v in train.items() if k not in RUNTIME_KEYS}
    blob = json.dumps(
        {"model": model, "train": recipe, "seed": seed, "data": dataset_checksum}, sort_keys=True, default=str
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


# --- resume -------------------------------------------------------------------------------------


def checkpoint_info(path) -> tuple[str | None, int | None]:
    """``(fingerprint, global_step)`` of a checkpoint; ``(None, None)`` when it cannot be read."""
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
        return ckpt.get("hyper_parameters", {}).get("fingerprint"), int(ckpt["global_step"])
    except Exception as err:  # a truncated or foreign file: start afresh
        log.warning("cannot read %s (%s)", path, err)
        return None, None


def clean_run(out_dir: Path, extra=()) -> None:
    """Remove what a previous run of this net left (checkpoints, logs, normalisation, curves)."""
    for name in (LAST, BEST, "normalization.json"):
        (out_dir / name).unlink(missing_ok=True)
    shutil.rmtree(out_dir / "tb", ignore_errors=True)
    for path in extra:
        Path(path).unlink(missing_ok=True)


def resume_point(
    out_dir: Path,
    fp: str,
    resume: bool,
    extra=(),
    clean: bool = True,
) -> tuple[str | None, int | None]:
    """``(last.ckpt, its global step)`` to continue from, or ``(None, None)`` after cleaning up
    (``clean``: on global rank 0 only; DDP re-runs the script on the other ranks)."""
    last = out_dir / LAST
    if resume and last.exists():
        found, step = checkpoint_info(last)
        if found == fp:
            return str(last), step
        log.warning(
            "%s is from another config (fingerprint %s, this run %s): starting afresh", last, found, fp
        )
    elif last.exists():
        log.info("train.resume=false: starting afresh")
    if clean:
        clean_run(out_dir, extra)
    return None, None


# --- the run ------------------------------------------------------------------------------------


def build_datamodule(cfg, t: dict):
    """The data of a run: ``t`` the :func:`validate_train` dict, the input choices ``cfg.model``'s."""
    from ellipsemap.learn.datamodule import ScanDataModule  # Lightning: validate_train runs without it

    m = ModelConfig.from_dict(cfg.model)
    return ScanDataModule(
        cfg.paths.data,
        batch_size=t["batch_size"],
        eval_batch_size=t["eval_batch_size"],
        n_train=t["n_train"],
        epoch_scans=t["epoch_scans"],
        n_val=t["n_val"],
        n_test=t["n_test"],
        n_eval_train=t["n_eval_train"],
        normalization=m.normalization,
        miss=m.miss,
        relative=m.relative,
        num_workers=t["num_workers"],
        seed=int(cfg.seed),
    )


def build_trainer(t: dict, out_dir: Path | None, callbacks=(), logger=True, **overrides):
    """Lightning's Trainer from the train config (``overrides`` win, e.g. in the benchmark)."""
    import lightning as L  # seconds to import: the config checks and resume helpers run without it
    from lightning.pytorch.loggers import TensorBoardLogger

    from ellipsemap.learn.budget import max_steps_for

    if t["progress_bar"]:  # TQDM: Rich's bar costs a large share of a CPU step (benchmarks/bench_train.py)
        from lightning.pytorch.callbacks import TQDMProgressBar

        callbacks = [*callbacks, TQDMProgressBar(refresh_rate=int(t["progress_bar"]))]
    if logger is True:
        logger = TensorBoardLogger(save_dir=str(out_dir), name="tb", version="", default_hp_metric=False)
    kwargs = dict(
        accelerator=t["accelerator"],
        devices=t["devices"],
        strategy=t["strategy"],
        num_nodes=int(t["num_nodes"]),
        precision=t["precision"],
        max_epochs=t["max_epochs"],
        max_steps=t["max_steps"],
        max_time=timedelta(minutes=t["max_time"]) if t["max_time"] else None,
        logger=logger,
        callbacks=list(callbacks),
        log_every_n_steps=t["log_every_steps"],
        enable_progress_bar=bool(t["progress_bar"]),
        use_distributed_sampler=False,
        default_root_dir=str(out_dir) if out_dir else None,
    )
    kwargs.update(overrides)
    trainer = L.Trainer(**kwargs)
    cap = max_steps_for(t["max_samples"], t["batch_size"], trainer.world_size)
    if cap is not None and "max_steps" not in overrides:  # the sample budget: same scans on any machine
        limit = trainer.fit_loop.epoch_loop.max_steps
        trainer.fit_loop.epoch_loop.max_steps = cap if limit in (-1, None) else min(limit, cap)
    return trainer


class _DropTips(logging.Filter):
    def filter(self, record):
        return "Tip:" not in record.getMessage()


def quiet_lightning() -> None:
    """Lightning's messages once, through the stage's logging (Hydra's), without advertising;
    and none of the warnings that do not apply here: a batch is one vectorised gather (workers
    do not help), the models folder is ours and fixed (it is meant to exist)."""
    import lightning  # noqa: F401  (adds its own handler to the `lightning` logger)

    root, light = logging.getLogger(), logging.getLogger("lightning")
    if root.handlers:
        for handler in list(light.handlers):
            light.removeHandler(handler)
        light.propagate = True
    for name in ("lightning.pytorch.utilities.rank_zero", "lightning.fabric.utilities.rank_zero"):
        logging.getLogger(name).addFilter(_DropTips())
    for message in (
        ".*does not have many workers.*",
        ".*log_every_n_steps.*",
        ".*Checkpoint directory .* exists and is not empty.*",
        ".*isinstance.treespec, LeafSpec.*",
        ".*not supported by the model summary.*",
    ):
        warnings.filterwarnings("ignore", message=message)


def fit(cfg) -> dict:
    """Train ``cfg.model`` on ``cfg.paths.data`` with ``cfg.train``; returns the metrics dict."""
    t = validate_train(cfg)
    model = OmegaConf.to_container(cfg.model, resolve=True)
    net = model["name"]
    choice = choose_precision(t["precision"], t["accelerator"])
    t["precision"] = choice.precision  # resolved before the fingerprint: the run is what it ran as

    import lightning as L  # seconds to import, as in build_trainer
    from lightning.pytorch.callbacks import ModelCheckpoint

    from ellipsemap.learn.budget import BudgetWatch
    from ellipsemap.learn.curves import EpochCurves, plot_loss_curves, read_csv, write_csv
    from ellipsemap.learn.module import EllipseModule

    quiet_lightning()
    if t["threads"]:
        torch.set_num_threads(t["threads"])
    try:
        card = read_card(cfg.paths.data)
    except FileNotFoundError as err:
        raise ConfigError(str(err)) from None
    n_beams_data = card["sensor"]["geometry"]["n_beams"]
    if model["n_beams"] != n_beams_data:
        raise ConfigError(
            f"model.n_beams={model['n_beams']} but the dataset at {cfg.paths.data} has {n_beams_data} beams"
        )

    out_dir = Path(cfg.paths.models) / net
    metrics_path = Path(cfg.paths.metrics) / f"train_{net}.json"
    curves_path = Path(cfg.paths.metrics) / f"train_{net}_curves.csv"
    figure_path = Path(cfg.paths.figures) / f"loss_curves_{net}.png"
    fp = fingerprint(model, t, int(cfg.seed), card["checksum"])
    out_dir.mkdir(parents=True, exist_ok=True)
    from lightning.pytorch.utilities import rank_zero_only

    zero = rank_zero_only.rank == 0  # from the launcher's environment, before the Trainer exists
    ckpt_path, resumed_from = resume_point(
        out_dir, fp, bool(t["resume"]), clean=zero, extra=(metrics_path, curves_path, figure_path)
    )

    L.seed_everything(int(cfg.seed), workers=True)
    dm = build_datamodule(cfg, t)
    dm.setup("fit")
    norm = dm.normalization
    if zero:
        normalization.save(norm, out_dir)
    module = EllipseModule(model=model, train=t, normalization=norm, fingerprint=fp)
    if t["compile"]:
        module.compile_training()
    if ckpt_path:
        log.info("resuming %s from %s (step %d)", net, ckpt_path, resumed_from)
    elif zero:
        write_csv(curves_path, [])

    best = ModelCheckpoint(
        dirpath=out_dir,
        filename="best",
        monitor=t["monitor"],
        mode="min",
        save_top_k=1,
        save_last=False,
        enable_version_counter=False,
        auto_insert_metric_name=False,
    )
    last = ModelCheckpoint(
        dirpath=out_dir,
        filename="last",
        save_top_k=0,
        save_last=True,
        enable_version_counter=False,
        every_n_train_steps=t["checkpoint_every_steps"],
    )
    curves = EpochCurves(curves_path)
    watch = BudgetWatch(
        net,
        t["batch_size"],
        t["max_time"],
        t["tuned_samples"],
        float(t["budget_warning"]),
        t["reference_loss"],
    )
    trainer = build_trainer(
        t,
        out_dir,
        callbacks=[best, last, curves, watch],
        gradient_clip_val=t["gradient_clip_val"],
        gradient_clip_algorithm="norm",
    )
    log.info(
        "training %s (%d parameters) on %d scans of %s; %s (%s), batch %d, lr %g (%s), loss %s; budget: %s",
        net,
        module.n_params,
        len(dm.splits["train"]),
        cfg.paths.data,
        t["precision"],
        choice.reason,
        t["batch_size"],
        t["lr"],
        t["schedule"]["name"],
        t["loss"],
        _budget(t),
    )
    trainer.fit(module, datamodule=dm, ckpt_path=ckpt_path)

    best_path = best.best_model_path if best.best_model_path and Path(best.best_model_path).exists() else None
    results = trainer.test(module, datamodule=dm, ckpt_path=best_path, verbose=False)
    out = {"params": module.n_params, **_final_metrics(results)}
    sizes = dm.eval_sizes()
    per_epoch = len(dm.train_dataloader())  # batches per epoch on this rank
    out.update(
        {
            "n_scans": sizes,
            "train_subsample": f"train metrics on the first {sizes['train']} of the "
            f"{len(dm.splits['train'])} training scans",
            "checkpoint": "best.ckpt" if best_path else "last weights (no validation yet)",
            "net": net,
            "steps": int(trainer.global_step),
            "epochs": round(trainer.global_step / per_epoch, 3),
            "train_seconds": round(curves.seconds(), 1),
            "samples_seen": int(trainer.global_step) * t["batch_size"] * int(trainer.world_size),
            "samples_per_s": _rate(
                watch, trainer.global_step * t["batch_size"] * int(trainer.world_size), curves.seconds()
            ),
            "precision": choice.precision,
            "precision_reason": choice.reason,
            "compiled": module.compiled,
            "world_size": int(trainer.world_size),
            "budget_warning": watch.warned,
            "resumed_from_step": resumed_from,
            "fingerprint": fp,
        }
    )
    if trainer.is_global_zero:
        metrics_path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(metrics_path, out)
        rows = read_csv(curves_path) if curves_path.exists() else []
        plot_loss_curves({net: rows}, figure_path, title=f"{net}: eq. (1) loss per epoch (Fig. 5)")
        _summary(out, metrics_path, out_dir)
    return out


def _rate(watch, samples: int, seconds: float) -> float | None:
    """Scans per second in training steps: the watch's timing, else over the whole run (short runs)."""
    rate = watch.samples_per_s or (samples / seconds if seconds > 0 else None)
    return round(rate, 1) if rate else None


def _final_metrics(results) -> dict:
    """``{split: {metric: value}}`` from ``trainer.test``'s list of dicts (one per dataloader)."""
    from ellipsemap.learn.datamodule import EVAL_SPLITS  # Lightning, as in build_trainer
    from ellipsemap.learn.module import METRICS

    merged = {k: float(v) for r in results for k, v in r.items()}
    return {split: {m: merged[f"final/{split}/{m}"] for m in METRICS} for split in EVAL_SPLITS}


def _budget(t):
    parts = []
    if t["max_time"]:
        parts.append(f"{t['max_time']:g} min")
    if t["max_epochs"] not in (-1, None):
        parts.append(f"{t['max_epochs']} epochs")
    if t["max_steps"] not in (-1, None):
        parts.append(f"{t['max_steps']} steps")
    if t["max_samples"]:
        parts.append(f"{t['max_samples']:,} scans")
    return ", ".join(parts) + (f", epochs of {t['epoch_scans']} scans" if t["epoch_scans"] else "")


def _summary(out: dict, metrics_path: Path, out_dir: Path) -> None:
    rate = f", {out['samples_per_s']:.0f} scans/s" if out.get("samples_per_s") else ""
    table = Table(
        title=f"{out['net']}: {out['params']:,} parameters, {out['epochs']:g} epochs, "
        f"{out['steps']} steps, {out['samples_seen']:,} scans seen{rate}, "
        f"{out['train_seconds']:.0f} s, {out['precision']} ({out['checkpoint']})"
    )
    for col in ("split", "scans", "eq. (1) loss (m)", "symmetric (m)", "MSE", "MAE"):
        table.add_column(col, justify="right")
    for split in ("train", "val", "test"):
        m = out[split]
        table.add_row(
            split,
            f"{out['n_scans'][split]:,}",
            f"{m['loss']:.5f}",
            f"{m['loss_symmetric']:.5f}",
            f"{m['mse']:.5f}",
            f"{m['mae']:.5f}",
        )
    console = Console(stderr=True)
    console.print(table)
    console.print(f"precision: {out['precision_reason']}")
    if out.get("budget_warning"):
        console.print(f"[yellow]warning:[/] {out['budget_warning']}", highlight=False, soft_wrap=True)
    console.print(
        f"metrics: {metrics_path}   model: {out_dir}/   resumed from step: {out['resumed_from_step']}"
    )
