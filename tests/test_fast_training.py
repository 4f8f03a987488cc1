"""Faster training on a CPU: torch.compile for training steps (the same numbers and checkpoint as
eager, eager where it cannot run), batch norm folded into the paper's net, per-net batch sizes."""

import json
import logging

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from ellipsemap.compose import ConfigError, conf_dir
from ellipsemap.learn.fit import build_datamodule, fit, validate_train
from ellipsemap.learn.loss import objective
from ellipsemap.learn.module import EllipseModule


def _setup(dataset, *overrides):
    with initialize_config_dir(str(conf_dir()), version_base=None):
        cfg = compose("config", overrides=["profile=smoke", f"paths.data={dataset}", *overrides])
    t = validate_train(cfg)
    dm = build_datamodule(cfg, t)
    dm.setup("fit")
    x, y = dm.splits["train"].gather(np.arange(16), fill=0.0)
    torch.manual_seed(0)
    module = EllipseModule(
        model=OmegaConf.to_container(cfg.model, resolve=True), train=t, normalization=dm.normalization
    )
    return cfg, t, module, torch.from_numpy(x), torch.from_numpy(y)


def test_a_compiled_step_gives_the_eager_loss_and_gradients(smoke_dataset):
    _, t, module, x, y = _setup(smoke_dataset, "model.name=vgg")
    keys = set(module.state_dict())
    loss_eager, _ = objective(module.net(x), y, t["loss"], 1.0, 1.0)
    grads_eager = torch.autograd.grad(loss_eager, list(module.net.parameters()))
    module.compile_training()
    assert module.compiled
    loss_fast, _ = objective(module._train_forward(x), y, t["loss"], 1.0, 1.0)
    grads_fast = torch.autograd.grad(loss_fast, list(module.net.parameters()))
    assert module.compiled  # it did compile here (a C++ compiler is on this machine)
    torch.testing.assert_close(loss_fast, loss_eager, rtol=1e-4, atol=1e-6)
    for g_fast, g_eager in zip(grads_fast, grads_eager):
        torch.testing.assert_close(g_fast, g_eager, rtol=1e-3, atol=1e-5)
    assert set(module.state_dict()) == keys  # the checkpoint holds self.net only, as eager


def test_a_compiler_failure_falls_back_to_eager_with_a_warning(smoke_dataset, monkeypatch, caplog):
    _, _, module, x, _ = _setup(smoke_dataset, "model.name=alexnet")

    def broken(_net, **_kw):
        def call(_x):
            raise RuntimeError("no C++ compiler found\ndetails")

        return call

    monkeypatch.setattr(torch, "compile", broken)
    module.compile_training()
    with caplog.at_level(logging.WARNING, logger="ellipsemap.train"):
        pred = module._train_forward(x)
    torch.testing.assert_close(pred, module.net(x))
    assert not module.compiled
    assert "torch.compile failed (RuntimeError: no C++ compiler found)" in caplog.text


def test_compile_batch_size_warmup_and_lr_are_set_per_net_and_checked(smoke_dataset):
    with initialize_config_dir(str(conf_dir()), version_base=None):
        for net, expected in (("vgg", True), ("alexnet", False)):
            cfg = compose(
                "config",
                overrides=["profile=smoke", f"model.name={net}", "train.compile={alexnet: false, vgg: true}"],
            )
            assert validate_train(cfg)["compile"] is expected
        for net, expected in (("vgg", 64), ("alexnet", 128)):
            cfg = compose(
                "config",
                overrides=["profile=smoke", f"model.name={net}", "train.batch_size={alexnet: 128, vgg: 64}"],
            )
            assert validate_train(cfg)["batch_size"] == expected
            cfg = compose(
                "config",
                overrides=[
                    "profile=smoke",
                    f"model.name={net}",
                    "train.schedule.warmup={alexnet: 0.1, vgg: 0.3}",
                ],
            )
            assert validate_train(cfg)["schedule"]["warmup"] == {"vgg": 0.3, "alexnet": 0.1}[net]
            cfg = compose(
                "config",
                overrides=["profile=smoke", f"model.name={net}", "train.lr={alexnet: 1e-3, vgg: 5e-4}"],
            )
            assert validate_train(cfg)["lr"] == {"vgg": 5e-4, "alexnet": 1e-3}[net]
        cfg = compose(
            "config", overrides=["profile=smoke", "model.name=vgg", "train.batch_size={alexnet: 128}"]
        )
        with pytest.raises(ConfigError, match="train.batch_size has no entry for net 'vgg'"):
            validate_train(cfg)
        cfg = compose("config", overrides=["profile=smoke", "train.compile=sometimes"])
        with pytest.raises(ConfigError, match="train.compile='sometimes' must be true or false"):
            validate_train(cfg)


def test_the_train_stage_reports_a_compiled_run(smoke_dataset, tmp_path):
    with initialize_config_dir(str(conf_dir()), version_base=None):
        cfg = compose(
            "config",
            overrides=[
                "profile=smoke",
                "model.name=vgg",
                f"paths.data={smoke_dataset}",
                f"paths.models={tmp_path}/m",
                f"paths.metrics={tmp_path}/met",
                f"paths.figures={tmp_path}/f",
                "train.compile=true",
            ],
        )
    out = fit(cfg)
    assert out["compiled"] is True
    assert json.loads((tmp_path / "met" / "train_vgg.json").read_text())["compiled"] is True
    assert all(np.isfinite(v) for v in out["test"].values())


@pytest.mark.parametrize("name", ["vgg", "alexnet"])
def test_batch_norm_folds_into_the_papers_net(name):
    from ellipsemap.learn.models import build_model, count_parameters, fold_batchnorm

    torch.manual_seed(0)
    net = build_model(name, head="log_shape", init="kaiming", norm="batch").double()
    plain = build_model(name, head="log_shape", init="kaiming")
    net.train()
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
        for _ in range(3):  # running statistics away from their initial 0 / 1
            net(torch.rand(8, 1, 1081, dtype=torch.float64) * 2 + 0.3)
    net.eval()
    x = torch.rand(4, 1, 1081, dtype=torch.float64)
    with torch.no_grad():
        before = net(x)
        fold_batchnorm(net)
        after = net(x)
    torch.testing.assert_close(after, before, rtol=1e-9, atol=1e-10)
    assert not any(isinstance(m, torch.nn.BatchNorm1d) for m in net.modules())
    assert count_parameters(net) == count_parameters(plain)
    assert list(net.state_dict()) == list(plain.state_dict())  # layer for layer the paper's net
