"""Training: the real config (conf/, profile=smoke) and the real entry, a few batches each."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from ellipsemap.compose import ConfigError, conf_dir
from ellipsemap.data.store import load_split
from ellipsemap.geometry import canonical as canonical_np
from ellipsemap.learn.datamodule import EpochBatchSampler
from ellipsemap.learn.fit import fit, validate_train
from ellipsemap.learn.loss import canonical, ellipse_metrics
from ellipsemap.learn.schedule import lr_factor

PAPER_PARAMS = {"alexnet": 1_814_105, "vgg": 1_846_505}
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def dataset(smoke_dataset):  # conftest: the smoke profile's dataset, made by the generate stage
    return smoke_dataset


def paths(dataset, out):
    return [
        f"paths.data={dataset}",
        f"paths.models={out}/models",
        f"paths.metrics={out}/metrics",
        f"paths.figures={out}/figures",
    ]


def make_cfg(dataset, out, *overrides):
    with initialize_config_dir(str(conf_dir()), version_base=None):
        return compose(config_name="config", overrides=["profile=smoke", *paths(dataset, out), *overrides])


@pytest.fixture(scope="module")
def smoke_run(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    return out, fit(make_cfg(dataset, out))


def test_smoke_run_writes_metrics_and_outputs(smoke_run):
    out, result = smoke_run
    written = json.loads((out / "metrics" / "train_vgg.json").read_text())
    assert written == json.loads(json.dumps(result))
    assert written["params"] == PAPER_PARAMS["vgg"]
    for split in ("train", "val", "test"):
        assert set(written[split]) == {"loss", "loss_symmetric", "mse", "mae"}
        assert all(math.isfinite(v) for v in written[split].values())
        assert written[split]["loss_symmetric"] <= written[split]["loss"] + 1e-6
    assert written["steps"] == 4 and written["resumed_from_step"] is None
    assert written["n_scans"] == {"train": 128, "val": 128, "test": 128}
    model_dir = out / "models" / "vgg"
    for name in ("last.ckpt", "best.ckpt", "normalization.json", "tb/hparams.yaml"):
        assert (model_dir / name).exists(), name
    assert any((model_dir / "tb").glob("events.out.tfevents.*"))
    rows = (out / "metrics" / "train_vgg_curves.csv").read_text().splitlines()
    assert rows[0].startswith("epoch,step,seconds,train_loss,") and len(rows) == 2
    assert (out / "figures" / "loss_curves_vgg.png").stat().st_size > 1000


@pytest.mark.parametrize("kind", ["global", "per_beam"])
def test_normalization_from_the_train_split_only(dataset, tmp_path, kind):
    from ellipsemap.learn.fit import build_datamodule

    cfg = make_cfg(dataset, tmp_path, f"model.normalization={kind}", "model.frame=segment")
    dm = build_datamodule(cfg, validate_train(cfg))
    dm.setup("fit")
    norm = dm.normalization
    dense = {s: np.nan_to_num(load_split(dataset, s)[0], nan=0.0) for s in ("train", "val")}
    axis = None if kind == "global" else 0
    lo, hi = dense["train"].min(axis=axis), dense["train"].max(axis=axis)
    np.testing.assert_allclose(norm["lo"], lo, atol=1e-5)
    np.testing.assert_allclose(norm["hi"], hi, atol=1e-5)
    assert norm["fitted_on"] == "train" and norm["n_scans"] == len(dense["train"])
    if kind == "per_beam":  # the val split would give other parameters: the test can tell
        assert not np.allclose(dense["val"].max(axis=0), hi, atol=1e-5)


def test_miss_far_normalization_puts_misses_at_one(dataset, tmp_path):
    """model.miss=far: lo, hi over the returns only, and a miss enters the net as hi (input 1)."""
    from ellipsemap.learn.fit import build_datamodule
    from ellipsemap.learn.models import Normalizer

    cfg = make_cfg(dataset, tmp_path, "model.miss=far", "model.normalization=global", "model.frame=sensor")
    dm = build_datamodule(cfg, validate_train(cfg))
    dm.setup("fit")
    norm = dm.normalization
    ranges = load_split(dataset, "train")[0]
    hits = ranges[np.isfinite(ranges)]
    assert norm["lo"] == pytest.approx(hits.min(), abs=1e-5) and norm["hi"] == pytest.approx(
        hits.max(), abs=1e-5
    )
    assert norm["miss"] == "far" and norm["miss_value"] == norm["hi"]
    x = Normalizer(norm["lo"], norm["hi"], norm["miss_value"])(torch.as_tensor(ranges[:4]))
    assert torch.all(x[torch.isnan(torch.as_tensor(ranges[:4]))] == 1.0)
    assert float(x.min()) >= 0.0


def test_normalization_is_shipped_in_the_model(smoke_run):
    out, _ = smoke_run
    norm = json.loads((out / "models" / "vgg" / "normalization.json").read_text())
    ckpt = torch.load(out / "models" / "vgg" / "best.ckpt", map_location="cpu", weights_only=False)
    assert ckpt["hyper_parameters"]["normalization"]["hi"] == norm["hi"]
    assert float(ckpt["state_dict"]["net.0.hi"]) == pytest.approx(norm["hi"])
    assert float(ckpt["state_dict"]["net.0.lo"]) == pytest.approx(norm["lo"])


def test_checkpoint_loads_as_a_detector_of_raw_scans(smoke_run, dataset):
    from ellipsemap.learn.module import load_detector

    out, _ = smoke_run
    net = load_detector(out / "models" / "vgg" / "best.ckpt")
    raw, _ = load_split(dataset, "test", limit=4)  # NaN misses, as a scan arrives
    with torch.no_grad():
        pred = net(torch.from_numpy(raw))
        same = net(torch.from_numpy(np.nan_to_num(raw, nan=0.0)))
    assert pred.shape == (4, 5) and torch.isfinite(pred).all()
    torch.testing.assert_close(pred, same)


def test_lr_override_changes_the_run_and_does_not_resume_a_stale_one(smoke_run, dataset):
    out, base = smoke_run
    again = fit(make_cfg(dataset, out))  # same config: continues the finished run
    assert again["resumed_from_step"] == base["steps"] and again["fingerprint"] == base["fingerprint"]
    other = fit(make_cfg(dataset, out, "train.lr=3e-4"))
    assert other["resumed_from_step"] is None and other["fingerprint"] != base["fingerprint"]
    hparams = yaml.safe_load((out / "models" / "vgg" / "tb" / "hparams.yaml").read_text())
    assert hparams["train"]["lr"] == pytest.approx(3e-4)


def test_resume_after_sigkill(dataset, tmp_path):
    args = [
        sys.executable,
        "-m",
        "ellipsemap.stages.train",
        "profile=smoke",
        *paths(dataset, tmp_path),
        "train.batch_size=8",
        "train.epoch_scans=160",
        "train.max_epochs=2",
        "train.checkpoint_every_steps=4",
        "train.n_val=32",
        "train.n_test=32",
        "train.n_eval_train=32",
    ]  # 2 epochs of 20 steps, last.ckpt every 4
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    last = tmp_path / "models" / "vgg" / "last.ckpt"
    first = subprocess.Popen(args, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not last.exists() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    first.send_signal(signal.SIGKILL)
    assert first.wait() == -signal.SIGKILL, "the run ended before it could be killed"
    killed_at = torch.load(last, map_location="cpu", weights_only=False)["global_step"]
    assert 4 <= killed_at < 40
    assert not (tmp_path / "metrics" / "train_vgg.json").exists()
    subprocess.run(args, cwd=ROOT, env=env, check=True, capture_output=True)
    result = json.loads((tmp_path / "metrics" / "train_vgg.json").read_text())
    assert result["resumed_from_step"] == killed_at
    assert result["steps"] == 40 and result["epochs"] == 2
    rows = (tmp_path / "metrics" / "train_vgg_curves.csv").read_text().splitlines()[1:]
    assert [r.split(",")[:2] for r in rows] == [["1", "20"], ["2", "40"]]


def test_alexnet_runs(dataset, tmp_path):
    result = fit(make_cfg(dataset, tmp_path, "model.name=alexnet", "train.epoch_scans=64"))
    assert result["params"] == PAPER_PARAMS["alexnet"] and result["net"] == "alexnet"
    assert (tmp_path / "metrics" / "train_alexnet.json").exists()


def test_config_errors(dataset, tmp_path):
    for bad in (
        "train.loss=l2",
        "train.lr=0",
        "train.schedule.name=step",
        "train.batch_size=0",
        "train.precision=fp8",
        "model.normalization=zscore",
        "model.head=sigmoid",
        "model.miss=inf",
        "model.psi_frame=robot",
        "model.frame=polar",
        "model.frame=sensor",
        "model.frame=segment",
        "model.normalization=relative",
        "model.relative.span=0",
        "model.name=resnet",
        "train.max_epochs=-1",
    ):
        with pytest.raises(ConfigError):
            validate_train(make_cfg(dataset, tmp_path, bad))
    with pytest.raises(ConfigError, match="log_shape"):  # the default head needs the symmetric loss
        validate_train(make_cfg(dataset, tmp_path, "train.loss=eq1"))
    assert (
        validate_train(make_cfg(dataset, tmp_path, "train.loss=eq1", "model.head=log_radii"))["loss"] == "eq1"
    )
    cfg = make_cfg(dataset, tmp_path, "profile=laptop")
    assert validate_train(cfg)["max_time"] == OmegaConf.to_container(cfg.train.max_time)["vgg"]
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "ellipsemap.stages.train",
            "profile=smoke",
            *paths(dataset, tmp_path),
            "train.loss=l2",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "train.loss='l2' must be one of" in proc.stdout + proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr


def test_gradient_clipping_reaches_the_trainer_per_net_and_bad_values_are_named(
    dataset, tmp_path, monkeypatch
):
    import ellipsemap.learn.fit as fit_module

    for bad in ("train.gradient_clip_val=0", "train.gradient_clip_val=-1", "train.gradient_clip_val=true"):
        with pytest.raises(ConfigError, match="gradient_clip_val"):
            validate_train(make_cfg(dataset, tmp_path, bad))
    with pytest.raises(ConfigError, match="no entry for net 'vgg'"):
        validate_train(make_cfg(dataset, tmp_path, "train.gradient_clip_val={alexnet: 1.0}"))
    cfg = make_cfg(dataset, tmp_path, "train.gradient_clip_val={alexnet: 1.0, vgg: 0.5}")
    assert validate_train(cfg)["gradient_clip_val"] == 0.5
    assert validate_train(make_cfg(dataset, tmp_path))["gradient_clip_val"] is None

    built = []
    real = fit_module.build_trainer

    def spy(*args, **kwargs):
        built.append(real(*args, **kwargs))
        return built[-1]

    monkeypatch.setattr(fit_module, "build_trainer", spy)
    fit(
        make_cfg(dataset, tmp_path, "train.gradient_clip_val=0.25", "train.max_steps=2", "train.resume=false")
    )
    assert built and built[0].gradient_clip_val == 0.25 and built[0].gradient_clip_algorithm == "norm"


def test_model_name_picks_the_architecture():
    """One model config for both nets (DVC's train@<net> sets model.name): the name alone picks the
    net, the input keys go to the normaliser, not to the net."""
    from ellipsemap.learn.models import count_parameters
    from ellipsemap.learn.module import build_net

    assert sorted(p.name for p in (conf_dir() / "model").glob("*.yaml")) == ["cnn.yaml"]
    with initialize_config_dir(str(conf_dir()), version_base=None):
        assert compose("config").model.name == "vgg"
        for net, n_params in PAPER_PARAMS.items():
            model = OmegaConf.to_container(
                compose("config", overrides=[f"model.name={net}"]).model, resolve=True
            )
            built = build_net(model)
            assert built.name == net and count_parameters(built) == n_params


def test_model_config_has_every_key_of_the_yaml_and_names_a_missing_one(dataset, tmp_path):
    from omegaconf import open_dict

    from ellipsemap.learn.fit import ModelConfig

    keys = set(yaml.safe_load((conf_dir() / "model" / "cnn.yaml").read_text())) - {"_target_"}
    assert {f.name for f in fields(ModelConfig)} == keys
    cfg = make_cfg(dataset, tmp_path)
    assert ModelConfig.from_dict(cfg.model).relative == (0.1, 1.0)
    with open_dict(cfg):
        del cfg.model.miss
    with pytest.raises(ConfigError, match=r"model\.miss missing: .*conf/model/cnn\.yaml"):
        validate_train(cfg)


def test_train_keys_are_the_yaml_s_and_a_missing_one_is_named(dataset, tmp_path):
    """validate_train reads every key of conf/train/default.yaml as it is: none has a default in the code."""
    from omegaconf import open_dict

    from ellipsemap.learn.fit import TRAIN_KEYS

    y = yaml.safe_load((conf_dir() / "train" / "default.yaml").read_text())
    assert sorted(TRAIN_KEYS) == sorted(
        f"{k}.{s}" if isinstance(v, dict) else k
        for k, v in y.items()
        for s in (v if isinstance(v, dict) else [None])
    )
    for key in ("compile", "schedule.warmup"):
        cfg = make_cfg(dataset, tmp_path)
        with open_dict(cfg):
            parent, _, leaf = f"train.{key}".rpartition(".")
            del OmegaConf.select(cfg, parent)[leaf]
        with pytest.raises(ConfigError, match=rf"train\.{key} missing: .*conf/train/default\.yaml"):
            validate_train(cfg)


# --- pieces -------------------------------------------------------------------------------------


def test_canonical_matches_numpy():
    rng = np.random.default_rng(0)
    p = np.column_stack(
        [rng.normal(size=(500, 2)), rng.uniform(-7, 7, 500), rng.uniform(0.05, 0.5, (500, 2))]
    )
    np.testing.assert_allclose(canonical(torch.tensor(p)).numpy(), canonical_np(p), atol=1e-12)
    m = ellipse_metrics(torch.tensor(p), torch.tensor(canonical_np(p)))
    assert float(m["loss"].max()) < 1e-9 and float(m["mse"].max()) < 1e-12


def test_sampler_walks_through_the_training_set():
    s = EpochBatchSampler(1000, 100, shuffle=True, epoch_scans=300, drop_last=True, seed=3)
    epochs = []
    for e in range(3):
        s.set_epoch(e)
        epochs.append(np.concatenate(list(s)))
        assert len(list(s)) == len(s) == 3
    seen = np.concatenate(epochs)
    assert len(np.unique(seen)) == 900  # fresh scans each epoch within a pass
    s.set_epoch(1)
    np.testing.assert_array_equal(np.concatenate(list(s)), epochs[1])  # deterministic per epoch
    ranks = [
        EpochBatchSampler(
            1000, 100, shuffle=True, epoch_scans=500, drop_last=True, seed=3, rank=r, world_size=2
        )
        for r in (0, 1)
    ]
    assert len(ranks[0]) == len(ranks[1]) == 2
    assert not set(np.concatenate(list(ranks[0]))) & set(np.concatenate(list(ranks[1])))
    ev = EpochBatchSampler(1050, 100, shuffle=False)
    np.testing.assert_array_equal(np.concatenate(list(ev)), np.arange(1050))


def test_onecycle_shape():
    f = [lr_factor(p, "onecycle", 0.3, 25, 1e4) for p in (0.0, 0.3, 1.0)]
    assert f == pytest.approx([1 / 25, 1.0, 1e-4])
    assert lr_factor(0.5, "constant") == 1.0


def test_fig5_draws_both_nets_and_refuses_a_missing_curve(tmp_path):
    """python -m ellipsemap.stages.fig5 (DVC stage fig5): one PNG of every net's curve; a missing or empty
    curve is a clear error (exit 2), not a traceback."""
    from ellipsemap.learn.curves import write_csv
    from ellipsemap.stages.fig5 import main

    rows = [
        {"epoch": e, "step": 10 * e, "seconds": e, "train_loss": 0.3 / e, "val_loss": 0.35 / e}
        for e in (1, 2, 3)
    ]
    a, b = tmp_path / "train_alexnet_curves.csv", tmp_path / "train_vgg_curves.csv"
    write_csv(a, rows)
    write_csv(b, rows[:2])
    out = tmp_path / "fig" / "loss_curves.png"
    assert main([str(a), str(b), "--out", str(out)]) == 0
    assert out.stat().st_size > 1000
    assert main([str(a), str(tmp_path / "train_x_curves.csv"), "--out", str(out)]) == 2
    write_csv(b, [])
    assert main([str(a), str(b), "--out", str(out)]) == 2


@pytest.mark.parametrize("n, batch, world", [(128, 256, 2), (1050, 100, 2), (7, 4, 3), (5, 100, 1)])
def test_evaluation_shares_every_scan_once_and_leaves_no_rank_empty(n, batch, world):
    """The DDP evaluation split: the smoke profile's 128 val scans in batches of 256 gave rank 1 no
    batch, and Lightning stopped rank 1 with a zero-length DataLoader."""
    ranks = [EpochBatchSampler(n, batch, shuffle=False, rank=r, world_size=world) for r in range(world)]
    shares = [np.concatenate(list(s)) for s in ranks]
    assert all(len(s) >= 1 for s in ranks)
    assert all(len(list(s)) == len(s) for s in ranks)
    np.testing.assert_array_equal(np.sort(np.concatenate(shares)), np.arange(n))
    assert max(map(len, shares)) - min(map(len, shares)) <= 1
