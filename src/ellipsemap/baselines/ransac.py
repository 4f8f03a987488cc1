"""The paper's RANSAC baseline (Table V: "RANSAC, 3-point candidates, inlier refit").

Choice (the paper gives no more than "3-point candidates"): a minimal candidate is the circle
through 3 hit points drawn at random (3 points fix a circle, not an ellipse); candidates whose
radius lies outside the radius bounds are dropped; a candidate's score is its number of
inliers (points within ``inlier_threshold`` of the circle), ties broken by the smaller sum of
squared inlier distances. The best candidate's inliers are refitted with the least-squares
ellipse fit (``least_squares.fit_algebraic``) started from the candidate circle. When no
candidate has ``min_hits`` inliers, all hits are refitted (the fit then equals least squares
from the circle start). The RNG is seeded per call with ``seed``: a scan's result does not
depend on what was fitted before it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._common import Detector, Hits
from .least_squares import fit_algebraic


def circles_through(p1, p2, p3):
    """Circumcircles ``(K, 3) = [cx, cy, r]`` of point triples ``(K, 2)`` each; NaN if collinear."""
    ax, ay = p1[:, 0], p1[:, 1]
    bx, by = p2[:, 0] - ax, p2[:, 1] - ay
    cx, cy = p3[:, 0] - ax, p3[:, 1] - ay
    d = 2.0 * (bx * cy - by * cx)
    b2, c2 = bx * bx + by * by, cx * cx + cy * cy
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = (cy * b2 - by * c2) / d
        uy = (bx * c2 - cx * b2) / d
    r = np.hypot(ux, uy)
    return np.stack([ux + ax, uy + ay, r], axis=-1)


@dataclass(kw_only=True)
class RansacDetector(Detector):
    """RANSAC of 3-point circle candidates + least-squares inlier refit (``conf/detector/ransac.yaml``)."""

    name = "ransac"
    n_iterations: int = 100
    inlier_threshold: float = 0.03  # m; 3 sd of the dataset's range noise
    seed: int = 0
    radius_min: float = 0.01  # bounds of the candidates and of the refit
    radius_max: float = 0.5
    method: str = "dogbox"
    max_nfev: int = 200
    tol: float = 1e-8

    def _fit(self, hits: Hits, geometry) -> np.ndarray:
        pts = hits.points
        m = len(pts)
        rng = np.random.default_rng(self.seed)
        # K triples of distinct indices: the 3 smallest of M random keys per row
        triples = np.argpartition(rng.random((self.n_iterations, m)), 2, axis=1)[:, :3]
        circ = circles_through(pts[triples[:, 0]], pts[triples[:, 1]], pts[triples[:, 2]])
        with np.errstate(invalid="ignore"):
            keep = np.isfinite(circ[:, 2]) & (circ[:, 2] >= self.radius_min) & (circ[:, 2] <= self.radius_max)
        circ = circ[keep]
        best_inliers = None
        start = None
        if len(circ):
            dist = np.abs(
                np.hypot(pts[None, :, 0] - circ[:, None, 0], pts[None, :, 1] - circ[:, None, 1])
                - circ[:, None, 2]
            )
            inl = dist < self.inlier_threshold
            count = inl.sum(axis=1)
            sse = np.where(inl, dist * dist, 0.0).sum(axis=1)
            k = np.lexsort((sse, -count))[0]
            if count[k] >= self.min_hits:
                best_inliers = inl[k]
                cx, cy, r = circ[k]
                # x axis along the visible arc (perpendicular to the centre's bearing)
                start = [cx, cy, np.arctan2(cy, cx) + np.pi / 2, r, 0.999 * r]
        if best_inliers is None:
            best_inliers = np.ones(m, dtype=bool)
            mid = pts.mean(axis=0)
            r = float(np.clip(np.std(pts, axis=0).max(), self.radius_min, self.radius_max))
            cx, cy = mid + mid / max(np.linalg.norm(mid), 1e-12) * r  # behind the arc
            start = [cx, cy, np.arctan2(cy, cx) + np.pi / 2, r, 0.999 * r]
        return fit_algebraic(
            pts[best_inliers], start, (self.radius_min, self.radius_max), self.method, self.max_nfev, self.tol
        )
