"""The one-pass detector beside the per-segment pipeline, on the same scans and scenes.

Every detector runs through the runtime's own path, ``SituationAwareness.detect`` (front end,
then segmentation and a detection per segment, or the whole level scan at once), so what is
scored is what flies:

- multi-object test scenes: object recall and precision (:mod:`ellipsemap.evaluation.scenes`),
  recall split by the gap to the nearest neighbour and by the hidden fraction;
- single-object test scans of the synthetic dataset: the share of scans whose ellipse is found
  and its eq. (1), on the scans every detector found (the same objects for each);
- time per scan of ``detect``, in the same run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ellipsemap.evaluation.scenes import match_ellipses, summarise

GAP_BINS = (0.0, 0.02, 0.05, 0.10, 0.30, np.inf)
HIDDEN_BINS = (0.0, 0.01, 0.25, 0.50, 0.75, 1.0)


@dataclass
class SceneScore:
    name: str
    overall: dict
    by_gap: list
    by_hidden: list
    ms_per_scan: float


def _binned(values, found, counts, edges, last_closed=False) -> list:
    rows = []
    for k, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        upper = values <= hi if last_closed and k == len(edges) - 2 else values < hi
        inside = counts & (values >= lo) & upper
        n, hit = int(inside.sum()), int(found[inside].sum())
        rows.append(
            {"lo": float(lo), "hi": float(hi), "objects": n, "found": hit, "recall": hit / n if n else None}
        )
    return rows


def pooled_rows(*tables: list) -> list:
    """Binned rows (of :func:`score_scenes`, the same bins) of disjoint scene sets as one table:
    objects and objects found summed, recall recomputed."""
    out = []
    for rows in zip(*tables):
        n, hit = sum(r["objects"] for r in rows), sum(r["found"] for r in rows)
        out.append({**rows[0], "objects": n, "found": hit, "recall": hit / n if n else None})
    return out


def score_scenes(
    name: str,
    detect,
    scenes,
    n: int | None = None,
    min_visible: int = 5,
    gate_min: float = 0.1,
    progress=None,
    start: int = 0,
) -> SceneScore:
    """``detect(ranges) -> (K, 5)`` over scenes ``start..n-1`` of a :class:`SceneSet` (``n``
    None: to the end); an object counts with ``min_visible`` returns, a detection finds it
    within ``gate_min`` at least. ``progress(iterable)``, when given, wraps the scenes (a
    progress bar)."""
    n = len(scenes) if n is None else min(int(n), len(scenes))
    span = range(min(int(start), n), n)
    matches, seconds = [], np.empty(len(span))
    for k, i in enumerate(span if progress is None else progress(span)):
        t0 = time.perf_counter()
        det = detect(scenes.ranges[i])
        seconds[k] = time.perf_counter() - t0
        matches.append(match_ellipses(det, scenes.objects[i], scenes.visible[i], min_visible, gate_min))
    if not matches:
        raise ValueError(f"no scene to score: start={start} at or past the last of {n} scenes")
    found = np.concatenate([m.found for m in matches])
    counts = np.concatenate([m.counts for m in matches])
    gap = np.nan_to_num(scenes.gap[span.start : n].reshape(-1), nan=np.inf, posinf=np.inf)
    hidden = np.nan_to_num(scenes.hidden[span.start : n].reshape(-1), nan=0.0)
    return SceneScore(
        name,
        summarise(matches),
        _binned(gap, found, counts, GAP_BINS, last_closed=True),  # an object alone: gap inf
        _binned(hidden, found, counts, HIDDEN_BINS, last_closed=True),
        float(1e3 * seconds.mean()),
    )


def score_single(detectors: dict, scans: np.ndarray, truth: np.ndarray, gate_min: float = 0.1) -> dict:
    """``{name: {found, loss_common, loss_found, ms_per_scan}}`` on single-object scans: each
    detector's detection nearest the truth, found within the truth's major radius (at least
    0.1 m); ``loss_common``: mean eq. (1) on the scans that every detector found."""
    per, times = {}, {}
    for name, detect in detectors.items():
        loss = np.full(len(scans), np.nan)
        t0 = time.perf_counter()
        for i, r in enumerate(scans):
            m = match_ellipses(detect(r), truth[i : i + 1], np.array([len(r)]), 0, gate_min)
            if m.found[0]:
                loss[i] = m.loss[0]
        times[name] = 1e3 * (time.perf_counter() - t0) / max(1, len(scans))
        per[name] = loss
    common = np.all([np.isfinite(v) for v in per.values()], axis=0)
    return {
        name: {
            "found": float(np.isfinite(v).mean()),
            "loss_found": float(np.nanmean(v)) if np.isfinite(v).any() else None,
            "loss_common": float(v[common].mean()) if common.any() else None,
            "common_scans": int(common.sum()),
            "ms_per_scan": float(times[name]),
        }
        for name, v in per.items()
    }
