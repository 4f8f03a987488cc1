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

from dataclasses import dataclass, fields

import numpy as np

from ellipsemap.geometry import wrap_half
from ellipsemap.settings import check_settings, setting

SOURCE = "conf/runtime/grouping.yaml over the model card's grouping, or scan_net.grouping in training"


@dataclass(frozen=True)
class GroupingConfig:
    """Every number of the grouping: ``scan_net.grouping``, written into the model card;
    ``conf/runtime/grouping.yaml`` overrides it at run time."""

    threshold: float = setting("(0, 1)", 0.3, note="objectness")
    radius: float = setting("(0, 100]", 1.3, note="times the seed's minor radius")
    min_reach: float = setting("[0, 1e3]", 0.04, note="m")
    min_votes: int = setting("[1, 1e5]", 3, note="votes")
    max_objects: int = setting("[1, 1e5]", 32, note="objects per scan")
    # a few beams: far more and every object lies that near a nearer return or the field of view's edge
    occlusion_beams: int = setting("[0, 100]", 1, note="beams")

    def __post_init__(self):
        check_settings(self, "grouping", source=SOURCE)

    @classmethod
    def from_dict(cls, d: dict | None) -> "GroupingConfig":
        d = dict(d or {})
        names = [f.name for f in fields(cls)]
        unknown = set(d) - set(names)
        if unknown:
            raise ValueError(f"unknown grouping setting(s) {sorted(unknown)}; known: {sorted(names)}")
        return cls(**d)


@dataclass
class Groups:
    ellipses: np.ndarray  # (K, 5) canonical, sensor frame
    members: list  # K arrays of beam indices
    score: np.ndarray  # (K,) mean objectness of the votes
    occluded: np.ndarray  # (K,) bool: a nearer return beside the object's beams (it may be cut off)


def group_votes(prob, ellipse, ranges, cfg: GroupingConfig = GroupingConfig()) -> Groups:
    """``prob (n,)`` objectness, ``ellipse (n, 5)`` each beam's vote, ``ranges (n,)`` the scan
    (NaN = miss) -> the objects of one scan."""
    prob, ranges = np.asarray(prob), np.asarray(ranges)
    votes = np.flatnonzero(prob > cfg.threshold)  # the few beams that vote, before any other work
    vote = np.asarray(ellipse).take(votes, axis=0).astype(np.float64)
    # a NaN or inf in a vote or its range makes the sum non-finite (inf - inf: NaN, not a warning);
    # a NaN radius fails the > 0
    with np.errstate(invalid="ignore", over="ignore"):
        ok = np.isfinite(vote @ _ONES + ranges.take(votes)) & (np.minimum(vote[:, 3], vote[:, 4]) > 0)
    if not ok.all():
        votes, vote = votes[ok], vote[ok]
    p = prob.take(votes).astype(np.float64)
    order = np.argsort(-p, kind="stable")
    votes, p = votes.take(order), p.take(order)
    cols = np.ascontiguousarray(vote.T).take(order, axis=1)  # (5, m): one contiguous row per field
    label = _seed_and_take(cols, cfg)
    kept = np.flatnonzero(label >= 0)
    if len(kept) == 0:
        return Groups(np.zeros((0, 5)), [], np.zeros(0), np.zeros(0, bool))
    kept = kept.take(np.argsort(label.take(kept) * len(prob) + votes.take(kept)))  # by object, then beam
    beams, label, p, cols = votes.take(kept), label.take(kept), p.take(kept), cols.take(kept, axis=1)
    counts = np.bincount(label)
    ends = np.cumsum(counts)
    starts = ends - counts
    total, ellipses = _mean_ellipses(p, cols, starts)
    members = [beams[i:j] for i, j in zip(starts.tolist(), ends.tolist())]
    occluded = _occluded(beams.take(starts), beams.take(ends - 1), ranges, cfg.occlusion_beams)
    return Groups(ellipses, members, total / counts, occluded)


_ONES = np.ones(5)


def _seed_and_take(cols, cfg: GroupingConfig) -> np.ndarray:
    """The object of each vote (``cols (5, m)``, sorted by objectness), -1 for none: the strongest
    vote not yet taken seeds an object and takes the untaken votes within its reach; a seed of
    fewer than ``min_votes`` takes nothing and leaves the pool. The pool shrinks as it goes, so
    the cost is the objects times the votes still untaken."""
    label = np.full(cols.shape[1], -1)
    centre = cols[0] + 1j * cols[1]
    reach = np.maximum(cfg.min_reach, cfg.radius * np.minimum(cols[3], cols[4]))
    pool = np.arange(cols.shape[1])  # untaken votes, strongest first
    k = 0
    while k < cfg.max_objects and len(pool):
        seed = pool[0]
        near = np.abs(centre.take(pool) - centre[seed]) <= reach[seed]  # the seed takes itself
        if np.count_nonzero(near) < cfg.min_votes:
            pool = pool[1:]
            continue
        label[pool[near]] = k
        pool = pool[~near]
        k += 1
    return label


def _mean_ellipses(w, cols, starts):
    """The weighted mean of the votes (``cols (5, m)``), grouped by object from ``starts``:
    centre, log radii, and the doubled-angle orientation weighted by each vote's anisotropy ->
    each object's total weight and its canonical ellipse."""
    log_rx, log_ry = np.log(cols[3]), np.log(cols[4])
    ratio = log_rx - log_ry
    # a vote with ry > rx is its canonical form turned by pi/2, which flips the doubled-angle
    # vector: the signed log ratio weighs it by its anisotropy and turns it back at once
    aniso = w * (ratio + np.copysign(1e-9, ratio))
    two_psi = 2.0 * cols[2]
    terms = np.empty((7, len(w)))
    terms[0] = w
    np.multiply(cols[:2], w, out=terms[1:3])
    np.multiply(np.maximum(log_rx, log_ry), w, out=terms[3])
    np.multiply(np.minimum(log_rx, log_ry), w, out=terms[4])
    np.multiply(np.cos(two_psi), aniso, out=terms[5])
    np.multiply(np.sin(two_psi), aniso, out=terms[6])
    sums = np.add.reduceat(terms, starts, axis=1)
    total = sums[0]
    mean = sums[1:5] / total
    out = np.empty((len(starts), 5))
    out[:, 0] = mean[0]
    out[:, 1] = mean[1]
    out[:, 2] = wrap_half(0.5 * np.arctan2(sums[6], sums[5]))
    out[:, 3:5] = np.exp(mean[2:4]).T
    return total, out


def _occluded(first, last, ranges, reach) -> np.ndarray:
    """Per object of beams ``first..last``: a return nearer than its edge return within ``reach``
    beams outside its span, or the span within ``reach`` beams of the field of view's edge (what
    lies beyond is unseen)."""
    n = len(ranges)
    out = (first < reach) | (last > n - 1 - reach)
    if reach == 0 or len(first) == 0:
        return out
    step = np.arange(1, reach + 1)
    before, after = first[:, None] - step, last[:, None] + step
    out |= ((before >= 0) & (ranges.take(before, mode="clip") < ranges[first][:, None])).any(axis=1)
    out |= ((after < n) & (ranges.take(after, mode="clip") < ranges[last][:, None])).any(axis=1)
    return out
