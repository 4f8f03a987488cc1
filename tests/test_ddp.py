"""Distributed training for real: Lightning's DDP over two CPU processes (gloo), the smoke
profile. The ranks train on disjoint batches, the first step's averaged gradient is the
gradient of one process on the union of both batches, and one checkpoint, one metrics file and
one TensorBoard log come out of the stage."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import run_stage

HERE = Path(__file__).resolve().parent
pytestmark = pytest.mark.slow


def test_ddp_ranks_train_on_disjoint_batches_and_average_the_gradient(smoke_dataset, tmp_path):
    from ellipsemap.learn.loss import objective
    from ellipsemap.learn.module import EllipseModule

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.run(
        [sys.executable, str(HERE / "helpers" / "ddp_probe.py"), str(smoke_dataset), str(tmp_path)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    b0, b1 = (np.load(tmp_path / f"batch_rank{r}.npy") for r in (0, 1))
    assert len(b0) == len(b1) == 32
    assert not {tuple(r) for r in b0.round(6)} & {tuple(r) for r in b1.round(6)}  # disjoint scans

    # one process on the union of both ranks' batches, from rank 0's starting weights
    state = torch.load(tmp_path / "weights0.pt")
    ddp_grad = torch.load(tmp_path / "grad0.pt")
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from ellipsemap.compose import conf_dir
    from ellipsemap.learn.fit import build_datamodule, validate_train

    with initialize_config_dir(str(conf_dir()), version_base=None):
        cfg = compose("config", overrides=["profile=smoke", "model.name=vgg", f"paths.data={smoke_dataset}"])
    t = validate_train(cfg)
    dm = build_datamodule(cfg, t)
    dm.setup("fit")
    module = EllipseModule(
        model=OmegaConf.to_container(cfg.model, resolve=True), train=t, normalization=dm.normalization
    )
    module.load_state_dict(state)
    # the ranks' batches are the sampler's batches 0 and 1 of epoch 0: gather them again
    sampler = dm.train_dataloader().sampler
    idx = list(sampler)[:2]
    x, y = dm.splits["train"].gather(np.concatenate(idx), fill=0.0)
    np.testing.assert_allclose(np.concatenate([b0, b1]), y, atol=1e-6)
    loss, _ = objective(
        module.net(torch.from_numpy(x)),
        torch.from_numpy(y),
        t["loss"],
        float(t["aux"]["radii"]),
        float(t["aux"]["orientation"]),
    )
    loss.backward()
    for name, p in module.named_parameters():
        torch.testing.assert_close(ddp_grad[name], p.grad, rtol=1e-4, atol=1e-6, msg=name)


def test_the_train_stage_runs_under_ddp_and_writes_one_of_each(smoke_dataset, tmp_path):
    models, metrics, figures = tmp_path / "models", tmp_path / "metrics", tmp_path / "figures"
    run_stage(
        "ellipsemap.stages.train",
        "profile=smoke",
        "model.name=vgg",
        f"paths.data={smoke_dataset}",
        f"paths.models={models}",
        f"paths.metrics={metrics}",
        f"paths.figures={figures}",
        "train.strategy=ddp",
        "train.devices=2",
        "train.accelerator=cpu",
        f"hydra.run.dir={tmp_path / 'h'}",
        cwd=tmp_path,
    )
    out = json.loads((metrics / "train_vgg.json").read_text())
    assert out["world_size"] == 2 and out["samples_seen"] == out["steps"] * 32 * 2
    assert sorted(p.name for p in (models / "vgg").glob("*.ckpt")) == ["best.ckpt", "last.ckpt"]
    events = list((models / "vgg" / "tb").glob("events.out.tfevents.*"))
    assert events and len({p.name.split(".")[4] for p in events}) == 1  # written by one process (rank 0)
    assert [p.name for p in (models / "vgg").rglob("hparams.yaml")] == ["hparams.yaml"]
    assert list(metrics.glob("*.json")) == [metrics / "train_vgg.json"]


def test_the_paper_profile_composes_and_starts_on_cpu(smoke_dataset, tmp_path):
    """The paper's recipe (its lr, schedule, batch, epochs) starts here on CPU for a few steps."""
    models, metrics = tmp_path / "models", tmp_path / "metrics"
    run_stage(
        "ellipsemap.stages.train",
        "profile=paper",
        "model.name=alexnet",
        f"paths.data={smoke_dataset}",
        f"paths.models={models}",
        f"paths.metrics={metrics}",
        f"paths.figures={tmp_path / 'f'}",
        "train.accelerator=cpu",
        "train.strategy=auto",
        "train.devices=1",
        "train.num_workers=0",
        "train.max_steps=3",
        "train.n_val=64",
        "train.n_test=64",
        "train.n_eval_train=64",
        "train.eval_batch_size=64",
        "train.batch_size=16",
        "train.progress_bar=0",
        f"hydra.run.dir={tmp_path / 'h'}",
        cwd=tmp_path,
    )
    out = json.loads((metrics / "train_alexnet.json").read_text())
    assert out["steps"] == 3 and out["precision"] in ("32-true", "bf16-mixed")
