"""The one-pass detector at run time: one ONNX Runtime call per scan, then the grouping of votes.

numpy + onnxruntime only. Its model card says ``kind: scan``; :class:`SituationAwareness` then
gives it the front end's level scan (range limiter, projection, arena filter) instead of the
segments, and it returns every object of the scan with an ``occluded`` flag per object, the
segmentation's meaning (a nearer return beside it: the map does not shrink a partly hidden
object's radii on it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ellipsemap.grouping import GroupingConfig, Groups, group_votes
from ellipsemap.runtime.detector import GeometryMismatch, load_model
from ellipsemap.sensor import LidarGeometry

KIND = "scan"


def is_one_pass(card: dict) -> bool:
    return card.get("kind") == KIND


class OnePassDetector:
    whole_scan = True

    def __init__(self, engine, card: dict, path: Path, grouping: GroupingConfig, min_radius: float = 1e-3):
        self.engine, self.card, self.path = engine, card, path
        self.grouping = grouping
        self.min_radius = float(min_radius)
        self.geometry = LidarGeometry(**card["sensor"])
        self.input_name = engine.get_inputs()[0].name
        self.output_names = [o.name for o in engine.get_outputs()]
        shape = list(engine.get_inputs()[0].shape)
        if (
            len(shape) != 2
            or (isinstance(shape[1], int) and shape[1] != self.geometry.n_beams)
            or len(self.output_names) != 2
        ):
            raise GeometryMismatch(
                f"{path} takes {shape} and gives {len(self.output_names)} outputs; a one-pass model "
                f"takes (N, {self.geometry.n_beams}) scans and gives objectness and votes: the card "
                "is not this model's"
            )

    @classmethod
    def from_onnx(
        cls,
        path,
        card: dict | None = None,
        grouping: dict | None = None,
        threads: int | None = None,
        providers=None,
        optimization: str = "all",
        verify: bool = True,
        min_radius: float = 1e-3,
        log_severity: int = 3,
    ) -> "OnePassDetector":
        """Load ``path`` with its card; ``grouping``: settings over the card's ``grouping``
        (the training's); the rest as :meth:`ellipsemap.runtime.detector.Detector.from_onnx`."""
        engine, card, path = load_model(path, card, threads, providers, optimization, verify, log_severity)
        if not is_one_pass(card):
            raise ValueError(f"{path} is a per-segment model (its card has no kind: {KIND}); use Detector")
        settings = {**card.get("grouping", {}), **(grouping or {})}
        return cls(engine, card, path, GroupingConfig.from_dict(settings), min_radius)

    def votes(self, scans) -> tuple[np.ndarray, np.ndarray]:
        """``(objectness (N, n_beams), votes (N, n_beams, 5))`` of ``(N, n_beams)`` whole scans."""
        x = np.asarray(scans, dtype=np.float32)
        if x.ndim == 1:
            x = x[None]
        if x.ndim != 2 or x.shape[1] != self.geometry.n_beams:
            raise GeometryMismatch(
                f"scans of shape {x.shape} do not fit the model {self.path.name}: it takes "
                f"(N, {self.geometry.n_beams}) scans of {self.geometry.describe()}"
            )
        prob, votes = self.engine.run(self.output_names, {self.input_name: x})
        return prob, votes

    def detect_scan(self, level) -> Groups:
        """The objects of one level scan ``(n_beams,)`` (NaN = miss): ellipses in the sensor frame."""
        prob, votes = self.votes(level)
        groups = group_votes(prob[0], votes[0], level, self.grouping)
        groups.ellipses[:, 3:] = np.maximum(groups.ellipses[:, 3:], self.min_radius)
        return groups
