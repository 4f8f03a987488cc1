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
from ellipsemap.runtime.detector import GeometryMismatch, card_path_for, json_kind, load_model
from ellipsemap.sensor import LidarGeometry

KIND = "scan"
# the export's output names (ellipsemap.learn.scan_export, which needs torch: not imported here)
OBJECTNESS, VOTES = "objectness", "votes"


def is_one_pass(card: dict) -> bool:
    return card.get("kind") == KIND


def _shape(dims) -> str:
    return "(" + ", ".join("?" if d is None else str(d) for d in dims) + ")"


def _fits(dims, want) -> bool:
    """``dims`` (ints, or names / None where symbolic) can be ``want`` (ints, None: any)."""
    return len(dims) == len(want) and all(
        w is None or not isinstance(d, int) or d == w for d, w in zip(dims, want)
    )


def card_grouping(card: dict, path: Path) -> dict:
    """The card's ``grouping`` (the training's), checked on its own so that an error names the card
    and not the run-time settings over it; ``null`` or no key: the defaults."""
    settings = card.get("grouping")
    if settings is None:
        return {}
    if not isinstance(settings, dict):
        raise ValueError(
            f"{card_path_for(path)}: grouping must be a mapping of grouping settings, got "
            f"{json_kind(settings)}: export the model again"
        )
    try:
        GroupingConfig.from_dict(settings)
    except ValueError as err:
        raise ValueError(f"{card_path_for(path)}: {err}") from None
    return settings


class OnePassDetector:
    whole_scan = True

    def __init__(self, engine, card: dict, path: Path, grouping: GroupingConfig, min_radius: float = 1e-3):
        self.engine, self.card, self.path = engine, card, path
        self.grouping = grouping
        self.min_radius = float(min_radius)
        self.geometry = LidarGeometry(**card["sensor"])
        self.input_name = engine.get_inputs()[0].name
        # by name, not position: a graph may declare its outputs in either order
        self.output_names = [OBJECTNESS, VOTES]
        n = self.geometry.n_beams
        shape = list(engine.get_inputs()[0].shape)
        outputs = {o.name: list(o.shape) for o in engine.get_outputs()}
        want = {OBJECTNESS: (None, n), VOTES: (None, n, 5)}
        if not _fits(shape, (None, n)) or not all(
            k in outputs and _fits(outputs[k], w) for k, w in want.items()
        ):
            found = ", ".join(f"`{k}` {_shape(s)}" for k, s in outputs.items())
            raise GeometryMismatch(
                f"{path} takes {_shape(shape)} and gives {found}; a one-pass model takes (N, {n}) scans "
                f"and gives `{OBJECTNESS}` (N, {n}) and `{VOTES}` (N, {n}, 5) (per beam the probability "
                f"and the ellipse of its vote): export it again, or its card ({card_path_for(path).name}) "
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
        settings = {**card_grouping(card, path), **(grouping or {})}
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
        n = self.geometry.n_beams
        if prob.shape != (len(x), n) or votes.shape != (len(x), n, 5):  # dims symbolic at load
            raise GeometryMismatch(
                f"{self.path.name} gave objectness of shape {prob.shape} and votes of shape "
                f"{votes.shape} for {len(x)} scans; a one-pass model gives (N, {n}) and (N, {n}, 5)"
            )
        return prob, votes

    def detect_scan(self, level) -> Groups:
        """The objects of one level scan ``(n_beams,)`` (NaN = miss): ellipses in the sensor frame."""
        prob, votes = self.votes(level)
        groups = group_votes(prob[0], votes[0], level, self.grouping)
        groups.ellipses[:, 3:] = np.maximum(groups.ellipses[:, 3:], self.min_radius)
        return groups
