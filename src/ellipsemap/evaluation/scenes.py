"""Object recall and precision on multi-object scenes, and eq. (1) of the objects found.

An object counts when it shows at least ``min_visible`` returns (what any detector can be
asked to find: the front end's ``min_hits``). A detection finds an object when its centre lies
within the object's major radius, at least ``gate_min``; detections and objects are paired one
to one at least total centre distance, an object that counts winning over a faint one. A found
object's error is eq. (1) on the canonical detection (the paper's number). Recall is over the
objects that count; precision over the detections, less those paired with a faint object
(fewer returns, or wholly hidden): such a detection is neither right nor false, and is left out.
An unused label slot is a NaN row, or a row of zero radii.

Detectors enter as ellipses per scene, so the per-segment pipeline and the one-pass detector
are scored by the same code on the same scenes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from ellipsemap.geometry import canonical, points_loss

MIN_VISIBLE = 5
GATE_MIN = 0.1


@dataclass
class SceneMatch:
    found: np.ndarray  # (K,) bool per labelled slot (False for slots that do not count)
    counts: np.ndarray  # (K,) bool: the slot is an object that counts
    loss: np.ndarray  # (K,) eq. (1) of the found objects, NaN otherwise
    n_detections: int
    false: int  # detections matched to nothing (neither an object that counts nor a faint one)
    faint: int  # detections paired with a faint object (left out of the precision)
    detection: np.ndarray  # (K,) index of the detection paired with each slot, -1 for none


def match_ellipses(detections, objects, visible, min_visible=MIN_VISIBLE, gate_min=GATE_MIN) -> SceneMatch:
    """``detections (D, 5)``, ``objects (K, 5)`` (NaN rows unused), ``visible (K,)`` returns."""
    det = np.asarray(detections, np.float64).reshape(-1, 5)
    obj = np.asarray(objects, np.float64).reshape(-1, 5)
    real = np.all(np.isfinite(obj), axis=1) & (np.nan_to_num(obj[:, 3]) > 0)
    counts = real & (np.asarray(visible) >= min_visible)
    found = np.zeros(len(obj), bool)
    loss = np.full(len(obj), np.nan)
    false, faint = len(det), 0
    paired = np.full(len(obj), -1)
    if len(det) and real.any():
        idx = np.flatnonzero(real)
        d = np.linalg.norm(det[:, None, :2] - obj[None, idx, :2], axis=2)
        gate = np.maximum(obj[idx, 3], gate_min)
        # a faint object costs more than any gated distance: one that counts wins a detection
        cost = np.where(d <= gate[None], d + np.where(counts[idx], 0.0, 1e3)[None], 1e6)
        rows, cols = linear_sum_assignment(cost)
        ok = cost[rows, cols] < 1e6
        rows, cols = rows[ok], idx[cols[ok]]
        false = len(det) - len(rows)
        hit = counts[cols]
        faint = int((~hit).sum())
        found[cols[hit]] = True
        paired[cols] = rows
        loss[cols[hit]] = points_loss(canonical(det[rows[hit]]), obj[cols[hit]])
    return SceneMatch(found, counts, loss, len(det), false, faint, paired)


def pairs(detections, objects, visible, min_visible=MIN_VISIBLE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(detections, objects, found)`` of the found objects, paired as :func:`match_ellipses` pairs
    them; ``found`` the label slots they fill."""
    det = np.asarray(detections, np.float64).reshape(-1, 5)
    m = match_ellipses(det, objects, visible, min_visible)
    obj = np.asarray(objects, np.float64).reshape(-1, 5)
    return det[m.detection[m.found]], obj[m.found], np.flatnonzero(m.found)


def match_scene(prob, ellipse, ranges, owner, objects, grouping) -> SceneMatch:
    """The one-pass detector's per-beam output of one scene, grouped and matched."""
    from ellipsemap.grouping import group_votes

    groups = group_votes(prob, ellipse, ranges, grouping)
    visible = np.array([(owner == k).sum() for k in range(len(objects))])
    return match_ellipses(groups.ellipses, objects, visible)


def tally(matches: list[SceneMatch]) -> np.ndarray:
    """``[objects that count, found, detections scored, false, sum of eq. (1) of found]``: counts
    that add up across shards or ranks (:func:`rates` turns them into the metrics)."""
    if not matches:
        return np.zeros(5)
    return np.array(
        [
            sum(int(m.counts.sum()) for m in matches),
            sum(int(m.found.sum()) for m in matches),
            sum(m.n_detections - m.faint for m in matches),
            sum(m.false for m in matches),
            float(sum(m.loss[m.found].sum() for m in matches)),
        ]
    )


def rates(counts) -> dict:
    """``{recall, precision, loss (mean eq. 1 of found objects), objects, detections}`` of a :func:`tally`."""
    n_obj, n_found, n_det, n_false, loss_sum = (float(v) for v in counts)
    nan = float("nan")
    return {
        "recall": n_found / n_obj if n_obj else nan,
        "precision": (n_det - n_false) / n_det if n_det else nan,
        "loss": loss_sum / n_found if n_found else nan,
        "objects": int(n_obj),
        "detections": int(n_det),
    }


def summarise(matches: list[SceneMatch]) -> dict:
    """:func:`rates` of the :func:`tally` of ``matches``."""
    return rates(tally(matches))
