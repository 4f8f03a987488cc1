"""From the one-pass detector's per-beam votes to objects: voting and non-maximum suppression.

Every return the net calls an object (objectness above ``threshold``) votes for an ellipse.
The strongest vote not yet taken is a seed; the untaken votes whose centres lie within
``radius`` times the seed's minor radius (at least ``min_radius``) are its object. An object of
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

from ellipsemap.geometry import canonical


@dataclass(frozen=True)
class GroupingConfig:
    """Every number of the grouping (``conf/runtime/detector.yaml``'s ``grouping``)."""

    threshold: float = 0.5
    radius: float = 0.6
    min_radius: float = 0.04
    min_votes: int = 3
    max_objects: int = 32
    occlusion_beams: int = 2

    @classmethod
    def from_dict(cls, d: dict | None) -> "GroupingConfig":
        d = dict(d or {})
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown grouping setting(s) {sorted(unknown)}; known: {sorted(names)}")
        cfg = cls(**d)
        if not 0.0 < cfg.threshold < 1.0:
            raise ValueError(f"grouping.threshold={cfg.threshold} must be in (0, 1)")
        if cfg.radius <= 0 or cfg.min_radius < 0 or cfg.min_votes < 1 or cfg.max_objects < 1:
            raise ValueError(
                f"grouping needs radius > 0, min_radius >= 0, min_votes >= 1, max_objects >= 1 (got {cfg})"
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
    minor = np.minimum(ellipse[votes, 3], ellipse[votes, 4])
    free = np.ones(len(votes), bool)
    out, members, scores = [], [], []
    for i in range(len(votes)):
        if not free[i]:
            continue
        reach = max(cfg.min_radius, cfg.radius * minor[i])
        d2 = np.sum((centres - centres[i]) ** 2, axis=1)
        take = free & (d2 <= reach * reach)
        free[i] = False
        if take.sum() < cfg.min_votes:
            continue
        free &= ~take
        beams = votes[take]
        out.append(_mean_ellipse(prob[beams], ellipse[beams]))
        members.append(np.sort(beams))
        scores.append(float(prob[beams].mean()))
        if len(out) == cfg.max_objects:
            break
    ellipses = canonical(np.array(out).reshape(-1, 5))
    occluded = np.array([_occluded(m, ranges, cfg.occlusion_beams) for m in members], bool)
    return Groups(ellipses, members, np.array(scores), occluded)


def _mean_ellipse(w, votes):
    """The weighted mean of ellipses ``(m, 5)``: centre, log radii, doubled-angle orientation."""
    w = w / w.sum()
    v = canonical(votes)
    t = w @ v[:, :2]
    log_r = w @ np.log(v[:, 3:5])
    aniso = w * (np.log(v[:, 3]) - np.log(v[:, 4]) + 1e-9)
    c, s = aniso @ np.cos(2 * v[:, 2]), aniso @ np.sin(2 * v[:, 2])
    return np.array([t[0], t[1], 0.5 * np.arctan2(s, c), *np.exp(log_r)])


def _occluded(beams, ranges, reach):
    """A return nearer than the object's edge return within ``reach`` beams outside its span."""
    first, last = int(beams[0]), int(beams[-1])
    n = len(ranges)
    for edge, side in (
        (first, range(first - 1, first - 1 - reach, -1)),
        (last, range(last + 1, last + 1 + reach)),
    ):
        near = [ranges[j] for j in side if 0 <= j < n and np.isfinite(ranges[j])]
        if near and min(near) < ranges[edge]:
            return True
    return False
