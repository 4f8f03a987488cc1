"""int8 models for ONNX Runtime's integer kernels: static quantisation calibrated on scans, or
quantisation-aware fine-tuning (``learn/qat.py``) exported as QDQ; and a latency probe."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import torch

from ellipsemap.compose import ConfigError
from ellipsemap.data import SparseSplit
from ellipsemap.learn import loss as losses
from ellipsemap.learn import qat
from ellipsemap.learn.export import ellipse_difference

log = logging.getLogger("ellipsemap.export")


def latency_ms(session_run, x, repeats=50) -> float:
    session_run(x)
    t = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        session_run(x)
        t.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(t))


def quantize_int8(
    src: Path, dst: Path, calibration: np.ndarray, weight_bits: int, batch: int = 64, exclude=()
) -> None:
    """Static int8 quantisation (QDQ, per-channel int8 weights, uint8 activations) calibrated on
    ``calibration`` scans: the integer kernels of ONNX Runtime on x86. ``weight_bits`` 7 scales the
    weights to [-64, 64] (ONNX Runtime's ``reduce_range``): its u8s8 kernels on AVX2 without VNNI
    sum pairs of uint8 x int8 products in int16, which saturates with full 8-bit weights (see
    :func:`ellipsemap.learn.qat.narrow_weights`). ``exclude``: names of nodes kept in float (a
    regression head whose outputs need more than 8 bits)."""
    if weight_bits not in (7, 8):
        raise ConfigError(f"export.static_weight_bits must be 7 or 8, got {weight_bits!r}")
    from onnxruntime.quantization import (  # slow to import: only a quantisation needs it
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quant_pre_process,
        quantize_static,
    )

    class Reader(CalibrationDataReader):
        def __init__(self):
            self.batches = iter(
                [calibration[i : i + batch].astype(np.float32) for i in range(0, len(calibration), batch)]
            )

        def get_next(self):
            x = next(self.batches, None)
            return None if x is None else {"ranges": x}

    pre = dst.with_name(f".{dst.name}.pre")
    tmp = dst.with_name(f".{dst.name}.tmp")
    try:
        quant_pre_process(str(src), str(pre), skip_symbolic_shape=True)
        quantize_static(
            str(pre),
            str(tmp),
            Reader(),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            # Relu too: one that feeds a float op (a U-Net's skip concat) is otherwise left in float
            # between a dequantize and a quantize; quantized, it folds into the conv. Resize (nearest
            # upsampling) copies values, so it runs on the integers exactly, with no dequantize
            # and quantize around it. Concat is not listed: calibrated as an op of its own it cost
            # the one-pass net accuracy (ONNX Runtime still fuses it between quantized tensors)
            op_types_to_quantize=["Conv", "Gemm", "MatMul", "Relu", "Resize"],
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            nodes_to_exclude=list(exclude),
            reduce_range=weight_bits == 7,
        )
        tmp.replace(dst)
    finally:
        pre.unlink(missing_ok=True)
        tmp.unlink(missing_ok=True)


def int8_warning(name: str, fp32_loss: float, int8_loss: float, max_ratio: float) -> str | None:
    """What to say when the int8 model of ``name`` loses too much: its eq. (1) above
    ``max_ratio`` times the fp32 model's on the same check scans (None when it does not)."""
    if not max_ratio >= 1.0:
        raise ConfigError(f"export.int8_max_ratio={max_ratio!r} must be >= 1 (int8 eq. (1) over fp32's)")
    if int8_loss <= max_ratio * fp32_loss:
        return None
    return (
        f"{name}.int8: eq. (1) {int8_loss:.4f} m against {fp32_loss:.4f} m in fp32 "
        f"({int8_loss / fp32_loss:.1f}x, over export.int8_max_ratio={max_ratio:g}): deploy the fp32 model "
        "or another net's int8 one; or raise export.qat.steps (the card's qat val_loss shows whether the "
        "fine-tune was still improving), give export.qat.range_quantile more choices "
        "(benchmarks/qat_calibration.py sweeps them), or try export.int8=static"
    )


INT8 = ("qat", "static", "none")
# conf/export/default.yaml's export.qat keys: read as they are, the code holds no default for any
QAT_KEYS = (
    "steps",
    "lr",
    "batch_size",
    "calibration_batches",
    "range_quantile",
    "float_first_conv",
    "weight_bits",
    "loss",
    "n_train",
    "seed",
    "threads",
    "n_val",
    "eval_every",
)


def _for_net(value, net: str | None, key: str):
    """``value`` as plain Python, or its entry for ``net`` where it is a mapping by net name."""
    from omegaconf import DictConfig, ListConfig, OmegaConf

    from ellipsemap.learn.fit import per_net

    if isinstance(value, (DictConfig, ListConfig)):
        value = OmegaConf.to_container(value, resolve=True)
    return per_net(value, net, key)


def _quantile(value, net: str | None, key: str) -> list[float]:
    """``value`` (a quantile or a list of them), or its entry for ``net`` where it is a mapping by
    net name: the quantiles, each in [0, 1]."""
    value = _for_net(value, net, key)
    values = value if isinstance(value, list) else [value]
    if not values or any(
        isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= float(v) <= 1.0 for v in values
    ):
        raise ConfigError(f"{key}={value!r} must be a number in [0, 1] or a list of them (or one per net)")
    return [float(v) for v in values]


def int8_mode(value) -> str:
    """``export.int8``: qat | static | none (true / false are read as static / none)."""
    mode = ("static" if value else "none") if isinstance(value, bool) else str(value).lower()
    if mode not in INT8:
        raise ConfigError(f"export.int8={value!r} must be one of: {', '.join(INT8)}")
    return mode


def _first_scans(split) -> tuple[np.ndarray, np.ndarray]:
    return split.gather(np.arange(len(split)), fill=np.nan)


def _steps(value, net: str | None) -> int:
    """``export.qat.steps``, or its entry for ``net`` where it is a mapping by net name: a count
    of steps, 0 for the calibrated net as it is."""
    value = _for_net(value, net, "export.qat.steps")
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ConfigError(f"export.qat.steps={value!r} must be a whole number of steps >= 0 (or one per net)")
    return value


def finetune_as_configured(detector, train, loss_fn, q, val, range_quantile, net: str | None = None) -> dict:
    """:func:`ellipsemap.learn.qat.finetune` of a prepared ``detector`` with the ``export.qat``
    settings ``q`` (those given per net: ``net``'s), scored on ``val`` (scans, labels), calibrated
    at ``range_quantile``."""
    return qat.finetune(
        detector,
        train,
        loss_fn,
        _steps(q.steps, net),
        float(q.lr),
        int(q.batch_size),
        int(q.calibration_batches),
        seed=int(q.seed),
        threads=q.threads,
        val=val,
        eval_every=int(q.eval_every),
        range_quantile=range_quantile,
    )


def quantize_aware(
    ckpt: Path, dst: Path, cfg, n_beams: int, check_scans: np.ndarray, net: str | None = None
) -> dict:
    """The checkpoint fine-tuned with fake quantisation (``export.qat``) and exported as QDQ to
    ``dst`` (atomically); returns the run's summary (:func:`ellipsemap.learn.qat.finetune`) with,
    on ``check_scans``, the max abs difference of the QDQ graph run in float from the
    fake-quantised torch model, and the median one of ONNX Runtime's integer kernels."""
    import onnxruntime as ort  # slow to import, as in quantize_int8

    from ellipsemap.learn.module import load_detector  # Lightning and Hydra: int8_mode runs without them

    q = cfg.export.qat
    missing = [k for k in QAT_KEYS if k not in q]
    if missing:
        raise ConfigError(
            f"{', '.join('export.qat.' + k for k in missing)} missing: the key(s) belong in "
            "conf/export/default.yaml (the code holds no default for them)"
        )
    if q.loss not in losses.OBJECTIVES:
        raise ConfigError(f"export.qat.loss={q.loss!r} must be one of {', '.join(losses.OBJECTIVES)}")
    loss_fn = losses.OBJECTIVES[q.loss]
    train = SparseSplit.open(cfg.paths.data, "train", limit=q.n_train)
    torch.manual_seed(int(q.seed))
    trained = load_detector(ckpt)
    if q.loss == "eq1" and trained[1].head.mode == "log_shape":
        raise ConfigError(
            f"export.qat.loss=eq1 with {ckpt}'s log-shape head brings back eq. (1)'s psi jump at "
            "+-90 deg: use export.qat.loss=symmetric (the default follows train.loss)"
        )
    quantile = _quantile(q.range_quantile, net, "export.qat.range_quantile")
    detector = qat.prepare(trained, int(q.weight_bits), bool(q.float_first_conv))
    val = _first_scans(SparseSplit.open(cfg.paths.data, "val", limit=int(q.n_val)))
    run = finetune_as_configured(detector, train, loss_fn, q, val, quantile, net)
    tmp = dst.with_name(f".{dst.name}.tmp")
    try:
        qat.export_qdq(detector, tmp, n_beams, opset=int(cfg.export.opset))
        with torch.no_grad():
            ref = detector(torch.as_tensor(check_scans, dtype=torch.float32)).numpy()
        feed = {"ranges": check_scans.astype(np.float32)}
        plain = ort.SessionOptions()
        plain.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL  # QDQ run in float
        simulated = ort.InferenceSession(str(tmp), plain, providers=["CPUExecutionProvider"]).run(None, feed)[
            0
        ]
        integer = ort.InferenceSession(str(tmp), providers=["CPUExecutionProvider"]).run(None, feed)[0]
        tmp.replace(dst)
    finally:
        tmp.unlink(missing_ok=True)
    # the graph is the fake-quantised model (up to float rounding at the quantisation steps); ORT's
    # integer kernels then round differently (int32 bias, requantisation): the card's `check` is
    # the accuracy of what runs
    run["qdq_vs_fake_quant_max_abs"] = float(ellipse_difference(simulated, ref).max())
    run["integer_vs_fake_quant_median_abs"] = np.median(ellipse_difference(integer, ref), axis=0).tolist()
    log.info(
        "qat: %d steps in %.0f s; QDQ graph vs fake-quant torch %.2g",
        run["steps"],
        run["seconds"],
        run["qdq_vs_fake_quant_max_abs"],
    )
    return run
