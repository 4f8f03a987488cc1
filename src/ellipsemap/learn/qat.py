"""Quantisation-aware fine-tuning of a trained detector, exported as an int8 QDQ ONNX graph.

Static post-training quantisation loses the laptop VGG's shape: its deep convs carry the shape in
small differences that 8 bits per tensor, calibrated once, round away (the int8 card's ``check``). Here the
trained net is fine-tuned for a fixed number of steps with the rounding in the loop (fake
quantisation: per-channel symmetric weights scaled to 7 bits, uint8 activations), so that its
weights learn to live with it. The activation ranges are calibrated first, as the median of the
per-batch minima and maxima over a number of training batches, and then stay fixed: the scaled
input is heavy-tailed (a large object near the sensor lies tens of units behind its nearest
return), so a range that follows the batches jumps with them and the fine-tuning chases it. The
weights' ranges follow the weights to the end, and the model is exported with QuantizeLinear /
DequantizeLinear pairs, which ONNX Runtime runs with its integer kernels.

Only the conv stack (its 1D convs mapped to QAT modules by hand: torch's default mapping has
none, :func:`qat_modules`) and the fully connected regressor are quantised; the normaliser, the anchor
of the segment frame and the radius head stay float (they are a handful of element-wise ops), and
so does the first conv (``float_first_conv``): it sees the raw heavy-tailed depth, and it is
under 1 % of the net's multiply-adds.
"""

from __future__ import annotations

import copy
import logging
import time

import numpy as np
import torch
import torch.ao.nn.intrinsic as nni
import torch.ao.nn.intrinsic.qat as nniqat
import torch.ao.nn.qat as nnqat
import torch.ao.quantization as tq
from torch import nn
from torch.ao.quantization.quantization_mappings import get_default_qat_module_mappings

log = logging.getLogger("ellipsemap.qat")


class Quantised(nn.Module):
    """``seq`` between a QuantStub and a DeQuantStub (eager-mode quantisation)."""

    def __init__(self, seq: nn.Sequential):
        super().__init__()
        self.quant, self.seq, self.dequant = tq.QuantStub(), seq, tq.DeQuantStub()

    def forward(self, x):
        return self.dequant(self.seq(self.quant(x)))


def qconfig():
    """uint8 activations (moving-average min / max), per-channel symmetric int8 weights (running
    min / max: a weight is never clamped, the range grows with it): the plain FakeQuantize
    modules, which the ONNX exporter writes as QuantizeLinear / DequantizeLinear."""
    return tq.QConfig(
        activation=tq.FakeQuantize.with_args(
            observer=tq.MovingAverageMinMaxObserver,
            quant_min=0,
            quant_max=255,
            dtype=torch.quint8,
            reduce_range=False,
        ),
        weight=tq.FakeQuantize.with_args(
            observer=tq.PerChannelMinMaxObserver,
            quant_min=-128,
            quant_max=127,
            dtype=torch.qint8,
            qscheme=torch.per_channel_symmetric,
            ch_axis=0,
        ),
    )


def narrow_weights(module: nn.Module, weight_bits: int) -> int:
    """Let every weight observer of ``module`` scale its weights to ``weight_bits`` bits (7: the
    largest weight of a channel at 63.5 steps); :func:`freeze` then restores int8's clamp of
    [-128, 127], the only signed range ONNX allows, keeping the scales. ONNX Runtime's u8s8 kernels
    on AVX2 without VNNI sum pairs of uint8 x int8 products in int16 (VPMADDUBSW), which saturates
    when both use all 8 bits (255 x 127 x 2 > 32767); its quantisation guide says to reduce the
    weights' range: 7 bits keep the integer kernels as accurate as the same graph run in float.
    Returns how many observers it narrowed."""
    if weight_bits not in (7, 8):
        raise ValueError(f"weight_bits must be 7 or 8, got {weight_bits!r}")
    n = 0
    for m in _weight_quantisers(module):
        m.activation_post_process.quant_min = -(2 ** (weight_bits - 1))
        m.activation_post_process.quant_max = 2 ** (weight_bits - 1) - 1
        n += 1
    return n


def _weight_quantisers(module: nn.Module):
    return [m for m in module.modules() if isinstance(m, tq.FakeQuantize) and m.dtype == torch.qint8]


def freeze_activations(module: nn.Module) -> None:
    """Stop the activation observers of ``module``; the weight observers go on, so that a weight
    that grows widens its channel's range instead of being clamped: frozen weight ranges cost the
    integer kernels accuracy, likely because Adam moves a small weight by about lr per step whatever
    its size, pushing channels of small weights to the clamp, where they saturate."""
    for m in _activation_quantisers(module):
        m.disable_observer()


def freeze(module: nn.Module) -> None:
    """Observe the weights as they are after the last step, then stop every observer of ``module``
    (the scales and zero points stay as they are) and give the weight quantisers int8's clamp back
    (see :func:`narrow_weights`): the weights are inside their ranges, so what they compute
    changes by at most one step, where a channel's largest weight (63.5 steps) was clamped to 63
    in training and is exported as 64 (still clear of the int16 saturation). Idempotent."""
    with torch.no_grad():
        for m in module.modules():
            if getattr(m, "weight_fake_quant", None) is not None and m.weight_fake_quant.observer_enabled[0]:
                m.weight_fake_quant(m.weight)
    module.apply(tq.disable_observer)
    for m in _weight_quantisers(module):
        m.activation_post_process.quant_min, m.activation_post_process.quant_max = -128, 127


def qat_modules() -> dict:
    """torch's default float -> QAT module mapping, plus the 1D convs it leaves out (``ConvReLU1d``,
    ``Conv1d``): without them the convs keep float weights, which ONNX Runtime then quantises by
    itself when it loads the graph, per tensor and unseen by the fine-tuning. With them the integer
    kernels compute what the fine-tuned torch model does (the int8 card's ``check``)."""
    return {**get_default_qat_module_mappings(), nni.ConvReLU1d: nniqat.ConvReLU1d, nn.Conv1d: nnqat.Conv1d}


def _fused(seq: nn.Sequential) -> nn.Sequential:
    pairs = [
        [str(i), str(i + 1)]
        for i in range(len(seq) - 1)
        if isinstance(seq[i], (nn.Conv1d, nn.Linear)) and isinstance(seq[i + 1], nn.ReLU)
    ]
    return tq.fuse_modules_qat(seq, pairs)


def prepare(detector: nn.Sequential, weight_bits: int = 7, float_first_conv: bool = True) -> nn.Sequential:
    """``detector`` (a ``ScanDetector``: normaliser, EllipseNet) with fake quantisation on its conv
    stack and regressor (conv + ReLU and linear + ReLU fused), in place, in training mode;
    ``weight_bits``: see :func:`narrow_weights`; ``float_first_conv``: the first conv and its
    ReLU stay float, the integer part starts behind them."""
    net = detector[1]
    layers = list(net.features)
    first = next(i for i, m in enumerate(layers) if isinstance(m, nn.ReLU)) + 1 if float_first_conv else 0
    quantised = Quantised(_fused(nn.Sequential(*layers[first:])))
    net.features = nn.Sequential(*layers[:first], quantised) if first else quantised
    net.regressor = Quantised(_fused(net.regressor))
    quantised.qconfig = net.regressor.qconfig = qconfig()
    detector.float().train()
    tq.prepare_qat(net, mapping=qat_modules(), inplace=True)
    narrow_weights(net, weight_bits)
    return detector


def _activation_quantisers(module: nn.Module):
    return [m for m in module.modules() if isinstance(m, tq.FakeQuantize) and m.dtype != torch.qint8]


def calibrate(
    detector: nn.Sequential,
    split,
    batches: int,
    batch_size: int,
    rng,
    range_quantile=0.5,
    val: tuple[np.ndarray, np.ndarray] | None = None,
    loss_fn=None,
) -> float:
    """Set the activation ranges of a :func:`prepare`-d detector to a quantile of the per-batch
    maxima (``range_quantile``; of the minima, its complement) over ``batches`` batches of
    ``split`` (no step taken), then fix them (:func:`freeze_activations`). The median by default,
    not the mean or a moving average: the per-batch maximum is heavy-tailed (a batch with a large
    object near the sensor), and a range stretched to such a batch leaves the other scans' shapes a
    few steps of 8 bits. Several quantiles (a list) need ``val`` and ``loss_fn``: the ranges are
    those of the quantile whose fake-quantised ``loss_fn`` on ``val`` is lowest (a trained net's
    loss at any one quantile is not known before it is measured). Returns the quantile used."""
    return _calibrate(detector, split, batches, batch_size, rng, range_quantile, val, loss_fn)[0]


def _calibrate(detector, split, batches, batch_size, rng, range_quantile, val, loss_fn):
    """:func:`calibrate`, returning the quantile used and, where several were scored, its
    validation loss (else None)."""
    quantiles = [float(q) for q in np.atleast_1d(range_quantile)]
    if batches < 1:
        raise ValueError(f"calibration needs at least one batch, got {batches!r}")
    if not quantiles or not all(0.0 <= q <= 1.0 for q in quantiles):
        raise ValueError(f"range_quantile={range_quantile!r} must be in [0, 1] (or a list of such)")
    if len(quantiles) > 1 and (val is None or loss_fn is None):
        raise ValueError("choosing among several range quantiles needs validation scans and a loss")
    detector.train()
    quantisers = _activation_quantisers(detector)
    for fq in quantisers:
        fq.activation_post_process.averaging_constant = 1.0  # the observer holds the last batch's range
    seen = np.empty((batches, len(quantisers), 2))
    with torch.no_grad():
        for k in range(batches):
            x, _ = split.gather(rng.integers(0, len(split), batch_size), fill=np.nan)
            detector(torch.as_tensor(x, dtype=torch.float32))
            seen[k] = [
                (float(fq.activation_post_process.min_val), float(fq.activation_post_process.max_val))
                for fq in quantisers
            ]
    freeze_activations(detector)
    chosen, loss = quantiles[0], None
    if len(quantiles) > 1:
        losses = {}
        for q in quantiles:
            _fix_ranges(quantisers, seen, q)
            losses[q] = _loss_on(detector, val, loss_fn)
        log.info(
            "qat calibration: validation loss by range quantile %s",
            {q: round(v, 4) for q, v in losses.items()},
        )
        chosen = min(losses, key=losses.get)
        loss = losses[chosen]
        detector.train()
    _fix_ranges(quantisers, seen, chosen)
    return chosen, loss


def _fix_ranges(quantisers, seen: np.ndarray, quantile: float) -> None:
    """Each fake quantiser's range from ``seen`` (batches, quantisers, min / max) at ``quantile``."""
    lows = np.quantile(seen[:, :, 0], 1.0 - quantile, axis=0)
    highs = np.quantile(seen[:, :, 1], quantile, axis=0)
    for fq, lo, hi in zip(quantisers, lows, highs):
        fq.activation_post_process.min_val.fill_(lo)
        fq.activation_post_process.max_val.fill_(hi)
        scale, zero_point = fq.calculate_qparams()  # the fake quantiser's scale from the fixed range
        fq.scale.resize_(scale.shape).copy_(scale)
        fq.zero_point.resize_(zero_point.shape).copy_(zero_point)


def finetune(
    detector: nn.Sequential,
    split,
    loss_fn,
    steps: int,
    lr: float,
    batch_size: int,
    calibration_batches: int,
    seed: int = 0,
    threads: int | None = None,
    val: tuple[np.ndarray, np.ndarray] | None = None,
    eval_every: int = 0,
    range_quantile=0.5,
) -> dict:
    """Calibrate a :func:`prepare`-d detector's activation ranges on ``calibration_batches``
    batches of ``split`` (a ``SparseSplit``, :func:`calibrate`), then fine-tune it for ``steps``
    steps with Adam at ``lr``: a budget in steps, so that the int8 model is the same on any
    machine. With ``val`` (validation scans and labels) the fake-quantised loss is measured before
    the first step and every ``eval_every`` steps, and the detector ends at the best of those
    states: a fine-tune that drifts off (Adam moves every weight by about ``lr`` a step, however
    small) cannot ship worse than the calibrated net it started from. ``range_quantile``: one
    quantile, or several to choose from on ``val`` (:func:`calibrate`). Returns ``{"range_quantile",
    "steps", "seconds", "loss_last"}`` and, with ``val``, ``best_step``, ``val_loss`` (step: loss)."""
    if threads:
        torch.set_num_threads(int(threads))
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    if val is not None and int(eval_every) < 1:
        raise ValueError(f"eval_every must be at least 1 with validation scans, got {eval_every!r}")
    quantile, calibrated = _calibrate(
        detector, split, int(calibration_batches), batch_size, rng, range_quantile, val, loss_fn
    )
    opt = torch.optim.Adam(detector.parameters(), lr=lr)
    history, best = {}, None
    if val is not None:
        # the calibration scored the chosen ranges on these scans already when it had a choice
        history[0] = _loss_on(detector, val, loss_fn) if calibrated is None else calibrated
        best = (0, copy.deepcopy(detector.state_dict()))
    detector.train()
    recent = []
    for step in range(1, int(steps) + 1):
        x, y = split.gather(rng.integers(0, len(split), batch_size), fill=np.nan)
        loss = loss_fn(
            detector(torch.as_tensor(x, dtype=torch.float32)), torch.as_tensor(y, dtype=torch.float32)
        )
        opt.zero_grad()
        loss.backward()
        opt.step()
        recent = (recent + [loss.item()])[-50:]
        if step % 100 == 0:
            log.info("qat step %d, %.0f s, loss %.4f m", step, time.perf_counter() - t0, np.mean(recent))
        if val is not None and (step % int(eval_every) == 0 or step == int(steps)):
            history[step] = _loss_on(detector, val, loss_fn)
            if history[step] < history[best[0]]:
                best = (step, copy.deepcopy(detector.state_dict()))
            detector.train()
    run = {
        "range_quantile": quantile,
        "steps": int(steps),
        "seconds": time.perf_counter() - t0,
        "loss_last": float(np.mean(recent)) if recent else None,
    }
    if val is not None:
        detector.load_state_dict(best[1])
        run["best_step"], run["val_loss"] = best[0], history
        log.info(
            "qat: validation loss %.4f m before the first step, best %.4f m at step %d of %d",
            history[0],
            history[best[0]],
            best[0],
            int(steps),
        )
    freeze(detector)
    detector.eval()
    return run


def _loss_on(detector: nn.Module, val, loss_fn) -> float:
    """``loss_fn`` of the fake-quantised ``detector`` on the validation scans ``val`` = (x, y)."""
    detector.eval()
    with torch.no_grad():
        x, y = (torch.as_tensor(a, dtype=torch.float32) for a in val)
        return float(loss_fn(detector(x), y))


def export_qdq(detector: nn.Sequential, path, n_beams: int, opset: int = 17) -> None:
    """The fake-quantised ``detector`` to ONNX with QuantizeLinear / DequantizeLinear (the
    TorchScript exporter: it maps ``fake_quantize_per_*_affine`` to QDQ pairs); input ``ranges``
    (batch, n_beams) in metres, output ``ellipse`` (batch, 5). The exporter's intermediate shapes
    (``value_info``) are dropped: some of its per-channel bias-scale shapes disagree with what
    ONNX Runtime infers (its ``MergeShapeInfo`` warnings), and the runtime needs none of them."""
    import onnx  # slow to import: only the export needs it

    freeze(detector)  # int8's clamp: ONNX allows no narrower signed range
    detector.eval()
    x = torch.full((2, n_beams), float("nan"))
    x[:, n_beams // 2 - 10 : n_beams // 2 + 10] = 4.0
    with torch.no_grad():
        torch.onnx.export(
            detector,
            (x,),
            str(path),
            input_names=["ranges"],
            output_names=["ellipse"],
            dynamic_axes={"ranges": {0: "batch"}, "ellipse": {0: "batch"}},
            opset_version=opset,
            dynamo=False,
        )
    model = onnx.load(str(path))
    del model.graph.value_info[:]
    onnx.save(model, str(path))
