"""Component 1: the range limiter, and an optional flight-arena box in world coordinates."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RangeLimiter:
    """Keep returns in ``[range_min, range_max]``; everything else (NaN, inf, <= 0, beyond the
    window: the paper limits the UTM-30LX's 30 m to 10 m) becomes a miss."""

    range_min: float = 0.1
    range_max: float = 10.0

    def __call__(self, ranges: np.ndarray) -> np.ndarray:
        r = np.array(ranges, dtype=np.float64, copy=True)
        with np.errstate(invalid="ignore"):
            r[~((r >= self.range_min) & (r <= self.range_max))] = np.nan
        return r


@dataclass(frozen=True)
class ArenaFilter:
    """Drop returns whose world point lies outside a box (walls, floor, ceiling of an arena).

    ``None`` for a bound means unbounded."""

    x: tuple | None = None
    y: tuple | None = None
    z: tuple | None = None

    @property
    def active(self) -> bool:
        return any(b is not None for b in (self.x, self.y, self.z))

    def keep(self, points_world: np.ndarray) -> np.ndarray:
        """Boolean mask over ``(n, 3)`` world points (NaN points are not kept)."""
        keep = np.all(np.isfinite(points_world), axis=-1)
        for axis, bounds in enumerate((self.x, self.y, self.z)):
            if bounds is not None:
                lo, hi = bounds
                with np.errstate(invalid="ignore"):
                    keep &= (points_world[..., axis] >= lo) & (points_world[..., axis] <= hi)
        return keep
