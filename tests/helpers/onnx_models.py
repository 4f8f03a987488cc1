"""Small real ONNX models for tests that need a model file without a trained net."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from ellipsemap.sensor import LidarGeometry


def tiny_model(tmp_path, n_beams=1081, name="m"):
    """A real ONNX graph ``(N, n_beams) -> (N, 5)`` (a constant ellipse: ``[3, 0, 0, 0.3, 0.2]``
    in the sensor frame, whatever the scan) and its card (the UTM-30LX, the sha256)."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    w = numpy_helper.from_array(np.zeros((n_beams, 5), np.float32), "w")
    b = numpy_helper.from_array(np.array([3.0, 0.0, 0.0, 0.3, 0.2], np.float32), "b")
    zero = numpy_helper.from_array(np.zeros((), np.float32), "zero")
    # misses (NaN, inf) to 0 first, as a real graph does: 0 * NaN would make the output NaN
    nodes = [
        helper.make_node("IsNaN", ["ranges"], ["is_nan"]),
        helper.make_node("IsInf", ["ranges"], ["is_inf"]),
        helper.make_node("Or", ["is_nan", "is_inf"], ["miss"]),
        helper.make_node("Where", ["miss", "zero", "ranges"], ["clean"]),
        helper.make_node("Gemm", ["clean", "w", "b"], ["ellipse"]),
    ]
    graph = helper.make_graph(
        nodes,
        "tiny",
        [helper.make_tensor_value_info("ranges", TensorProto.FLOAT, ["N", n_beams])],
        [helper.make_tensor_value_info("ellipse", TensorProto.FLOAT, ["N", 5])],
        [w, b, zero],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    path = tmp_path / f"{name}.onnx"
    onnx.save(model, path)
    card = {"sensor": LidarGeometry().as_dict(), "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
    path.with_suffix(".json").write_text(json.dumps(card))
    return path, card


def constant_scan_net(z0=0.2, z1=0.0, radius=0.2, logit=6.0):
    """A one-pass net whose every beam says "object" and votes for the centre ``z0`` behind its
    return (``z1`` across), radii ``radius``: a hand-set circle detector, no training."""
    import math

    import torch

    from ellipsemap.learn.scan_net import ScanNet

    net = ScanNet(LidarGeometry()).eval()
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        net.head.bias.copy_(torch.tensor([logit, z0, z1, math.log(radius), 0.0, 0.0]))
    return net


def circles_model(tmp_path, radius=0.06, name="circles"):
    """:func:`constant_scan_net` for circles of ``radius`` exported as a one-pass model with its card."""
    from ellipsemap.learn.scan_export import export_scan_onnx

    path = tmp_path / f"{name}.onnx"
    export_scan_onnx(constant_scan_net(z0=radius, radius=radius), path, extra={"grouping": {"radius": 1.5}})
    return path
