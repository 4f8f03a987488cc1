"""ONNX export of the one-pass detector, its card, and the parity check against float64 torch.

The graph takes whole scans ``(batch, n_beams)`` of raw ranges (NaN = miss) and gives each
beam's objectness (a probability) and its vote ``[tx, ty, psi, rx, ry]`` (sensor frame); the
runtime groups the votes (:mod:`ellipsemap.grouping`) with the card's ``grouping``.
The card's ``kind: scan`` tells the runtime to skip segmentation.
"""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ellipsemap import __version__
from ellipsemap.compose import ConfigError
from ellipsemap.data.store import atomic_write_json
from ellipsemap.learn.export import write_onnx
from ellipsemap.learn.scan_net import ScanNet, as_plane, macs_of

log = logging.getLogger("ellipsemap.export")

INPUT, OBJECTNESS, VOTES = "ranges", "objectness", "votes"
KIND = "scan"


class _Exported(nn.Module):
    def __init__(self, net: ScanNet):
        super().__init__()
        self.net = net

    def forward(self, ranges):
        logit, ellipse = self.net(ranges)
        return torch.sigmoid(logit), ellipse


def export_scan_onnx(
    net: ScanNet, path, *, name: str = "scan", opset: int = 17, extra: dict | None = None
) -> dict:
    """Write ``path`` and its card ``path.with_suffix('.json')`` atomically; returns the card."""
    path = Path(path)
    # as a plane: ONNX Runtime's integer convs run channels-last, and keep that layout through a
    # rank-4 upsampling and concat, where a rank-3 one needs a transpose on each side
    model = _Exported(as_plane(net)).eval().float()
    dummy = torch.full((2, net.geometry.n_beams), 5.0)
    write_onnx(model, dummy, path, [INPUT], [OBJECTNESS, VOTES], opset)
    n = net.geometry.n_beams
    card = {
        "name": name,
        "kind": KIND,
        "format": "onnx",
        "opset": opset,
        "input": {
            "name": INPUT,
            "shape": ["batch", n],
            "dtype": "float32",
            "meaning": "a whole scan: ranges in metres, NaN = miss",
        },
        "output": {
            "name": [OBJECTNESS, VOTES],
            "shape": [["batch", n], ["batch", n, 5]],
            "meaning": "per beam: the probability that its return lies on an ellipse, and that "
            "ellipse [tx, ty, psi, rx, ry] in the sensor frame",
        },
        "architecture": {
            "net": "scan_unet",
            "channels": list(net.channels),
            "params": sum(p.numel() for p in net.parameters()),
            "macs_per_scan": macs_of(net),
        },
        "sensor": net.geometry.as_dict(),
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "ellipsemap_version": __version__,
        "torch_version": torch.__version__,
        **(extra or {}),
    }
    atomic_write_json(path.with_suffix(".json"), card)
    return card


def scan_parity(net: ScanNet, onnx_path, scans: np.ndarray) -> dict:
    """Max differences between ONNX Runtime (float32) and float64 torch on ``scans``: of the
    objectness, and of the votes (m and rad, on the returns whose objectness is above 0.1 in
    both: elsewhere a vote is not used)."""
    import onnxruntime as ort  # slow to import: only the check needs it

    x = np.asarray(scans, np.float32)
    ref_net = _Exported(net).eval().double()
    with torch.no_grad():
        p64, v64 = (t.numpy() for t in ref_net(torch.as_tensor(x.astype(np.float64))))
    ref_net.float()
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    p32, v32 = sess.run([OBJECTNESS, VOTES], {INPUT: x})
    used = (p64 > 0.1) & (p32 > 0.1) & np.isfinite(x)
    dv = np.abs(v32.astype(np.float64) - v64)
    dv[..., 2] = np.abs(np.sin(v32[..., 2] - v64[..., 2])) * np.abs(v64[..., 3] - v64[..., 4])
    return {
        "objectness": float(np.max(np.abs(p32 - p64))),
        "votes": float(dv[used].max()) if used.any() else 0.0,
    }


def matched_pairs(detect_scene, scenes, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(detections, truths, hidden)``, ``(M, 5)``, ``(M, 5)`` and ``(M,)``, of the objects found in
    the first ``n`` scenes, ``detect_scene(i) -> (K, 5)`` (the pairs of
    :func:`ellipsemap.evaluation.scenes.match_ellipses`); ``hidden`` the share of each object hidden
    behind nearer ones."""
    from ellipsemap.evaluation.scenes import pairs

    det, truth, hidden = [], [], []
    for i in range(min(n, len(scenes))):
        d, t, slots = pairs(detect_scene(i), scenes.objects[i], scenes.visible[i])
        det.append(d)
        truth.append(t)
        hidden.append(np.nan_to_num(np.asarray(scenes.hidden[i], np.float64)[slots], nan=0.0))
    return np.concatenate(det), np.concatenate(truth), np.concatenate(hidden)


def export_one_pass(ckpt: Path, out_dir: Path, scenes_root, e, grouping: dict, metrics: dict | None) -> dict:
    """``<out_dir>/scan.onnx`` (and ``scan.int8.onnx`` unless ``e.int8`` is ``none``) from the
    checkpoint, with cards: the ``grouping`` of its votes (``scan_net.grouping``), the parity
    against float64 torch on validation scenes, and the accuracy and detection noise R (eqs.
    13-15) of the grouped detections measured on test scenes."""
    import onnxruntime as ort  # slow to import: only the export needs it

    from ellipsemap.data.scenes import read_scene_card, read_scenes
    from ellipsemap.evaluation import errors
    from ellipsemap.grouping import GroupingConfig, group_votes
    from ellipsemap.learn.int8 import int8_mode, latency_ms, quantize_int8
    from ellipsemap.learn.scan_fit import load_scan_net

    sigma_hidden = float(e.one_pass_sigma_hidden)
    if not 0.0 < sigma_hidden <= 1.0:
        raise ConfigError(
            f"export.one_pass_sigma_hidden={sigma_hidden!r} must be in (0, 1]: the hidden share below "
            "which a found object is a whole view, the views the detection noise is measured on"
        )
    net = load_scan_net(ckpt)
    grouping = dict(grouping)
    val = read_scenes(scenes_root, "val", limit=int(e.one_pass_check))
    test = read_scenes(scenes_root, "test", limit=int(e.one_pass_check))
    path = out_dir / f"{e.one_pass}.onnx"
    extra = {
        "grouping": grouping,
        "scenes_checksum": read_scene_card(scenes_root)["checksum"],
        "checkpoint": ckpt.name,
        "metrics": metrics,
    }
    for stale in (
        path,
        path.with_suffix(".json"),
        out_dir / f"{e.one_pass}.int8.onnx",
        out_dir / f"{e.one_pass}.int8.json",
    ):
        stale.unlink(missing_ok=True)  # a failed check leaves no model of an earlier export behind
    card = export_scan_onnx(net, path, name=str(e.one_pass), opset=int(e.opset), extra=extra)
    n_parity = int(e.one_pass_parity)
    diff = scan_parity(net, path, val.ranges[:n_parity])
    if diff["votes"] > float(e.parity_tol) * 10 or diff["objectness"] > float(e.parity_tol):
        path.unlink()
        path.with_suffix(".json").unlink(missing_ok=True)
        raise RuntimeError(f"ONNX parity failed for {path.name}: {diff} (export.parity_tol={e.parity_tol})")
    cfg = GroupingConfig.from_dict(grouping)

    def measure(model_path):
        sess = ort.InferenceSession(str(model_path), providers=["CPUExecutionProvider"])
        names = [o.name for o in sess.get_outputs()]

        def detect_scene(i):
            p, v = sess.run(names, {INPUT: test.ranges[i : i + 1]})
            return group_votes(p[0], v[0], test.ranges[i], cfg).ellipses

        det, truth, hidden = matched_pairs(detect_scene, test, len(test))
        x1 = test.ranges[:1]
        out = {
            "check": {**errors.summarize(det, truth), "objects": int(len(truth))},
            "latency_ms": {"scan": latency_ms(lambda x: sess.run(names, {INPUT: x}), x1)},
        }
        # R of a whole view, as the per-segment cards' (single-object scans): the map widens it
        # itself for a view cut off by a nearer object (mapping.partial_inflation)
        whole = hidden < sigma_hidden
        sigma = np.full(5, np.nan)
        if whole.any():
            sigma = np.array(errors.detection_sigma(det[whole], truth[whole]))
        out["detection_sigma_objects"] = int(whole.sum())
        if np.all(np.isfinite(sigma) & (sigma > 0)):
            out["detection_sigma"] = sigma.tolist()
        else:  # a net that finds (almost) nothing: the map keeps conf/runtime/mapping.yaml's noise
            log.warning(
                "%s: %d whole objects found in %d test scenes, too few to measure the detection noise; "
                "the card has none (the runtime uses mapping.yaml's): train longer or raise "
                "export.one_pass_check",
                model_path.name,
                int(whole.sum()),
                len(test),
            )
            out["detection_sigma"] = None
        return out

    m = measure(path)
    card.update(m, parity={**diff, "reference": "float64 torch", "scenes": n_parity}, precision="float32")
    if int8_mode(e.int8) != "none":
        qpath = out_dir / f"{e.one_pass}.int8.onnx"
        import onnx

        head = [n.name for n in onnx.load(str(path)).graph.node if n.op_type == "Conv"][-1]
        # the head's outputs (offsets, log radii) need more than 8 bits: it stays in float
        quantize_int8(
            path, qpath, val.ranges[: int(e.n_calibration)], int(e.static_weight_bits), exclude=[head]
        )
        qm = measure(qpath)
        qcard = {
            **card,
            **qm,
            "precision": (
                f"int8 (static QDQ, {int(e.static_weight_bits)}-bit weights, calibrated on validation "
                "scenes; the head in float)"
            ),
            "sha256": hashlib.sha256(qpath.read_bytes()).hexdigest(),
            "fp32_model": path.name,
        }
        qcard.pop("parity")
        card["int8"] = {
            "file": qpath.name,
            "method": "static",
            "weight_bits": int(e.static_weight_bits),
            "check": qm["check"],
            "latency_ms": qm["latency_ms"],
        }
        atomic_write_json(qpath.with_suffix(".json"), qcard)
    atomic_write_json(path.with_suffix(".json"), card)
    return card
