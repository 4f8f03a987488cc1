"""ONNX export of a trained net with its input normalisation inside the graph, and its card.

The exported graph takes raw segmented scans ``(batch, n_beams)`` (NaN = miss) and returns
``[tx, ty, psi, rx, ry]``; the batch axis is dynamic. The card (``<net>.json`` beside it)
carries what the runtime and a reader need: architecture, parameter count, the sensor
geometry it was trained for, the dataset checksum, metrics, opset and the file's sha256.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import torch

from ellipsemap import __version__
from ellipsemap.data.store import atomic_write_json
from ellipsemap.learn.models import count_parameters, macs_per_scan, with_normalizer
from ellipsemap.sensor import LidarGeometry

INPUT, OUTPUT = "ranges", "ellipse"


def write_onnx(model, dummy, path: Path, inputs: list, outputs: list, opset: int) -> None:
    """``model`` traced on ``dummy`` to ONNX at ``path`` (batch axis dynamic on every input and
    output), checked by the ONNX checker, written under a temporary name and renamed."""
    import onnx  # slow to import: only an export needs it

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        torch.onnx.export(
            model,
            (dummy,),
            str(tmp),
            input_names=inputs,
            output_names=outputs,
            dynamic_axes={name: {0: "batch"} for name in (*inputs, *outputs)},
            opset_version=opset,
            dynamo=False,
        )
        onnx.checker.check_model(onnx.load(str(tmp)))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def export_onnx(
    net: torch.nn.Module,
    lo,
    hi,
    path,
    geometry: LidarGeometry,
    *,
    name: str,
    opset: int = 17,
    extra: dict | None = None,
    miss: float = 0.0,
    relative: bool = False,
    scaled: bool = False,
) -> dict:
    """Write ``path`` (ONNX) and ``path.with_suffix('.json')`` (card) atomically; returns the card."""
    path = Path(path)
    model = with_normalizer(net, lo, hi, miss, relative, scaled).eval().float()
    write_onnx(model, torch.zeros(2, geometry.n_beams), path, [INPUT], [OUTPUT], opset)
    card = {
        "name": name,
        "format": "onnx",
        "opset": opset,
        "input": {
            "name": INPUT,
            "shape": ["batch", geometry.n_beams],
            "dtype": "float32",
            "meaning": "ranges in metres, NaN = miss; normalisation is inside the graph",
        },
        "output": {
            "name": OUTPUT,
            "shape": ["batch", 5],
            "meaning": "[tx, ty, psi, rx, ry] in the sensor frame",
        },
        "architecture": {
            "net": getattr(net, "name", name),
            "head": getattr(getattr(net, "head", None), "mode", None),
            "psi_frame": getattr(getattr(net, "head", None), "psi_frame", None),
            "frame": getattr(net, "frame", None),
            "params": count_parameters(net),
            "macs_per_scan": macs_per_scan(net),
        },
        "sensor": geometry.as_dict(),
        "normalization": {
            "lo": np.asarray(lo).tolist(),
            "hi": np.asarray(hi).tolist(),
            "miss": float(miss),
            "relative": bool(relative),
            "scaled": bool(scaled),
        },
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "ellipsemap_version": __version__,
        "torch_version": torch.__version__,
        **(extra or {}),
    }
    atomic_write_json(path.with_suffix(".json"), card)
    return card


def ellipse_difference(a, b) -> np.ndarray:
    """``|a - b|`` of ellipses ``(..., 5)`` in metres, psi's entry as how far it turns the shape,
    ``(rx - ry) |sin(psi_a - psi_b)|`` with ``b``'s radii: zero for psi + pi (one ellipse: the
    log-shape head's psi sits on a branch cut, where a last bit of float rounding may give
    either) and for a circle (psi undefined: at rx/ry = 1.001 float32 alone turns it by 1e-4)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    d = np.abs(a - b)
    d[..., 2] = np.abs(b[..., 3] - b[..., 4]) * np.abs(np.sin(a[..., 2] - b[..., 2]))
    return d


def parity(
    net: torch.nn.Module,
    lo,
    hi,
    onnx_path,
    scans: np.ndarray,
    miss: float = 0.0,
    relative: bool = False,
    scaled: bool = False,
) -> float:
    """Max abs difference (m, :func:`ellipse_difference`) between ONNX Runtime and a float64
    torch run of the same model."""
    import onnxruntime as ort  # slow to import: only the parity check needs it

    model = with_normalizer(net, lo, hi, miss, relative, scaled).eval().double()
    with torch.no_grad():
        ref = model(torch.as_tensor(np.asarray(scans, np.float32).astype(np.float64))).numpy()
    model.float()
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    out = sess.run([OUTPUT], {INPUT: np.asarray(scans, np.float32)})[0]
    return float(np.max(ellipse_difference(out, ref)))
