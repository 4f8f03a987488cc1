"""Loading a one-pass model: its graph's outputs and its card are checked at load, with errors that
name the file, not on every scan afterwards."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers.onnx_models import circles_model, tiny_model

from ellipsemap.grouping import GroupingConfig
from ellipsemap.runtime import SituationAwareness
from ellipsemap.runtime.detector import Detector, GeometryMismatch
from ellipsemap.runtime.one_pass import OnePassDetector
from ellipsemap.sensor import LidarGeometry

G = LidarGeometry()
N = G.n_beams


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """A one-pass model and its card as the export writes them (the hand-set circles net)."""
    path = circles_model(tmp_path_factory.mktemp("exported"))
    return path, json.loads(path.with_suffix(".json").read_text())


def vote_graph(
    tmp_path, card, name="g", outputs=("objectness", "votes"), fields=5, shapes=None, swap=False, column=False
):
    """A tiny one-pass graph: scans ``(N, n_beams)`` -> objectness ``sigmoid(range)`` (``(N, n_beams,
    1)`` with ``column``) and each beam's vote ``[range, 0, 0, 0.2, 0.1]`` (its first ``fields``
    numbers), under the names ``outputs``, declared in the other order with ``swap``; with the export's
    card (its own sha256). ONNX Runtime reports the shapes it infers, so ``shapes`` (the declared
    ones) can only name dims where the graph's own are."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    keep = numpy_helper.from_array(np.array([1, 0, 0, 0, 0, 0], np.float32)[:fields], "keep")
    radii = numpy_helper.from_array(np.array([0, 0, 0, 0.2, 0.1, 0], np.float32)[:fields], "radii")
    axes = numpy_helper.from_array(np.array([2], np.int64), "axes")
    nodes = [
        helper.make_node("Unsqueeze", ["scans", "axes"], ["column"]),
        helper.make_node("Sigmoid", ["column" if column else "scans"], [outputs[0]]),
        helper.make_node("Mul", ["column", "keep"], ["picked"]),
        helper.make_node("Add", ["picked", "radii"], [outputs[1]]),
    ]
    shapes = shapes or (["N", N, 1] if column else ["N", N], ["N", N, fields])
    declared = [helper.make_tensor_value_info(o, TensorProto.FLOAT, s) for o, s in zip(outputs, shapes)]
    graph = helper.make_graph(
        nodes,
        "votes",
        [helper.make_tensor_value_info("scans", TensorProto.FLOAT, ["N", N])],
        declared[::-1] if swap else declared,
        [keep, radii, axes],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    path = tmp_path / f"{name}.onnx"
    onnx.save(model, path)
    own = {**card, "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
    path.with_suffix(".json").write_text(json.dumps(own))
    return path


def level_scan():
    ranges = np.full(N, np.nan)
    ranges[500:520] = 3.0
    return ranges


# --- the graph's outputs ----------------------------------------------------------------------


def test_the_outputs_are_taken_by_name_whatever_their_order(exported, tmp_path):
    _, card = exported
    straight = OnePassDetector.from_onnx(vote_graph(tmp_path, card, "straight"))
    swapped_path = vote_graph(tmp_path, card, "swapped", swap=True, shapes=(["batch", "beams"], ["N", N, 5]))
    swapped = OnePassDetector.from_onnx(swapped_path)
    prob, votes = swapped.votes(level_scan())
    assert prob.shape == (1, N) and votes.shape == (1, N, 5)
    expected = straight.detect_scan(level_scan()).ellipses
    np.testing.assert_allclose(expected, [[3.0, 0.0, 0.0, 0.2, 0.1]], atol=1e-6)
    np.testing.assert_allclose(swapped.detect_scan(level_scan()).ellipses, expected)
    sa = SituationAwareness.from_model(swapped_path)
    np.testing.assert_allclose(sa.detect(level_scan()), expected)


@pytest.mark.parametrize(
    "graph, found",
    [
        ({"fields": 4}, r"`votes` \(N, 1081, 4\)"),
        ({"fields": 6}, r"`votes` \(N, 1081, 6\)"),
        ({"outputs": ("prob", "ellipse")}, r"`prob` \(N, 1081\), `ellipse` \(N, 1081, 5\)"),
        ({"column": True}, r"`objectness` \(N, 1081, 1\), `votes` \(N, 1081, 5\)"),
    ],
)
def test_a_graph_of_other_outputs_is_refused_at_load(exported, tmp_path, graph, found):
    _, card = exported
    path = vote_graph(tmp_path, card, **graph)
    for load in (OnePassDetector.from_onnx, SituationAwareness.from_model):
        with pytest.raises(GeometryMismatch, match=found) as info:
            load(path)
        message = str(info.value)
        assert str(path) in message
        assert f"`objectness` (N, {N}) and `votes` (N, {N}, 5)" in message


def test_votes_of_another_width_behind_a_symbolic_dim_are_a_clear_error(exported):
    """A graph whose dims ONNX Runtime cannot infer loads (symbolic dims pass); what it then gives is
    checked on each run."""
    from types import SimpleNamespace

    _, card = exported

    class Engine:
        def get_inputs(self):
            return [SimpleNamespace(name="scans", shape=["N", "beams"])]

        def get_outputs(self):
            return [
                SimpleNamespace(name="votes", shape=["N", "beams", "k"]),
                SimpleNamespace(name="objectness", shape=[]),
            ]

        def run(self, names, feeds):
            (x,) = feeds.values()
            made = {
                "objectness": np.full(x.shape, 0.9, np.float32),
                "votes": np.zeros((*x.shape, 4), np.float32),
            }
            return [made[n] for n in names]

    with pytest.raises(GeometryMismatch, match=r"`votes` \(N, beams, k\), `objectness` \(\)"):
        OnePassDetector(Engine(), card, Path("g.onnx"), GroupingConfig())
    Engine.get_outputs = lambda self: [
        SimpleNamespace(name="votes", shape=["N", "beams", "k"]),
        SimpleNamespace(name="objectness", shape=[None, None]),
    ]
    det = OnePassDetector(Engine(), card, Path("g.onnx"), GroupingConfig())
    with pytest.raises(GeometryMismatch, match=r"votes of shape \(1, 1081, 4\)"):
        det.votes(level_scan())


def test_the_runtime_takes_the_exports_output_names():
    """The runtime cannot import the export (torch): the names are written twice and must agree."""
    from ellipsemap.learn import scan_export
    from ellipsemap.runtime import one_pass

    assert (one_pass.OBJECTNESS, one_pass.VOTES) == (scan_export.OBJECTNESS, scan_export.VOTES)


# --- the card ---------------------------------------------------------------------------------


def _with_card(tmp_path, model, text):
    path = tmp_path / "exports" / "scan.onnx"
    path.parent.mkdir(exist_ok=True)
    shutil.copy(model, path)
    path.with_suffix(".json").write_text(text)
    return path


BAD_CARDS = {
    "a list": ("[1, 2]", "a model card must be a JSON object of the model's keys.*got a list"),
    "null": ("null", "a model card must be a JSON object of the model's keys.*got null"),
    "bad JSON": ('{"kind": "scan", "sensor": ', "not JSON"),
}


@pytest.mark.parametrize("bad", BAD_CARDS)
def test_a_card_that_is_not_a_mapping_is_refused_naming_the_file(exported, tmp_path, bad):
    text, message = BAD_CARDS[bad]
    one_pass = _with_card(tmp_path, exported[0], text)
    loads = [SituationAwareness.from_model, OnePassDetector.from_onnx, Detector.from_onnx]
    for load in loads:
        with pytest.raises(ValueError, match=message) as info:
            load(one_pass)
        assert str(one_pass.with_suffix(".json")) in str(info.value)
    per_segment, _ = tiny_model(tmp_path)
    per_segment.with_suffix(".json").write_text(text)
    for load in (SituationAwareness.from_model, Detector.from_onnx):
        with pytest.raises(ValueError, match=message) as info:
            load(per_segment)
        assert str(per_segment.with_suffix(".json")) in str(info.value)


def test_a_card_given_as_another_thing_than_a_mapping_is_refused(exported):
    path, _ = exported
    for load in (OnePassDetector.from_onnx, Detector.from_onnx):
        with pytest.raises(ValueError, match="a model card must be a JSON object.*got a list"):
            load(path, card=[1, 2])


BAD_KEYS = {
    "grouping as a list": (
        {"grouping": [1.5]},
        "grouping must be a mapping of grouping settings, got a list",
    ),
    "grouping as a number": (
        {"grouping": 1.5},
        "grouping must be a mapping of grouping settings, got a number",
    ),
    "a grouping setting out of range": ({"grouping": {"threshold": 2.0}}, r"grouping\.threshold=2\.0"),
    "an unknown grouping setting": (
        {"grouping": {"radius_": 1.0}},
        r"unknown grouping setting\(s\) \['radius_'\]",
    ),
    "sensor as a list": ({"sensor": [1081]}, "sensor must be a mapping of the sensor geometry, got a list"),
    "sensor null": ({"sensor": None}, "sensor must be a mapping of the sensor geometry, got null"),
    "sensor of unknown fields": ({"sensor": {"beams": 1081}}, "sensor is not a sensor geometry"),
}


@pytest.mark.parametrize("bad", BAD_KEYS)
def test_a_card_key_of_the_wrong_kind_is_refused_naming_the_file_and_key(exported, tmp_path, bad):
    path, card = exported
    change, message = BAD_KEYS[bad]
    model = _with_card(tmp_path, path, json.dumps({**card, **change}))
    for load in (SituationAwareness.from_model, OnePassDetector.from_onnx):
        with pytest.raises(ValueError, match=message) as info:
            load(model)
        assert str(info.value).startswith(f"{model.with_suffix('.json')}: ")
    with pytest.raises(ValueError, match=message):  # read before the sha256 is checked, or without it
        OnePassDetector.from_onnx(model, verify=False)


def test_a_card_whose_grouping_is_null_groups_with_the_defaults(exported, tmp_path):
    """``grouping: null`` is read as no grouping in the card: the defaults, as a card without the key."""
    path, card = exported
    model = _with_card(tmp_path, path, json.dumps({**card, "grouping": None}))
    assert OnePassDetector.from_onnx(model).grouping == GroupingConfig()
    assert OnePassDetector.from_onnx(model, grouping={"radius": 0.6}).grouping.radius == 0.6
    assert SituationAwareness.from_model(model).whole_scan
    del card["grouping"]
    model.with_suffix(".json").write_text(json.dumps(card))
    assert OnePassDetector.from_onnx(model).grouping == GroupingConfig()
