"""DVC stage `export`: both trained nets to ONNX (normalisation inside), with their cards.

Parity is checked on real test scans: ONNX Runtime against a float64 torch run of the same
model, max abs difference <= `export.parity_tol`. Optionally an int8 model beside it
(`export.int8`: qat, a fixed number of steps of quantisation-aware fine-tuning, `learn/qat.py`; or static
quantisation calibrated on validation scans), its accuracy cost and latency measured and written
into the card.

    python -m ellipsemap.stages.export profile=smoke export.nets=[vgg]
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from ellipsemap.compose import ConfigError, stage
from ellipsemap.data import SparseSplit, read_card
from ellipsemap.data.store import atomic_write_json
from ellipsemap.evaluation import errors as detection_metrics
from ellipsemap.learn.export import export_onnx, parity
from ellipsemap.learn.int8 import int8_mode, int8_warning, latency_ms, quantize_aware, quantize_int8

log = logging.getLogger("ellipsemap.export")


def qat_precision(qat_run: dict) -> str:
    """The int8 card's ``precision``: what the quantisation-aware run made of the model."""
    ranges = f"ranges at the {qat_run['range_quantile']:g} quantile of training batches"
    if not qat_run["steps"]:
        return f"int8 (QDQ, fake-quantised calibration: {ranges}; no fine-tuning)"
    if qat_run["best_step"] == 0:
        return (
            f"int8 (QDQ, fake-quantised calibration: {ranges}; {qat_run['steps']} fine-tuning steps "
            "did not beat the calibrated net, which it keeps)"
        )
    return (
        f"int8 (QDQ, fake-quantised calibration: {ranges}, then quantisation-aware fine-tuning on "
        f"training scans: step {qat_run['best_step']} of {qat_run['steps']})"
    )


@stage
def main(cfg):
    import onnxruntime as ort  # slow to import: only a run needs it

    from ellipsemap.learn.module import load_trained  # Lightning and Hydra: only a run needs them

    e = cfg.export
    card_data = read_card(cfg.paths.data)
    test = SparseSplit.open(cfg.paths.data, "test", limit=int(e.n_check))
    scans, targets = test.gather(np.arange(len(test)), fill=np.nan)
    val = SparseSplit.open(cfg.paths.data, "val", limit=int(e.n_calibration))
    calibration = val.gather(np.arange(len(val)), fill=np.nan)[0]  # int8 calibration: not the test scans
    out_dir = Path(cfg.paths.exports)
    out_dir.mkdir(parents=True, exist_ok=True)
    for net in e.nets:
        ckpt = Path(cfg.paths.models) / net / "best.ckpt"
        if not ckpt.exists():
            ckpt = ckpt.with_name("last.ckpt")
        if not ckpt.exists():
            raise ConfigError(
                f"export.nets lists {net!r}, but {ckpt.parent} has no checkpoint: "
                f"run `dvc repro train@{net}` first"
            )
        module = load_trained(ckpt)
        normalizer, ellipse_net = module.net[0], module.ellipse_net
        lo, hi = normalizer.lo.numpy(), normalizer.hi.numpy()
        lo = float(lo) if lo.ndim == 0 else lo
        hi = float(hi) if hi.ndim == 0 else hi
        miss, relative, scaled = float(normalizer.miss), bool(normalizer.relative), bool(normalizer.scaled)
        train_metrics = Path(cfg.paths.metrics) / f"train_{net}.json"
        path = out_dir / f"{net}.onnx"
        extra = {
            "dataset_checksum": card_data["checksum"],
            "checkpoint": ckpt.name,
            "normalization_kind": module.hparams.normalization.get("kind"),
            "metrics": json.loads(train_metrics.read_text()) if train_metrics.exists() else None,
        }
        card = export_onnx(
            ellipse_net,
            lo,
            hi,
            path,
            test.geometry,
            name=net,
            opset=int(e.opset),
            extra=extra,
            miss=miss,
            relative=relative,
            scaled=scaled,
        )
        diff = parity(ellipse_net, lo, hi, path, scans, miss=miss, relative=relative, scaled=scaled)
        if diff > float(e.parity_tol):
            path.unlink()
            raise RuntimeError(
                f"ONNX parity failed for {net}: max abs difference {diff:.3g} > {e.parity_tol}"
            )
        card["parity"] = {"max_abs_diff": diff, "reference": "float64 torch", "scans": len(scans)}
        card["precision"] = "float32"
        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        run = lambda x, s=sess: s.run(None, {"ranges": x})[0]  # noqa: E731
        x32 = scans.astype(np.float32)
        pred = run(x32)
        card["check"] = detection_metrics.summarize(pred, targets)
        card["detection_sigma"] = detection_metrics.detection_sigma(pred, targets)  # R of the map
        card["detection_sigma_polar"] = detection_metrics.detection_sigma_polar(
            pred, targets, list(e.noise_ranges)
        )
        noise = np.array(card["detection_sigma"] + sum(card["detection_sigma_polar"]["sigma"], []))
        if not np.all(np.isfinite(noise) & (noise > 0)):
            raise RuntimeError(
                f"{net}: the detection noise measured on {len(scans)} test scans is not finite "
                f"and positive ({card['detection_sigma']}); raise export.n_check"
            )
        card["latency_ms"] = {"batch_1": latency_ms(run, x32[:1]), "batch_10": latency_ms(run, x32[:10])}
        mode = int8_mode(e.int8)
        if mode != "none":
            qpath = out_dir / f"{net}.int8.onnx"
            if mode == "static":
                bits = int(e.static_weight_bits)
                quantize_int8(path, qpath, calibration, bits)
                how = f"int8 (static QDQ, {bits}-bit weights, calibrated on validation scans)"
            else:
                qat_run = quantize_aware(ckpt, qpath, cfg, test.geometry.n_beams, scans, net)
                how = qat_precision(qat_run)
            qsess = ort.InferenceSession(str(qpath), providers=["CPUExecutionProvider"])
            qrun = lambda x, s=qsess: s.run(None, {"ranges": x})[0]  # noqa: E731
            qpred = qrun(x32)
            q = detection_metrics.summarize(qpred, targets)
            warning = int8_warning(net, card["check"]["loss"], q["loss"], float(e.int8_max_ratio))
            if warning:
                log.warning(warning)
            card["int8"] = {
                "file": qpath.name,
                "method": mode,
                "check": q,
                "loss_cost": q["loss"] - card["check"]["loss"],
                **({"qat": qat_run} if mode == "qat" else {}),
                "latency_ms": {"batch_1": latency_ms(qrun, x32[:1]), "batch_10": latency_ms(qrun, x32[:10])},
            }
            qcard = {
                **card,
                "precision": how,
                "sha256": hashlib.sha256(qpath.read_bytes()).hexdigest(),
                "check": q,
                "detection_sigma": detection_metrics.detection_sigma(qpred, targets),
                "detection_sigma_polar": detection_metrics.detection_sigma_polar(
                    qpred, targets, list(e.noise_ranges)
                ),
                "latency_ms": card["int8"]["latency_ms"],
                "fp32_model": path.name,
            }
            qcard.pop("int8"), qcard.pop("parity")
            atomic_write_json(qpath.with_suffix(".json"), qcard)
        atomic_write_json(path.with_suffix(".json"), card)
        log.info(
            "%s: %s (parity %.2g, test-subsample loss %.4f m, %.2f ms for 10 segments)",
            net,
            path,
            diff,
            card["check"]["loss"],
            card["latency_ms"]["batch_10"],
        )
    if e.one_pass:
        export_scan(cfg, out_dir)


def export_scan(cfg, out_dir: Path) -> None:
    """The one-pass detector of ``models/scan`` as ``exports/<export.one_pass>.onnx`` (and int8)."""
    from ellipsemap.learn.scan_export import export_one_pass  # Lightning: only a run needs it

    e = cfg.export
    ckpt = Path(cfg.paths.models) / "scan" / "best.ckpt"
    if not ckpt.exists():
        ckpt = ckpt.with_name("last.ckpt")
    if not ckpt.exists():
        raise ConfigError(
            f"export.one_pass={e.one_pass!r}, but {ckpt.parent} has no checkpoint: run "
            "`dvc repro train_scan` first (or set export.one_pass=null)"
        )
    train_metrics = Path(cfg.paths.metrics) / "train_scan.json"
    metrics = json.loads(train_metrics.read_text()) if train_metrics.exists() else None
    grouping = OmegaConf.to_container(cfg.scan_net.grouping, resolve=True)
    card = export_one_pass(ckpt, out_dir, cfg.paths.scenes, e, grouping, metrics)
    log.info(
        "%s: %s (parity %s; %d test objects found, eq. (1) %.4f m; %.2f ms per scan)",
        e.one_pass,
        out_dir / f"{e.one_pass}.onnx",
        card["parity"],
        card["check"]["objects"],
        card["check"]["loss"],
        card["latency_ms"]["scan"],
    )


if __name__ == "__main__":
    main()
