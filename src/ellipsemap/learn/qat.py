"""Quantisation-aware fine-tuning of a trained detector, exported as an int8 QDQ ONNX graph.

Static post-training quantisation of the laptop VGG costs 0.2 m of eq. (1): its deep convs carry
the shape in small differences that 8 bits per tensor, calibrated once, round away. Here the
trained net is fine-tuned for a few minutes with the rounding in the loop (fake quantisation:
per-channel symmetric int8 weights, uint8 activations with moving-average ranges), so that its
weights learn to live with it; then the ranges are frozen and the model is exported with
QuantizeLinear / DequantizeLinear pairs, which ONNX Runtime runs with its integer kernels.

Only the conv stack and the fully connected regressor are quantised; the normaliser, the anchor
of the segment frame and the radius head stay float (they are a handful of element-wise ops).
"""

from __future__ import annotations

import logging
import time

import numpy as np
import torch
from torch import nn

log = logging.getLogger("ellipsemap.qat")


class Quantised(nn.Module):
    """``seq`` between a QuantStub and a DeQuantStub (eager-mode quantisation)."""

    def __init__(self, seq: nn.Sequential):
        super().__init__()
        import torch.ao.quantization as tq

        self.quant, self.seq, self.dequant = tq.QuantStub(), seq, tq.DeQuantStub()

    def forward(self, x):
        return self.dequant(self.seq(self.quant(x)))


def qconfig():
    """uint8 activations (moving-average min / max), per-channel symmetric int8 weights: the plain
    FakeQuantize modules, which the ONNX exporter writes as QuantizeLinear / DequantizeLinear."""
    import torch.ao.quantization as tq

    return tq.QConfig(
        activation=tq.FakeQuantize.with_args(observer=tq.MovingAverageMinMaxObserver, quant_min=0,
                                             quant_max=255, dtype=torch.quint8, reduce_range=False),
        weight=tq.FakeQuantize.with_args(observer=tq.MovingAveragePerChannelMinMaxObserver, quant_min=-128,
                                         quant_max=127, dtype=torch.qint8, qscheme=torch.per_channel_symmetric,
                                         ch_axis=0))


def _fused(seq: nn.Sequential) -> nn.Sequential:
    import torch.ao.quantization as tq

    pairs = [[str(i), str(i + 1)] for i in range(len(seq) - 1)
             if isinstance(seq[i], (nn.Conv1d, nn.Linear)) and isinstance(seq[i + 1], nn.ReLU)]
    return tq.fuse_modules_qat(seq, pairs)


def prepare(detector: nn.Sequential) -> nn.Sequential:
    """``detector`` (a ``ScanDetector``: normaliser, EllipseNet) with fake quantisation on its conv
    stack and regressor (conv + ReLU and linear + ReLU fused), in place, in training mode."""
    import torch.ao.quantization as tq

    net = detector[1]
    net.features, net.regressor = Quantised(_fused(net.features)), Quantised(_fused(net.regressor))
    net.features.qconfig = net.regressor.qconfig = qconfig()
    detector.float().train()
    tq.prepare_qat(net, inplace=True)
    return detector


def finetune(detector: nn.Sequential, split, loss_fn, minutes: float, lr: float, batch_size: int,
             freeze_after: int, seed: int = 0, threads: int | None = None) -> dict:
    """Fine-tune a :func:`prepare`-d detector on ``split`` (a ``SparseSplit``) for ``minutes`` of
    wall clock with Adam at ``lr``; the activation ranges are frozen after ``freeze_after`` steps
    (then only the weights move). Returns ``{"steps", "seconds", "loss_last"}``."""
    import torch.ao.quantization as tq

    if threads:
        torch.set_num_threads(int(threads))
    rng = np.random.default_rng(seed)
    opt = torch.optim.Adam(detector.parameters(), lr=lr)
    detector.train()
    t0, step, recent = time.perf_counter(), 0, []
    while time.perf_counter() - t0 < 60.0 * minutes:
        x, y = split.gather(rng.integers(0, len(split), batch_size), fill=np.nan)
        loss = loss_fn(detector(torch.as_tensor(x, dtype=torch.float32)), torch.as_tensor(y, dtype=torch.float32))
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
        recent = (recent + [loss.item()])[-50:]
        if step == freeze_after:
            detector.apply(tq.disable_observer)
        if step % 100 == 0:
            log.info("qat step %d, %.0f s, loss %.4f m", step, time.perf_counter() - t0, np.mean(recent))
    detector.apply(tq.disable_observer)
    detector.eval()
    return {"steps": step, "seconds": time.perf_counter() - t0, "loss_last": float(np.mean(recent)) if recent else None}


def export_qdq(detector: nn.Sequential, path, n_beams: int, opset: int = 17) -> None:
    """The fake-quantised ``detector`` to ONNX with QuantizeLinear / DequantizeLinear (the
    TorchScript exporter: it maps ``fake_quantize_per_*_affine`` to QDQ pairs); input ``ranges``
    (batch, n_beams) in metres, output ``ellipse`` (batch, 5). The exporter's intermediate shapes
    (``value_info``) are dropped: some of its per-channel bias-scale shapes disagree with what
    ONNX Runtime infers (its ``MergeShapeInfo`` warnings), and the runtime needs none of them."""
    import onnx

    detector.eval()
    x = torch.full((2, n_beams), float("nan"))
    x[:, n_beams // 2 - 10:n_beams // 2 + 10] = 4.0
    with torch.no_grad():
        torch.onnx.export(detector, (x,), str(path), input_names=["ranges"], output_names=["ellipse"],
                          dynamic_axes={"ranges": {0: "batch"}, "ellipse": {0: "batch"}}, opset_version=opset,
                          dynamo=False)
    model = onnx.load(str(path))
    del model.graph.value_info[:]
    onnx.save(model, str(path))
