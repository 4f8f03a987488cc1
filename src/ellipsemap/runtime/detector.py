"""The CNN ellipse detector at run time: an exported ONNX model and its card, on ONNX Runtime.

numpy + onnxruntime only. The graph holds the input normalisation (misses -> 0, min-max), so
a segmented scan goes in as it is: ``(N, n_beams)`` float ranges, NaN outside the object.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from ellipsemap.geometry import canonical
from ellipsemap.sensor import LidarGeometry


class GeometryMismatch(ValueError):
    """A scan or model for another sensor than expected; the message names both geometries."""


def card_path_for(onnx_path) -> Path:
    return Path(onnx_path).with_suffix(".json")


def json_kind(value) -> str:
    """What a JSON value is, in the card's terms, for an error that says what it found."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    return {str: "a string", list: "a list", dict: "a mapping"}.get(type(value), type(value).__name__)


def check_card(card, card_path: Path) -> None:
    """The card is a mapping whose ``sensor`` is a geometry, else a ``ValueError`` naming the card
    file and the key: the loaders read both before anything else."""
    if not isinstance(card, dict):
        raise ValueError(
            f"{card_path}: a model card must be a JSON object of the model's keys (kind, sensor, "
            f"sha256, ...), got {json_kind(card)}: export the model again"
        )
    sensor = card.get("sensor")
    if not isinstance(sensor, dict):
        raise ValueError(
            f"{card_path}: sensor must be a mapping of the sensor geometry, got {json_kind(sensor)}: "
            "export the model again"
        )
    try:
        LidarGeometry(**sensor)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{card_path}: sensor is not a sensor geometry: {err}") from None


def read_card(card_path) -> dict:
    """The model card at ``card_path``, checked as :func:`check_card` does; a file that is not JSON
    is a ``ValueError`` naming it, not a bare decode error."""
    card_path = Path(card_path)
    try:
        card = json.loads(card_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{card_path}: not JSON ({err}): export the model again") from None
    check_card(card, card_path)
    return card


def verify_card(path: Path, card: dict) -> None:
    """The card must name the model's bytes (sha256); else a ``ValueError``."""
    expected = card.get("sha256")
    if not isinstance(expected, str) or len(expected) != 64:
        raise ValueError(
            f"the model card of {path} has no sha256 of the model ({expected!r}): it cannot vouch for "
            "the file; export the model again (`dvc repro export`), which writes it"
        )
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    if digest != expected.lower():
        raise ValueError(
            f"{path} does not match the sha256 in its card ({expected[:12]}...): "
            "the model and its card come from different exports"
        )


def check_graph(session, card: dict, path: Path) -> None:
    """The graph takes ``(N, n_beams)`` scans of the card's sensor and gives ``(N, 5)`` ellipses."""
    n_beams = LidarGeometry(**card["sensor"]).n_beams
    shape = list(session.get_inputs()[0].shape)
    out = list(session.get_outputs()[0].shape)
    if len(shape) != 2 or (isinstance(shape[1], int) and shape[1] != n_beams):
        raise GeometryMismatch(
            f"{path} takes inputs of shape {shape}, but its card says {n_beams} beams "
            f"(sensor {card['sensor']}): the card is not this model's"
        )
    if len(out) != 2 or (isinstance(out[1], int) and out[1] != 5):
        raise GeometryMismatch(f"{path} gives outputs of shape {out}, not (N, 5) ellipses")


def load_model(path, card, threads, providers, optimization, verify, log_severity):
    """``(engine, card, path)``: the ONNX model at ``path`` on ONNX Runtime, with its card (read
    from beside it unless given, checked against the file when ``verify``); the settings as in
    :meth:`Detector.from_onnx`."""
    import onnxruntime as ort  # slow to import: a runtime with a classical fit never needs it

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no ONNX model at {path}: run `dvc repro export` first")
    cp = card_path_for(path)
    if card is None:
        if not cp.exists():
            raise FileNotFoundError(f"the model card {cp} is missing beside {path}")
        card = read_card(cp)
    else:  # a card given stands for the one beside the model (from_model reads it from there)
        check_card(card, cp)
    if verify:
        verify_card(path, card)
    opts = ort.SessionOptions()
    opts.log_severity_level = int(log_severity)
    levels = {
        "disable": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
        "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
        "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
        "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
    }
    if optimization not in levels:
        raise ValueError(f"optimization={optimization!r} must be one of {', '.join(levels)}")
    opts.graph_optimization_level = levels[optimization]
    if threads:
        opts.intra_op_num_threads = int(threads)
        opts.inter_op_num_threads = 1
    available = ort.get_available_providers()
    wanted = list(providers or ["CPUExecutionProvider"])
    missing = [p for p in wanted if p not in available]
    if missing:
        raise ValueError(f"execution provider(s) {missing} not available here; available: {available}")
    engine = ort.InferenceSession(os.fspath(path), sess_options=opts, providers=wanted)
    return engine, card, path


class Detector:
    def __init__(self, engine, card: dict, path: Path, min_radius: float = 1e-3, max_batch: int = 256):
        self.engine, self.card, self.path = engine, card, path
        self.min_radius = float(min_radius)
        self.max_batch = int(max_batch)
        self.geometry = LidarGeometry(**card["sensor"])
        self.input_name = engine.get_inputs()[0].name
        self.output_name = engine.get_outputs()[0].name

    @classmethod
    def from_onnx(
        cls,
        path,
        card: dict | None = None,
        threads: int | None = None,
        providers=None,
        optimization: str = "all",
        verify: bool = True,
        min_radius: float = 1e-3,
        max_batch: int = 256,
        log_severity: int = 3,
    ) -> "Detector":
        """Load ``path`` (``<net>.onnx``) with its model card ``<net>.json`` beside it.

        ``threads``: intra-op threads (None: ONNX Runtime's default); ``providers``: execution
        providers in order of preference (default: CPU); ``optimization``: graph optimisation
        level (``disable``, ``basic``, ``extended``, ``all``); ``verify``: check the file's sha256
        against the card; ``min_radius``: the floor of a detected radius (m); ``max_batch``:
        segments per ONNX Runtime call (a larger batch is split: memory stays bounded);
        ``log_severity``: ONNX Runtime's own log level (0 verbose ... 3 errors only).
        """
        session, card, path = load_model(path, card, threads, providers, optimization, verify, log_severity)
        check_graph(session, card, path)
        return cls(session, card, path, min_radius, max_batch)

    def check_geometry(self, geometry: LidarGeometry) -> None:
        if not geometry.same_as(self.geometry):
            raise GeometryMismatch(
                f"the scans come from {geometry.describe()}, but the model "
                f"{self.path.name} was trained for {self.geometry.describe()}"
            )

    def raw(self, segments) -> np.ndarray:
        """The network's output for ``(N, n_beams)`` segments, as it comes (float32)."""
        x = np.asarray(segments, dtype=np.float32)
        if x.ndim == 1:
            x = x[None]
        if x.ndim != 2 or x.shape[1] != self.geometry.n_beams:
            raise GeometryMismatch(
                f"segments of shape {x.shape} do not fit the model {self.path.name}: it takes "
                f"(N, {self.geometry.n_beams}) scans of {self.geometry.describe()}"
            )
        if len(x) == 0:
            return np.zeros((0, 5), np.float32)
        run = lambda chunk: self.engine.run([self.output_name], {self.input_name: chunk})[0]  # noqa: E731
        if len(x) <= self.max_batch:
            return run(x)
        return np.concatenate([run(x[i : i + self.max_batch]) for i in range(0, len(x), self.max_batch)])

    def detect(self, segments) -> np.ndarray:
        """``(N, 5)`` ellipses ``[tx, ty, psi, rx, ry]`` in the sensor frame, canonical form."""
        out = self.raw(segments).astype(np.float64)
        out[:, 3:] = np.maximum(out[:, 3:], self.min_radius)  # the ReLU head can give 0
        return canonical(out)
