"""Training throughput through the real DataModule + LightningModule + Trainer, beside a bare
torch loop on the same batches, same net, batch size, precision and objective, in the same run.

    .venv/bin/python benchmarks/bench_train.py                    # both nets, the laptop config
    .venv/bin/python benchmarks/bench_train.py --nets vgg --steps 40 --data /tmp/d

The Lightning side is the training run minus validation and checkpoints: the real config
(profile, batch size, precision, lr schedule over the time budget, logging to TensorBoard, the
progress bar, torch.compile where the profile sets train.compile), batches gathered from the
sparse dataset as training does. The bare loop (compiled too where train.compile is set) runs on
the same batches gathered beforehand (so the data path counts against Lightning). Rounds
alternate bare / Lightning; each gives samples/s of its median step and of its mean step, and
the best round of each is kept (the machine is shared: the median and the best resist other
users' bursts; the mean also counts Lightning's periodic work). Prints samples/s and the ratio
Lightning / bare (the target is >= 90 %).
A script, not a test.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import lightning as L
import torch
from hydra import compose, initialize_config_dir

from ellipsemap.compose import conf_dir
from ellipsemap.learn.fit import build_datamodule, build_trainer, quiet_lightning, validate_train
from ellipsemap.learn.loss import objective
from ellipsemap.learn.module import EllipseModule
from ellipsemap.learn.precision import choose_precision


class StepTimer(L.Callback):
    """Duration of each training step after ``warmup`` (batch end to batch end: fetch + step)."""

    def __init__(self, warmup):
        self.warmup, self.last, self.durations = warmup, None, []

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        _sync()
        now = time.perf_counter()
        if trainer.global_step > self.warmup:
            self.durations.append(now - self.last)
        self.last = now


def rate(batch_size, durations):
    """Samples/s ``(of the median step, over all steps)``: the median resists other users'
    bursts on a shared machine but hides periodic work (logging, the progress bar); the mean
    counts it."""
    return batch_size / statistics.median(durations), batch_size / statistics.mean(durations)


def _sync():
    if torch.cuda.is_available():
        torch.cuda.synchronize()


def lightning_run(cfg, t, dm, warmup, steps, tmp):
    L.seed_everything(int(cfg.seed), verbose=False)
    module = EllipseModule(model=dict(cfg.model), train=t, normalization=dm.normalization)
    if t["compile"]:
        module.compile_training()
    timer = StepTimer(warmup)
    trainer = build_trainer(
        t,
        Path(tmp),
        callbacks=[timer],
        max_steps=warmup + steps,
        max_epochs=-1,
        limit_val_batches=0,
        num_sanity_val_steps=0,
        enable_checkpointing=False,
        enable_model_summary=False,
    )
    trainer.fit(module, datamodule=dm)
    return rate(t["batch_size"], timer.durations)


def bare_run(cfg, t, dm, batches, warmup, steps):
    L.seed_everything(int(cfg.seed), verbose=False)
    device = "cuda" if torch.cuda.is_available() and t["accelerator"] != "cpu" else "cpu"
    net = EllipseModule(model=dict(cfg.model), train=t, normalization=dm.normalization).net.to(device)
    opt = torch.optim.Adam(net.parameters(), lr=t["lr"], weight_decay=t["weight_decay"])
    amp = {"bf16-mixed": torch.bfloat16, "16-mixed": torch.float16}.get(t["precision"])
    ctx = torch.autocast(device, dtype=amp) if amp else contextlib.nullcontext()
    batches = [(x.to(device), y.to(device)) for x, y in batches]
    net.train()
    forward = torch.compile(net, dynamic=False) if t["compile"] else net
    durations, last = [], None
    for i in range(warmup + steps):
        x, y = batches[i % len(batches)]
        opt.zero_grad(set_to_none=True)
        with ctx:
            pred = forward(x)
        loss, _ = objective(pred, y, t["loss"], t["aux"]["radii"], t["aux"]["orientation"])
        loss.backward()
        opt.step()
        _sync()
        now = time.perf_counter()
        if i >= warmup:
            durations.append(now - last)
        last = now
    return rate(t["batch_size"], durations)


def smoke_dataset(root: Path) -> Path:
    subprocess.run(
        [sys.executable, "-m", "ellipsemap.stages.generate", "profile=smoke", f"paths.data={root}"],
        check=True,
        capture_output=True,
    )
    return root


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nets", nargs="+", default=["alexnet", "vgg"])
    ap.add_argument("--profile", default="laptop")
    ap.add_argument(
        "--data",
        default="data/synthetic",
        help="dataset (a smoke dataset is generated when it does not exist)",
    )
    ap.add_argument("--steps", type=int, default=30, help="timed steps per measurement")
    ap.add_argument("--warmup", type=int, default=5, help="untimed steps first")
    ap.add_argument("--rounds", type=int, default=2, help="bare / Lightning pairs; best kept")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. train.batch_size=256")
    args = ap.parse_args(argv)
    quiet_lightning()
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.data)
        if not (data / "card.json").exists():
            data = smoke_dataset(Path(tmp) / "data")
        print(
            f"torch {torch.__version__}, threads {torch.get_num_threads()}, data {data}, "
            f"profile {args.profile}, median of {args.steps} steps after {args.warmup}, best of "
            f"{args.rounds} rounds"
        )
        results = []
        for name in args.nets:
            with initialize_config_dir(str(conf_dir()), version_base=None):
                cfg = compose(
                    "config",
                    overrides=[
                        f"profile={args.profile}",
                        f"model.name={name}",
                        f"paths.data={data}",
                        *args.overrides,
                    ],
                )
            t = validate_train(cfg)
            t["precision"] = choose_precision(t["precision"], t["accelerator"]).precision
            t["n_val"] = t["n_test"] = t["n_eval_train"] = 1024  # not measured; loads less
            dm = build_datamodule(cfg, t)
            dm.setup("fit")
            loader = dm.train_dataloader()
            batches = [b for b, _ in zip(loader, range(args.warmup + args.steps))]
            bare, light = [], []
            for r in range(args.rounds):
                bare.append(bare_run(cfg, t, dm, batches, args.warmup, args.steps))
                light.append(lightning_run(cfg, t, dm, args.warmup, args.steps, Path(tmp) / f"{name}{r}"))
            results.append((name, t, bare, light))
            print(
                f"{name}: samples/s (median step, mean step) bare "
                f"{[f'{m:.0f}, {a:.0f}' for m, a in bare]}, lightning "
                f"{[f'{m:.0f}, {a:.0f}' for m, a in light]}",
                flush=True,
            )
        print(
            f"\n{'net':8s} {'precision':11s} {'compile':7s} {'batch':>5s} {'':6s} {'bare/s':>8s} "
            f"{'lightning/s':>11s} {'ratio':>6s}"
        )
        for name, t, bare, light in results:
            for i, kind in enumerate(("median", "mean")):
                b, lt = max(r[i] for r in bare), max(r[i] for r in light)
                print(
                    f"{name:8s} {t['precision']:11s} {str(t['compile']):7s} {t['batch_size']:5d} "
                    f"{kind:6s} {b:8.1f} "
                    f"{lt:11.1f} {lt / b:6.1%}{'' if lt / b >= 0.9 else '  (< 90 %)'}"
                )


if __name__ == "__main__":
    main()
