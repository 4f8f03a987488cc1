"""Synthetic scans of one ellipse each, cast only along the beams that can see it.

A convex object seen from outside covers one contiguous run of beams, between the bearings
of its two tangents (``sensor.angular_extent``). Casting just that run, instead of all 1081
beams, is what makes 4M scans a minute's work. A candidate is rejected when:

- ``extent``: it reaches the sensor's half plane (spans >= 180 deg, or encloses the sensor);
- ``fov``: it is not wholly inside the field of view;
- ``range``: a beam sees it outside the range window (``range_min``, ``range_max``);
- ``hits``: fewer than ``min_hits`` returns after noise (a noisy return outside the window
  is a miss, as on the real sensor).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ellipsemap.data.distribution import EllipseDistribution
from ellipsemap.sensor import LidarGeometry, angular_extent, ray_ellipse_range

REJECTIONS = ("extent", "fov", "range", "hits")


@dataclass
class SparseScans:
    """Scans stored as one run of beams each: ``ranges[offset[i] : offset[i] + count[i]]`` are
    beams ``first[i] ...`` of scan ``i`` (NaN inside a run is a miss)."""

    first: np.ndarray  # (N,) int64
    count: np.ndarray  # (N,) int64
    ranges: np.ndarray  # (sum(count),) float64
    params: np.ndarray  # (N, 5) float64, canonical
    candidates: int = 0
    rejected: dict = field(default_factory=lambda: dict.fromkeys(REJECTIONS, 0))

    def __len__(self):
        return len(self.first)

    def dense(self, n_beams: int) -> np.ndarray:
        """``(N, n_beams)`` full-length scans, NaN outside each run."""
        out = np.full((len(self), n_beams), np.nan)
        owner, within = _runs(self.count)
        out[owner, self.first[owner] + within] = self.ranges
        return out


def _runs(lengths):
    """Owner index and position within its run for a ragged concatenation of runs."""
    owner = np.repeat(np.arange(len(lengths)), lengths)
    starts = np.cumsum(lengths) - lengths
    return owner, np.arange(int(lengths.sum())) - starts[owner]


def synthesize_batch(
    rng, n_candidates, geometry: LidarGeometry, dist: EllipseDistribution, noise_sd: float, min_hits: int
) -> SparseScans:
    """Draw ``n_candidates`` ellipses and keep the scans that pass every rejection test."""
    params = dist.sample(rng, n_candidates, geometry)
    rejected = dict.fromkeys(REJECTIONS, 0)

    lo, hi = angular_extent(params)
    ok = np.isfinite(lo)
    rejected["extent"] = int((~ok).sum())
    # Bearings into [angle_min, angle_min + 2 pi) so the extent compares with the field of view.
    shift = np.floor((np.where(ok, lo, 0.0) - geometry.angle_min) / (2 * np.pi)) * (2 * np.pi)
    lo, hi = lo - shift, hi - shift
    inside = ok & (lo >= geometry.angle_min) & (hi <= geometry.angle_max)
    rejected["fov"] = int((ok & ~inside).sum())

    keep = np.flatnonzero(inside)
    params, lo, hi = params[keep], lo[keep], hi[keep]
    first = np.ceil((lo - geometry.angle_min) / geometry.angle_increment).astype(np.int64)
    last = np.floor((hi - geometry.angle_min) / geometry.angle_increment).astype(np.int64)
    length = np.maximum(last - first + 1, 0)

    owner, within = _runs(length)
    beam = first[owner] + within
    true = ray_ellipse_range(geometry.angle_min + beam * geometry.angle_increment, params[owner])
    seen = np.isfinite(true)
    out_of_window = seen & ((true < geometry.range_min) | (true > geometry.range_max))
    bad_range = np.bincount(owner, out_of_window, minlength=len(keep)) > 0

    noisy = true + rng.normal(0.0, noise_sd, size=true.shape) if noise_sd > 0 else true.copy()
    hit = seen & (noisy >= geometry.range_min) & (noisy <= geometry.range_max)
    noisy[~hit] = np.nan
    n_hits = np.bincount(owner, hit, minlength=len(keep))
    rejected["range"] = int(bad_range.sum())
    accept = ~bad_range & (n_hits >= min_hits)
    rejected["hits"] = int((~bad_range & ~accept).sum())

    # Trim each kept run to its first and last return.
    big = np.iinfo(np.int64).max
    has_run = length > 0
    first_hit = np.full(len(keep), big)
    last_hit = np.full(len(keep), -1)
    np.minimum.at(first_hit, owner[hit], beam[hit])
    np.maximum.at(last_hit, owner[hit], beam[hit])
    accept &= has_run
    take = accept[owner] & (beam >= first_hit[owner]) & (beam <= last_hit[owner])
    return SparseScans(
        first=first_hit[accept],
        count=(last_hit - first_hit + 1)[accept],
        ranges=noisy[take],
        params=params[accept],
        candidates=n_candidates,
        rejected=rejected,
    )


def synthesize(rng, n, geometry, dist, noise_sd, min_hits, batch=65536) -> SparseScans:
    """Exactly ``n`` accepted scans, drawn in batches from ``rng`` (deterministic for a seed)."""
    parts, got = [], 0
    while got < n:
        size = int(min(batch, max(256, 1.3 * (n - got) + 16)))  # ~0.77 of candidates pass
        parts.append(synthesize_batch(rng, size, geometry, dist, noise_sd, min_hits))
        got += len(parts[-1])
        if got == 0 and len(parts) >= 8:
            rejected = {k: sum(p.rejected[k] for p in parts) for k in REJECTIONS}
            raise ValueError(
                f"no scan of {sum(p.candidates for p in parts)} candidates passes the rejection "
                f"tests ({rejected}): check the sensor and data config"
            )
    return _concat_truncate(parts, n)


def _concat_truncate(parts, n) -> SparseScans:
    first = np.concatenate([p.first for p in parts])[:n]
    count = np.concatenate([p.count for p in parts])[:n]
    ranges = np.concatenate([p.ranges for p in parts])[: int(count.sum())]
    params = np.concatenate([p.params for p in parts])[:n]
    # Bookkeeping for the card: candidates and rejections up to the last scan kept.
    rejected = {k: sum(p.rejected[k] for p in parts) for k in REJECTIONS}
    return SparseScans(first, count, ranges, params, sum(p.candidates for p in parts), rejected)
