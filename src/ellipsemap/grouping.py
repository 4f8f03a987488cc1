"""From the one-pass detector's per-beam votes to objects: voting and non-maximum suppression.

Every return the net calls an object (objectness above ``threshold``) votes for an ellipse.
The strongest vote not yet taken is a seed; the untaken votes whose centres lie within
``radius`` times the seed's minor radius (at least ``min_reach``) are its object. An object of
fewer than ``min votes`` is dropped (a stray vote), its seed kept from seeding again. The
object's ellipse is the objectness-weighted mean of its votes: centre, log radii, and the
orientation as the doubled-angle vector weighted by the vote's anisotropy (a near-circle's psi
says nothing). Two objects side by side are two clusters of centres even when their returns
form one contiguous run: this is what segmentation cannot separate.

numpy only (the runtime); the cost grows with the votes, not the beams.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ellipsemap.geometry import canonical


@dataclass(frozen=True)
class GroupingConfig:
    """Every number of the grouping: ``scan_net.grouping``, written into the model card;
    ``conf/runtime/grouping.yaml`` overrides it at run time."""

    threshold: float = 0.5
    radius: float = 1.3
    min_reach: float = 0.04
    min_votes: int = 4
    max_objects: int = 32
    occlusion_beams: int = 2

    @classmethod
    def from_dict(cls, d: dict | None) -> "GroupingConfig":
        d = dict(d or {})
        names = [f.name for f in fields(cls)]
        unknown = set(d) - set(names)
        if unknown:
            raise ValueError(f"unknown grouping setting(s) {sorted(unknown)}; known: {sorted(names)}")
        kinds = {f.name: (int if f.type in ("int", int) else float) for f in fields(cls)}
        values = {}
        for k, v in d.items():
            number = kinds[k](v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None
            if number is None or number != v or not math.isfinite(number):
                raise ValueError(f"grouping.{k}={v!r} must be a finite {kinds[k].__name__}")
            values[k] = number
        cfg = cls(**values)
        if not 0.0 < cfg.threshold < 1.0:
            raise ValueError(f"grouping.threshold={cfg.threshold} must be in (0, 1)")
        if (
            cfg.radius <= 0
            or cfg.min_reach < 0
            or cfg.min_votes < 1
            or cfg.max_objects < 1
            or cfg.occlusion_beams < 0
        ):
            raise ValueError(
                "grouping needs radius > 0, min_reach >= 0, min_votes >= 1, max_objects >= 1 and "
                f"occlusion_beams >= 0 (got {cfg})"
            )
        return cfg


@dataclass
class Groups:
    ellipses: np.ndarray  # (K, 5) canonical, sensor frame
    members: list  # K arrays of beam indices
    score: np.ndarray  # (K,) mean objectness of the votes
    occluded: np.ndarray  # (K,) bool: a nearer return beside the object's beams (it may be cut off)


def group_votes(prob, ellipse, ranges, cfg: GroupingConfig = GroupingConfig()) -> Groups:
    """``prob (n,)`` objectness, ``ellipse (n, 5)`` each beam's vote, ``ranges (n,)`` the scan
    (NaN = miss) -> the objects of one scan."""
    prob = np.asarray(prob, np.float64)
    ellipse = np.asarray(ellipse, np.float64)
    ranges = np.asarray(ranges, np.float64)
    with np.errstate(invalid="ignore"):
        ok = (prob > cfg.threshold) & np.isfinite(ranges) & np.all(np.isfinite(ellipse), axis=1)
        ok &= (ellipse[:, 3] > 0) & (ellipse[:, 4] > 0)
    votes = np.flatnonzero(ok)
    votes = votes[np.argsort(-prob[votes], kind="stable")]
    centres = ellipse[votes, :2]
    reach = np.maximum(cfg.min_reach, cfg.radius * np.minimum(ellipse[votes, 3], ellipse[votes, 4]))
    free = np.ones(len(votes), bool)
    label = np.full(len(votes), -1)
    k = 0
    while k < cfg.max_objects and free.any():  # seeds in order of objectness, once per object
        i = int(np.argmax(free))
        free[i] = False
        d = centres - centres[i]
        take = free & (d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= reach[i] * reach[i])
        take[i] = True
        if take.sum() < cfg.min_votes:
            continue
        free &= ~take
        label[take] = k
        k += 1
    kept = label >= 0
    beams, label = votes[kept], label[kept]
    ellipses = canonical(_mean_ellipses(prob[beams], ellipse[beams], label, k))
    order = np.lexsort((beams, label))
    counts = np.bincount(label, minlength=k)
    members = np.split(beams[order], np.cumsum(counts)[:-1]) if k else []
    score = np.bincount(label, prob[beams], minlength=k) / np.maximum(counts, 1)
    occluded = _occluded(members, ranges, cfg.occlusion_beams)
    return Groups(ellipses, members, score, occluded)


def _mean_ellipses(w, votes, label, k):
    """The weighted mean of the votes ``(m, 5)`` of each of ``k`` objects: centre, log radii,
    and the doubled-angle orientation weighted by each vote's anisotropy."""
    if k == 0:
        return np.zeros((0, 5))
    v = canonical(votes)
    total = np.bincount(label, w, minlength=k)

    def mean(x):
        return np.bincount(label, w * x, minlength=k) / total

    log_rx, log_ry = np.log(v[:, 3]), np.log(v[:, 4])
    aniso = w * (log_rx - log_ry + 1e-9)
    c = np.bincount(label, aniso * np.cos(2 * v[:, 2]), minlength=k)
    s = np.bincount(label, aniso * np.sin(2 * v[:, 2]), minlength=k)
    return np.stack(
        [mean(v[:, 0]), mean(v[:, 1]), 0.5 * np.arctan2(s, c), np.exp(mean(log_rx)), np.exp(mean(log_ry))], 1
    )


def _occluded(members, ranges, reach) -> np.ndarray:
    """Per object: a return nearer than its edge return within ``reach`` beams outside its span,
    or the span within ``reach`` beams of the field of view's edge (what lies beyond is unseen)."""
    if not members:
        return np.zeros(0, bool)
    first = np.array([m[0] for m in members])
    last = np.array([m[-1] for m in members])
    n = len(ranges)
    out = (first < reach) | (last > n - 1 - reach)
    with np.errstate(invalid="ignore"):
        for step in range(1, reach + 1):
            before, after = first - step, last + step
            out |= (before >= 0) & (ranges[np.clip(before, 0, n - 1)] < ranges[first])
            out |= (after < n) & (ranges[np.clip(after, 0, n - 1)] < ranges[last])
    return out
