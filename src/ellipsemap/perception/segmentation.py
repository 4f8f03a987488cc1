"""Component 3: segmentation of a scan into clusters of one object each.

Adaptive breakpoint detector (Borges and Aldon, 2004): two successive returns ``n-1, n``
(beams ``dphi`` apart, misses between them allowed up to ``max_gap`` beams) belong to the
same cluster when their distance is below

    D_max = r_{n-1} sin(dphi) / sin(lambda - dphi) + 3 sigma_r,

the gap a surface at incidence ``lambda`` would leave, plus the range noise. A tight ``lambda``
splits objects a few cm apart, but it also cuts the outermost returns of an object seen at
grazing incidence off as a fragment too small to be an object. So a fragment of fewer than
``min_hits`` returns rejoins its neighbour when their gap passes the looser ``lambda_join``
(hysteresis): two legs side by side stay apart, an ellipse keeps its edge. A *barrier* beam between
them (``near_breaks``: a reading nearer than the range window, such as a Hokuyo's error code at
an object's edge or REP 117's -inf, "too close") splits them whatever their distance: it is no
miss, something was seen there, so the gap is not a dropout inside one object. Each cluster is
returned as a full-length scan, NaN outside it (what the detector takes). Clusters with too
few returns, larger than the largest ellipse the detector knows (walls), or cut by the edge
of the field of view are refused and counted. A cluster whose neighbouring return (across
the breakpoint) is nearer than its own edge is flagged ``occluded``: something in front may
hide part of it, so its detection is not a whole view of the object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ellipsemap.sensor import LidarGeometry

REFUSALS = ("few_hits", "oversize", "fov_edge", "too_many")


@dataclass(frozen=True)
class Segment:
    first: int  # first beam of the cluster
    last: int  # last beam (inclusive)
    hits: int  # returns in it
    extent: float  # diagonal of its points' bounding box (m)
    range: float  # nearest return (m)
    occluded: bool = False  # a nearer return right beside it: the object may be cut off


@dataclass
class Segmentation:
    segments: list[Segment]
    scans: np.ndarray  # (K, n_beams), NaN outside each cluster
    refused: dict = field(default_factory=lambda: dict.fromkeys(REFUSALS, 0))


@dataclass(frozen=True)
class AdaptiveBreakpointSegmenter:
    geometry: LidarGeometry
    lambda_deg: float = 20.0  # incidence angle of the breakpoint threshold
    lambda_join_deg: float | None = 8.0  # a fragment under min_hits rejoins across this one (None: never)
    sigma_r: float = 0.01  # range noise sd (m)
    max_gap: int = 2  # misses allowed inside a cluster (beams)
    min_hits: int = 5  # fewer returns: refused (the detector was trained on >= 5)
    max_extent: float = 1.2  # larger clusters (walls) are refused (m); 2 rx_max = 1 m + noise
    drop_fov_edge: bool = True  # refuse clusters touching the first or last beam
    max_segments: int = 32  # keep the nearest ones

    def __post_init__(self):
        if not 0.0 < self.lambda_deg < 90.0:
            raise ValueError(f"perception.lambda_deg={self.lambda_deg!r} must lie in (0, 90) deg")
        join = self.lambda_join_deg
        if join is not None and not 0.0 < join <= self.lambda_deg:
            raise ValueError(
                f"perception.lambda_join_deg={join!r} must lie in (0, lambda_deg={self.lambda_deg:g}] deg "
                "(the looser angle a fragment rejoins across), or null to never rejoin"
            )

    def breaks(self, ranges: np.ndarray, barriers: np.ndarray | None = None):
        """Indices of the returns and a boolean per return: does a new cluster start here?
        ``barriers`` (n_beams,): beams that split any cluster across them."""
        g = self.geometry
        idx = np.flatnonzero(np.isfinite(ranges))
        if len(idx) == 0:
            return idx, np.zeros(0, bool)
        r = ranges[idx]
        a = g.angles[idx]
        x, y = r * np.cos(a), r * np.sin(a)
        gap = np.diff(idx)
        dist = np.hypot(np.diff(x), np.diff(y))
        hard = gap > self.max_gap + 1
        if barriers is not None and len(idx) > 1:
            seen = np.concatenate([[0], np.cumsum(barriers)])  # barriers in beams [0, k)
            hard |= seen[idx[1:]] - seen[idx[:-1] + 1] > 0
        split = hard | self._beyond(r[:-1], gap, dist, self.lambda_deg)
        if self.lambda_join_deg is not None and split.any():
            joinable = ~(hard | self._beyond(r[:-1], gap, dist, self.lambda_join_deg)) & split
            split = self._rejoin_fragments(split, joinable, dist)
        return idx, np.concatenate([[True], split])

    def _beyond(self, r, gap, dist, lambda_deg) -> np.ndarray:
        """Per link between successive returns: is their distance beyond D_max at ``lambda_deg``?"""
        dphi = gap * self.geometry.angle_increment
        lam = math.radians(lambda_deg)
        with np.errstate(divide="ignore", invalid="ignore"):
            d_max = r * np.sin(dphi) / np.sin(lam - dphi) + 3.0 * self.sigma_r
        return (dphi >= lam) | ~(dist <= d_max)

    def _rejoin_fragments(self, split, joinable, dist) -> np.ndarray:
        """Undo the breaks that leave a piece of fewer than ``min_hits`` returns, shortest joinable
        link first (a piece only grows, so a link passed over never qualifies later)."""
        split = split.copy()
        candidates = np.flatnonzero(joinable)
        if len(candidates) == 0:
            return split
        cuts = np.flatnonzero(split)  # cut k splits piece k from piece k + 1
        size = np.diff(np.concatenate([[0], cuts + 1, [len(split) + 1]])).tolist()
        parent = list(range(len(size)))

        def root(p):
            while parent[p] != p:
                parent[p] = parent[parent[p]]
                p = parent[p]
            return p

        for link in candidates[np.argsort(dist[candidates], kind="stable")]:
            k = int(np.searchsorted(cuts, link))
            left, right = root(k), root(k + 1)
            if size[left] < self.min_hits or size[right] < self.min_hits:
                parent[right] = left
                size[left] += size[right]
                split[link] = False
        return split

    def __call__(self, ranges: np.ndarray, barriers: np.ndarray | None = None) -> Segmentation:
        g = self.geometry
        ranges = np.asarray(ranges, dtype=np.float64)
        idx, start = self.breaks(ranges, barriers)
        refused = dict.fromkeys(REFUSALS, 0)
        kept = []
        if len(idx):
            label = np.cumsum(start) - 1
            bounds = np.flatnonzero(np.diff(np.concatenate([[-1], label, [label[-1] + 1]])))
            pts = g.to_points(ranges)
            for k in range(len(bounds) - 1):
                beams = idx[bounds[k] : bounds[k + 1]]
                if len(beams) < self.min_hits:
                    refused["few_hits"] += 1
                    continue
                p = pts[beams]
                extent = float(np.hypot(*(p.max(0) - p.min(0))))
                if extent > self.max_extent:
                    refused["oversize"] += 1
                    continue
                if self.drop_fov_edge and (beams[0] == 0 or beams[-1] == g.n_beams - 1):
                    refused["fov_edge"] += 1
                    continue
                before, after = bounds[k] - 1, bounds[k + 1]
                near = self.max_gap + 1  # the neighbour must be right beside the edge
                occluded = bool(
                    (
                        before >= 0
                        and beams[0] - idx[before] <= near
                        and ranges[idx[before]] < ranges[beams[0]]
                    )
                    or (
                        after < len(idx)
                        and idx[after] - beams[-1] <= near
                        and ranges[idx[after]] < ranges[beams[-1]]
                    )
                )
                kept.append(
                    Segment(
                        int(beams[0]),
                        int(beams[-1]),
                        len(beams),
                        extent,
                        float(ranges[beams].min()),
                        occluded,
                    )
                )
        if len(kept) > self.max_segments:
            kept.sort(key=lambda s: s.range)
            refused["too_many"] = len(kept) - self.max_segments
            kept = sorted(kept[: self.max_segments], key=lambda s: s.first)
        scans = np.full((len(kept), g.n_beams), np.nan)
        for k, s in enumerate(kept):
            scans[k, s.first : s.last + 1] = ranges[s.first : s.last + 1]
        return Segmentation(kept, scans, refused)
