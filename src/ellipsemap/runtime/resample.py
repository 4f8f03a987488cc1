"""Scans of another LIDAR onto the model's beam layout, by angle.

Each target beam takes the source beam nearest in bearing, if that one lies within half a
source increment (and the source's field of view); otherwise it is a miss. No interpolation:
ranges interpolated across an object's edge would make points that are on nothing.
"""

from __future__ import annotations

import numpy as np

from ellipsemap.sensor import LidarGeometry


class Resampler:
    def __init__(self, source: LidarGeometry, target: LidarGeometry):
        self.source, self.target = source, target
        k = (target.angles - source.angle_min) / source.angle_increment
        idx = np.rint(k).astype(np.int64)
        self.valid = (idx >= 0) & (idx < source.n_beams) & (np.abs(k - idx) <= 0.5 + 1e-9)
        self.index = np.clip(idx, 0, source.n_beams - 1)

    @property
    def coverage(self) -> float:
        """Fraction of the target's beams that the source covers."""
        return float(self.valid.mean())

    def __call__(self, ranges) -> np.ndarray:
        r = np.asarray(ranges, dtype=np.float64)
        if r.shape[-1] != self.source.n_beams:
            raise ValueError(f"a scan of {r.shape[-1]} beams does not fit {self.source.describe()}")
        out = np.where(self.valid, r[..., self.index], np.nan)
        # the source's own window: its misses stay misses; a reading nearer than it (an error
        # code, a zero) becomes REP 117's -inf, "too close", which the front end does not bridge
        with np.errstate(invalid="ignore"):
            near = out < self.source.range_min
            out[~((out >= self.source.range_min) & (out <= self.source.range_max))] = np.nan
        out[near] = -np.inf
        return out
