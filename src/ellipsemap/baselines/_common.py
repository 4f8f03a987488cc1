"""What every detector shares: hit extraction with the no-fit checks, and the batch loop."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from .. import geometry as geo
from ..sensor import LidarGeometry
from . import NoFit


class Hits(NamedTuple):
    """The returns of one segmented scan: beam indices, their angles, ranges and points ``(M, 2)``."""

    index: np.ndarray
    angles: np.ndarray
    ranges: np.ndarray
    points: np.ndarray


def extract_hits(ranges, geometry: LidarGeometry, min_hits: int = 5, collinear_tol: float = 1e-6) -> Hits:
    """The hits (finite, positive ranges) of a full-length segmented scan, or ``NoFit``.

    Raises ``ValueError`` (not ``NoFit``) when the scan's length does not match the geometry:
    that is a caller's bug, not a property of the segment. ``NoFit`` when there are fewer than
    ``min_hits`` hits or the hits are collinear (the smaller singular value of the centred
    points is below ``collinear_tol`` times the larger).
    """
    r = np.asarray(ranges, dtype=np.float64)
    if r.shape != (geometry.n_beams,):
        raise ValueError(
            f"a segmented scan must have shape ({geometry.n_beams},) for {geometry.describe()}, got {r.shape}"
        )
    with np.errstate(invalid="ignore"):
        index = np.flatnonzero(np.isfinite(r) & (r > 0))
    if len(index) < min_hits:
        raise NoFit(f"fewer than {min_hits} hits ({len(index)})")
    angles = geometry.angles[index]
    rr = r[index]
    points = np.stack([rr * np.cos(angles), rr * np.sin(angles)], axis=-1)
    sv = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    if not sv[0] > 0 or sv[1] <= collinear_tol * sv[0]:
        raise NoFit(
            f"collinear points ({len(index)} hits on a line: singular values {sv[0]:.3g}, {sv[1]:.3g})"
        )
    return Hits(index, angles, rr, points)


def finish(params, why: str = "fit diverged") -> np.ndarray:
    """Canonical form of a fitted ellipse, or ``NoFit`` when it is not finite and positive."""
    p = np.asarray(params, dtype=np.float64)
    if not (np.all(np.isfinite(p)) and p[geo.RX] > 0 and p[geo.RY] > 0):
        raise NoFit(f"{why}: {np.array2string(p, precision=4)}")
    return geo.canonical(p)


@dataclass(kw_only=True)
class Detector:
    """Base of the classical detectors: ``fit`` one segment, ``fit_batch`` many.

    Subclasses implement ``_fit(hits, geometry) -> (5,)`` (raising ``NoFit``) and set ``name``;
    ``fit`` and ``fit_batch`` add the hit extraction, its checks and the canonical form.
    """

    name: ClassVar[str] = "detector"
    min_hits: int = 5

    def fit(self, ranges, geometry: LidarGeometry | None = None) -> np.ndarray:
        """``[tx, ty, psi, rx, ry]`` (canonical, sensor frame) of one full-length segmented scan.

        Raises ``NoFit`` with the reason when there is no ellipse to give.
        """
        geometry = LidarGeometry() if geometry is None else geometry
        hits = extract_hits(ranges, geometry, self.min_hits)
        return finish(self._fit(hits, geometry))

    def fit_batch(self, segments, geometry: LidarGeometry | None = None, *, return_reasons: bool = False):
        """``(N, n_beams) -> (N, 5)``; a row is NaN where ``fit`` would raise ``NoFit``.

        With ``return_reasons`` also the list of ``NoFit`` messages (``None`` where it fitted).
        """
        geometry = LidarGeometry() if geometry is None else geometry
        seg = np.asarray(segments, dtype=np.float64)
        if seg.ndim != 2:
            raise ValueError(f"segments must be (N, n_beams), got shape {seg.shape}")
        out = np.full((len(seg), 5), np.nan)
        reasons: list[str | None] = [None] * len(seg)
        hits = {}
        for i, ranges in enumerate(seg):
            try:
                hits[i] = extract_hits(ranges, geometry, self.min_hits)
            except NoFit as exc:
                reasons[i] = str(exc)
        for i, fitted in zip(hits, self._fit_many(list(hits.values()), geometry)):
            try:
                if isinstance(fitted, NoFit):
                    raise fitted
                out[i] = finish(fitted)
            except NoFit as exc:
                reasons[i] = str(exc)
        return (out, reasons) if return_reasons else out

    # the runtime Detector's verb, so the evaluate stage can treat all detectors alike
    def detect(self, segments, geometry: LidarGeometry | None = None) -> np.ndarray:
        return self.fit_batch(segments, geometry)

    def _fit(self, hits: Hits, geometry: LidarGeometry) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def _fit_many(self, hits_list: list[Hits], geometry: LidarGeometry) -> list:
        """``_fit`` of each segment: its parameters, or the ``NoFit`` it raised. Detectors that
        vectorise over scans override this."""
        out = []
        for hits in hits_list:
            try:
                out.append(self._fit(hits, geometry))
            except NoFit as exc:
                out.append(exc)
        return out
