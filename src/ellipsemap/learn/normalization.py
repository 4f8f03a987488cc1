"""Min-max normalisation of the CNN input, fitted on the training split only (docs/design.md).

The input is a scan with misses (NaN) set to 0, then ``(x - lo) / (hi - lo)``; the same
formula as :class:`ellipsemap.learn.models.Normalizer`, which applies it inside the graph.

Two kinds (``model.normalization``):
- ``global`` (the default): one scalar ``lo`` and ``hi`` over every beam of every training scan.
  A range is a physical length whatever beam measured it, and the convolutions share their
  weights along the scan, so the same range must give the same input on every beam. With misses
  at 0, ``lo`` is 0 and ``hi`` is the largest range seen (~ range_max): ranges / 10 m.
- ``per_beam``: ``lo`` and ``hi`` per beam (the literal reading of "min-max per feature"). A beam
  at the edge of the field of view, rarely hit, gets a small span that amplifies its noise; and
  the same object gives a different input depending on its bearing.

- ``relative``: nothing to fit: the depth behind the scan's nearest return, ``lo = -offset``,
  ``hi = span - offset`` (``model.relative``), so the nearest return is ``offset / span`` and a
  miss 0 (see :class:`ellipsemap.learn.models.Normalizer`). Only with ``model.frame=segment``
  (or ``centred``), whose anchor gives the position back.
- ``scaled``: the same, with the depth in units of a tenth of the nearest range,
  ``(r - rho) / (0.1 rho)`` (``models.SCALED_UNIT``); only with ``model.frame=scaled``, whose
  outputs are in the same unit.

What a miss becomes (``model.miss``), before the min-max:
- ``zero`` (the paper's): a range of 0, so ``lo`` is 0 and a near object (0.1 m -> 0.01) is
  barely different from nothing.
- ``far``: ``hi`` (the farthest training range, ~ range_max): the scan is a flat background at 1
  with the object as a dip, deeper the nearer it is; ``lo``, ``hi`` are then over the returns only.

Computed from the sparse storage without densifying: every beam outside a scan's run and every
miss inside it is 0, so only the stored runs need reading.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ellipsemap.data.store import MISS, SparseSplit, atomic_write_json

KINDS = ("global", "per_beam", "relative", "scaled")
RELATIVE = ("relative", "scaled")  # kinds measured from the nearest return
MODEL_KEYS = ("normalization", "miss", "relative")  # cfg.model's input choices: this module's, not the net's
MISSES = ("zero", "far")
FILENAME = "normalization.json"
FORMULA = "x = (r' - lo) / (hi - lo) with r' the ranges (m), misses (NaN) set to miss_value; hi - lo = 0 -> 1"


def fit(split: SparseSplit, kind: str, miss: str, relative) -> dict:
    """``{"kind", "lo", "hi", "miss", "miss_value", ...}`` of ``split`` (the training split);
    ``kind``, ``miss``, ``relative`` (``(offset, span)`` of the relative kinds): ``model.normalization``,
    ``model.miss``, ``model.relative`` (conf/model/cnn.yaml, the one place of their values)."""
    if kind not in KINDS:
        raise ValueError(f"normalization must be one of {KINDS}, got {kind!r}")
    if kind in RELATIVE:
        offset, span = (float(v) for v in relative)
        if not span > 0:
            raise ValueError(f"the {kind} normalisation needs a span > 0, got {span!r}")
        depth = "(r - rho) / (0.1 rho)" if kind == "scaled" else "r - rho"
        return {
            "kind": kind,
            "lo": -offset,
            "hi": span - offset,
            "miss": "zero",
            "miss_value": 0.0,
            "n_beams": split.geometry.n_beams,
            "fitted_on": "train",
            "n_scans": len(split),
            "formula": f"x = ({depth} - lo) / (hi - lo) for a return, rho the scan's nearest; a miss 0",
        }
    if miss not in MISSES:
        raise ValueError(f"miss must be one of {MISSES}, got {miss!r}")
    if len(split) == 0:
        raise ValueError("cannot fit the normalisation on an empty training split")
    n_beams = split.geometry.n_beams
    table = split.codec.table(miss=0.0, dtype=np.float64)  # monotonic in the code: min/max on codes
    hit = split.ranges != MISS
    codes = split.ranges[hit]
    if kind == "global":
        # A zero (a miss, or a beam outside a scan's run) exists unless every beam of every scan hit.
        has_zero = bool((split.count < n_beams).any() or not hit.all())
        lo, hi = float(table[codes.min()]), float(table[codes.max()])
        if has_zero and miss == "zero":
            lo, hi = min(lo, 0.0), max(hi, 0.0)
    else:
        within = np.arange(len(split.ranges)) - np.repeat(split.offset, split.count)
        col = (np.repeat(split.first, split.count) + within)[hit]
        hi_code = np.zeros(n_beams, np.int64)
        np.maximum.at(hi_code, col, codes)
        lo_code = np.full(n_beams, int(MISS), np.int64)
        np.minimum.at(lo_code, col, codes)
        hits_per_beam = np.bincount(col, minlength=n_beams)
        lo_b = np.where(hits_per_beam > 0, table[np.minimum(lo_code, int(MISS) - 1)], 0.0)
        if miss == "zero":
            lo_b = np.where(hits_per_beam < len(split), np.minimum(lo_b, 0.0), lo_b)
        hi_b = np.where(hits_per_beam > 0, table[hi_code], 0.0)
        if miss == "far":  # a beam never hit sees only misses: its input is 1 like every miss
            far = float(table[codes.max()])
            hi_b = np.where(hits_per_beam > 0, hi_b, far)
            lo_b = np.where(hits_per_beam > 0, lo_b, 0.0)
        lo, hi = lo_b.tolist(), hi_b.tolist()
    miss_value = 0.0 if miss == "zero" else float(np.max(hi))
    return {
        "kind": kind,
        "lo": lo,
        "hi": hi,
        "miss": miss,
        "miss_value": miss_value,
        "n_beams": n_beams,
        "fitted_on": "train",
        "n_scans": len(split),
        "formula": FORMULA,
    }


def save(norm: dict, directory) -> Path:
    path = Path(directory) / FILENAME
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, norm)
    return path


def load(path) -> dict:
    """A normalisation JSON (a file, or a model folder holding ``normalization.json``)."""
    path = Path(path)
    if path.is_dir():
        path = path / FILENAME
    return json.loads(path.read_text())
