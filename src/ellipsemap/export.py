"""DVC stage `export`: both trained nets to ONNX (normalisation inside), with their cards.

Parity is checked on real test scans: ONNX Runtime against a float64 torch run of the same
model, max abs difference <= `export.parity_tol`. Optionally an int8 model beside it
(`export.int8`: qat, a few minutes of quantisation-aware fine-tuning, `learn/qat.py`; or static
quantisation calibrated on validation scans), its accuracy cost and latency measured and written
into the card.

    python -m ellipsemap.export profile=smoke export.nets=[vgg]
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from pathlib import Path

import numpy as np

from ellipsemap.config import ConfigError, stage

log = logging.getLogger("ellipsemap.export")


def _latency(session_run, x, repeats=50) -> float:
    session_run(x)
    t = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        session_run(x)
        t.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(t))


def quantize_int8(src: Path, dst: Path, calibration: np.ndarray, batch: int = 64) -> None:
    """Static int8 quantisation (QDQ, per-channel int8 weights, uint8 activations) calibrated on
    ``calibration`` scans: the integer kernels of ONNX Runtime on x86 (VNNI)."""
    from onnxruntime.quantization import (CalibrationDataReader, QuantFormat, QuantType,
                                          quant_pre_process, quantize_static)

    class Reader(CalibrationDataReader):
        def __init__(self):
            self.batches = iter([calibration[i:i + batch].astype(np.float32)
                                 for i in range(0, len(calibration), batch)])

        def get_next(self):
            x = next(self.batches, None)
            return None if x is None else {"ranges": x}

    pre = dst.with_name(f".{dst.name}.pre")
    tmp = dst.with_name(f".{dst.name}.tmp")
    try:
        quant_pre_process(str(src), str(pre), skip_symbolic_shape=True)
        quantize_static(str(pre), str(tmp), Reader(), quant_format=QuantFormat.QDQ, per_channel=True,
                        op_types_to_quantize=["Conv", "Gemm", "MatMul"],
                        activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8)
        tmp.replace(dst)
    finally:
        pre.unlink(missing_ok=True)
        tmp.unlink(missing_ok=True)


INT8 = ("qat", "static", "none")


def int8_mode(value) -> str:
    """``export.int8``: qat | static | none (true / false: static / none, the earlier booleans)."""
    mode = ("static" if value else "none") if isinstance(value, bool) else str(value).lower()
    if mode not in INT8:
        raise ConfigError(f"export.int8={value!r} must be one of: {', '.join(INT8)}")
    return mode


def quantize_aware(ckpt: Path, dst: Path, cfg, n_beams: int, check_scans: np.ndarray) -> dict:
    """The checkpoint fine-tuned with fake quantisation (``export.qat``) and exported as QDQ to
    ``dst`` (atomically); returns the run's summary (:func:`ellipsemap.learn.qat.finetune`) with,
    on ``check_scans``, the max abs difference of the QDQ graph run in float from the
    fake-quantised torch model, and the median one of ONNX Runtime's integer kernels."""
    import onnxruntime as ort
    import torch

    from ellipsemap.data import SparseSplit
    from ellipsemap.learn import loss as losses
    from ellipsemap.learn import qat
    from ellipsemap.learn.export import ellipse_difference
    from ellipsemap.learn.module import load_detector

    q = cfg.export.qat
    if q.loss not in ("eq1", "symmetric"):
        raise ConfigError(f"export.qat.loss={q.loss!r} must be eq1 or symmetric")
    loss_fn = losses.characteristic_points_loss if q.loss == "eq1" else losses.characteristic_points_loss_symmetric
    train = SparseSplit.open(cfg.paths.data, "train", limit=q.n_train)
    torch.manual_seed(int(q.seed))
    trained = load_detector(ckpt)
    if q.loss == "eq1" and trained[1].head.mode == "log_shape":
        raise ConfigError(f"export.qat.loss=eq1 with {ckpt}'s log-shape head brings back eq. (1)'s psi jump at "
                          "+-90 deg: use export.qat.loss=symmetric (the default follows train.loss)")
    detector = qat.prepare(trained, int(q.get("weight_bits", 7)))
    run = qat.finetune(detector, train, loss_fn, float(q.minutes), float(q.lr), int(q.batch_size),
                       int(q.freeze_after), seed=int(q.seed), threads=q.get("threads"))
    tmp = dst.with_name(f".{dst.name}.tmp")
    try:
        qat.export_qdq(detector, tmp, n_beams, opset=int(cfg.export.opset))
        with torch.no_grad():
            ref = detector(torch.as_tensor(check_scans, dtype=torch.float32)).numpy()
        feed = {"ranges": check_scans.astype(np.float32)}
        plain = ort.SessionOptions()
        plain.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL   # QDQ run in float
        simulated = ort.InferenceSession(str(tmp), plain, providers=["CPUExecutionProvider"]).run(None, feed)[0]
        integer = ort.InferenceSession(str(tmp), providers=["CPUExecutionProvider"]).run(None, feed)[0]
        tmp.replace(dst)
    finally:
        tmp.unlink(missing_ok=True)
    # the graph is the fake-quantised model (up to float rounding at the quantisation steps); ORT's
    # integer kernels then round differently (int32 bias, requantisation): the card's `check` is
    # the accuracy of what runs
    run["qdq_vs_fake_quant_max_abs"] = float(ellipse_difference(simulated, ref).max())
    run["integer_vs_fake_quant_median_abs"] = np.median(ellipse_difference(integer, ref), axis=0).tolist()
    log.info("qat: %d steps in %.0f s; QDQ graph vs fake-quant torch %.2g", run["steps"], run["seconds"],
             run["qdq_vs_fake_quant_max_abs"])
    return run


@stage
def main(cfg):
    import onnxruntime as ort


    from ellipsemap import metrics as detection_metrics
    from ellipsemap.data import SparseSplit, read_card
    from ellipsemap.data.store import atomic_write_json
    from ellipsemap.learn.export import export_onnx, parity
    from ellipsemap.learn.module import load_trained

    e = cfg.export
    card_data = read_card(cfg.paths.data)
    test = SparseSplit.open(cfg.paths.data, "test", limit=int(e.n_check))
    scans, targets = test.gather(np.arange(len(test)), fill=np.nan)
    val = SparseSplit.open(cfg.paths.data, "val", limit=int(e.n_calibration))
    calibration = val.gather(np.arange(len(val)), fill=np.nan)[0]     # int8 calibration: not the test scans
    out_dir = Path(cfg.paths.exports)
    out_dir.mkdir(parents=True, exist_ok=True)
    for net in e.nets:
        ckpt = Path(cfg.paths.models) / net / "best.ckpt"
        if not ckpt.exists():
            ckpt = ckpt.with_name("last.ckpt")
        if not ckpt.exists():
            raise ConfigError(f"export.nets lists {net!r}, but {ckpt.parent} has no checkpoint: "
                              f"run `dvc repro train@{net}` first")
        module = load_trained(ckpt)
        normalizer, ellipse_net = module.net[0], module.ellipse_net
        lo, hi = normalizer.lo.numpy(), normalizer.hi.numpy()
        lo = float(lo) if lo.ndim == 0 else lo
        hi = float(hi) if hi.ndim == 0 else hi
        miss, relative, scaled = float(normalizer.miss), bool(normalizer.relative), bool(normalizer.scaled)
        train_metrics = Path(cfg.paths.metrics) / f"train_{net}.json"
        path = out_dir / f"{net}.onnx"
        extra = {"dataset_checksum": card_data["checksum"], "checkpoint": ckpt.name,
                 "normalization_kind": module.hparams.normalization.get("kind"),
                 "metrics": json.loads(train_metrics.read_text()) if train_metrics.exists() else None}
        card = export_onnx(ellipse_net, lo, hi, path, test.geometry, name=net, opset=int(e.opset),
                           extra=extra, miss=miss, relative=relative, scaled=scaled)
        diff = parity(ellipse_net, lo, hi, path, scans, miss=miss, relative=relative, scaled=scaled)
        if diff > float(e.parity_tol):
            path.unlink()
            raise RuntimeError(f"ONNX parity failed for {net}: max abs difference {diff:.3g} > {e.parity_tol}")
        card["parity"] = {"max_abs_diff": diff, "reference": "float64 torch", "scans": len(scans)}
        card["precision"] = "float32"
        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        run = lambda x, s=sess: s.run(None, {"ranges": x})[0]  # noqa: E731
        x32 = scans.astype(np.float32)
        pred = run(x32)
        card["check"] = detection_metrics.summarize(pred, targets)
        card["detection_sigma"] = detection_metrics.detection_sigma(pred, targets)  # R of the map
        card["detection_sigma_polar"] = detection_metrics.detection_sigma_polar(pred, targets, list(e.noise_ranges))
        noise = np.array(card["detection_sigma"] + sum(card["detection_sigma_polar"]["sigma"], []))
        if not np.all(np.isfinite(noise) & (noise > 0)):
            raise RuntimeError(f"{net}: the detection noise measured on {len(scans)} test scans is not finite "
                               f"and positive ({card['detection_sigma']}); raise export.n_check")
        card["latency_ms"] = {"batch_1": _latency(run, x32[:1]), "batch_10": _latency(run, x32[:10])}
        mode = int8_mode(e.int8)
        if mode != "none":
            qpath = out_dir / f"{net}.int8.onnx"
            if mode == "static":
                quantize_int8(path, qpath, calibration)
                how = "int8 (static QDQ, calibrated on validation scans)"
            else:
                qat_run = quantize_aware(ckpt, qpath, cfg, test.geometry.n_beams, scans)
                how = "int8 (QDQ after quantisation-aware fine-tuning on training scans)"
            qsess = ort.InferenceSession(str(qpath), providers=["CPUExecutionProvider"])
            qrun = lambda x, s=qsess: s.run(None, {"ranges": x})[0]  # noqa: E731
            qpred = qrun(x32)
            q = detection_metrics.summarize(qpred, targets)
            card["int8"] = {"file": qpath.name, "method": mode, "check": q, "loss_cost": q["loss"] - card["check"]["loss"],
                            **({"qat": qat_run} if mode == "qat" else {}),
                            "latency_ms": {"batch_1": _latency(qrun, x32[:1]), "batch_10": _latency(qrun, x32[:10])}}
            qcard = {**card, "precision": how,
                     "sha256": hashlib.sha256(qpath.read_bytes()).hexdigest(), "check": q,
                     "detection_sigma": detection_metrics.detection_sigma(qpred, targets),
                     "detection_sigma_polar": detection_metrics.detection_sigma_polar(qpred, targets,
                                                                                      list(e.noise_ranges)),
                     "latency_ms": card["int8"]["latency_ms"], "fp32_model": path.name}
            qcard.pop("int8"), qcard.pop("parity")
            atomic_write_json(qpath.with_suffix(".json"), qcard)
        atomic_write_json(path.with_suffix(".json"), card)
        log.info("%s: %s (parity %.2g, test-subsample loss %.4f m, %.2f ms for 10 segments)", net, path, diff,
                 card["check"]["loss"], card["latency_ms"]["batch_10"])


if __name__ == "__main__":
    main()
