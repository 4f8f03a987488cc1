"""An element's life: confirmation, deletion, and knowing when it cannot be seen.

Policy objects with one method each, so that the map's loop names the verb and a user can swap
the rule (paper: the deletion rule is not given; these are the project's). All work on the map's
stacked bookkeeping arrays, one entry per element.

- :class:`Confirmer`: tentative -> confirmed after ``n_hits`` hits within the last ``m_scans``
  scans in which the element could have been seen.
- :class:`Deleter`: delete when neither updated nor predictably occluded for more than
  ``max_age`` seconds, when the trace of the position covariance passes ``max_position_trace``,
  or a tentative element after ``max_tentative_misses`` consecutive misses.
- :class:`DuplicateTest`: two elements whose centres are closer than ``fraction`` of the larger
  one's major radius describe one object (the second was born while the first was briefly
  lost); the one with fewer hits goes. Without it, each hides the other from the occlusion
  test and both live on.
- :class:`OcclusionTest`: an element is predictably occluded when a nearer return lies along
  enough of its bearings in the scan (or those bearings are outside the field of view or its
  near side is beyond ``range_max``). The map counts such an element as neither hit nor missed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ellipsemap.geometry import wrap_angle
from ellipsemap.mapping.element import E_T
from ellipsemap.sensor import ray_ellipse_range


def popcount(history) -> np.ndarray:
    """Number of set bits of each uint64 in ``history``."""
    h = np.ascontiguousarray(np.asarray(history, dtype=np.uint64).reshape(-1))
    return np.unpackbits(h.view(np.uint8).reshape(-1, 8), axis=1).sum(1)


@dataclass(frozen=True)
class Confirmer:
    n_hits: int
    m_scans: int

    @property
    def window(self) -> np.uint64:
        """Bit mask of the last ``m_scans`` scans (bit 0 the latest)."""
        return np.uint64((1 << self.m_scans) - 1)

    def confirmed(self, history) -> np.ndarray:
        """Which elements reach ``n_hits`` hits in their last ``m_scans`` scans (bit 1 = hit)."""
        return popcount(np.asarray(history, dtype=np.uint64) & self.window) >= self.n_hits


@dataclass(frozen=True)
class Deleter:
    max_age: float
    max_position_trace: float
    max_tentative_misses: int

    def expired(self, stamp, last_explained, P) -> np.ndarray:
        """Mask of the elements unseen for more than ``max_age`` at ``stamp`` (s) or whose
        position covariance ``P`` (n, 8, 8) has grown past ``max_position_trace``."""
        P = np.asarray(P)
        stale = stamp - np.asarray(last_explained) > self.max_age
        trace = P[:, E_T, E_T].trace(axis1=1, axis2=2) if len(P) else np.zeros(0)
        return stale | ~(trace <= self.max_position_trace)  # a non-finite trace is lost too

    def to_delete(self, stamp, last_explained, P, confirmed, misses) -> np.ndarray:
        """Mask of the elements to delete at ``stamp`` (s); ``P`` (n, 8, 8)."""
        failed = ~np.asarray(confirmed, bool) & (np.asarray(misses) >= self.max_tentative_misses)
        return self.expired(stamp, last_explained, P) | failed


@dataclass(frozen=True)
class DuplicateTest:
    fraction: float

    def to_delete(self, t, major_radius, hits) -> np.ndarray:
        """Mask of the elements that duplicate another one with more hits (ties: the older stays)."""
        t, r, hits = np.asarray(t).reshape(-1, 2), np.asarray(major_radius), np.asarray(hits)
        n = len(t)
        if n < 2 or self.fraction <= 0:
            return np.zeros(n, dtype=bool)
        d = np.linalg.norm(t[:, None, :] - t[None, :, :], axis=-1)
        close = d < self.fraction * np.maximum(r[:, None], r[None, :])
        np.fill_diagonal(close, False)
        order = np.arange(n)
        # i loses to j when j has more hits, or as many and is older (lower index)
        more = hits[None, :] > hits[:, None]
        older = (hits[None, :] == hits[:, None]) & (order[None, :] < order[:, None])
        return (close & (more | older)).any(axis=1)


@dataclass(eq=False)
class OcclusionTest:
    """Predictable occlusion from one scan; ``occluded`` is what ``SemanticMap.step`` takes.

    ``ranges`` (n_beams,) with NaN for no return, beam ``i`` at ``angle_min + i * angle_increment``.
    An element (in the sensor frame) spans the bearings of its bounding circle (radius
    ``max(rx, ry)``); a beam there is blocked when it returns nearer than the circle's near side
    by ``margin``, or lies outside the field of view. Occluded when at least ``min_fraction`` of
    the bearings are blocked, or when the near side is beyond ``range_max`` (if given).
    """

    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    margin: float
    min_fraction: float
    range_max: float | None = None

    @classmethod
    def from_geometry(cls, ranges, geometry, margin, min_fraction) -> "OcclusionTest":
        """From anything with ``angle_min``, ``angle_increment`` (``range_max``): a LaserScan, say."""
        return cls(
            np.asarray(ranges, dtype=np.float64),
            float(geometry.angle_min),
            float(geometry.angle_increment),
            margin,
            min_fraction,
            getattr(geometry, "range_max", None),
        )

    def occluded(self, z_pred) -> np.ndarray:
        """Which predicted detections ``z_pred`` (m, 5) (sensor frame) cannot be seen in this scan."""
        z = np.asarray(z_pred, dtype=np.float64).reshape(-1, 5)
        ranges = np.asarray(self.ranges, dtype=np.float64)
        angles = self.angle_min + self.angle_increment * np.arange(ranges.size)
        d = np.hypot(z[:, 0], z[:, 1])
        rb = np.maximum(z[:, 3], z[:, 4])
        outside = d > rb  # the sensor is not inside the element
        half = np.arcsin(np.clip(rb / np.where(outside, d, 1.0), 0.0, 1.0))
        bearing = np.arctan2(z[:, 1], z[:, 0])
        spans = np.abs(wrap_angle(angles[None, :] - bearing[:, None])) <= half[:, None]
        near = (d - rb - self.margin)[:, None]
        with np.errstate(invalid="ignore"):
            blocked = (spans & (ranges[None, :] < near)).sum(1)
        nominal = np.maximum(2.0 * half / abs(self.angle_increment), spans.sum(1))
        beyond_fov = np.maximum(nominal - spans.sum(1), 0.0)
        fraction = (blocked + beyond_fov) / np.maximum(nominal, 1.0)
        occluded = outside & (fraction >= self.min_fraction)
        if self.range_max is not None:
            occluded |= outside & (d - rb > self.range_max)
        return occluded

    def hidden_fraction(self, z) -> np.ndarray:
        """(K,) the share of the beams that the ellipses ``z`` (K, 5) (sensor frame) would cover
        whose return in this scan is nearer than the ellipse by ``margin``: how much of each
        object a nearer one hides (1 where the ellipse covers no beam)."""
        z = np.asarray(z, dtype=np.float64).reshape(-1, 5)
        ranges = np.asarray(self.ranges, dtype=np.float64)
        angles = self.angle_min + self.angle_increment * np.arange(ranges.size)
        expected = ray_ellipse_range(angles[None, :], z[:, None, :])  # (K, n) NaN off the ellipse
        covered = np.isfinite(expected)
        with np.errstate(invalid="ignore"):
            blocked = covered & (ranges[None, :] < expected - self.margin)
        n = covered.sum(1)
        return np.where(n > 0, blocked.sum(1) / np.maximum(n, 1), 1.0)
