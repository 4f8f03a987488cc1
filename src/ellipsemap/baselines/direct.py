"""Closed-form ellipse-specific direct least-squares fit.

Fitzgibbon, Pilu & Fisher (1999), "Direct least square fitting of ellipses", in the numerically
stable partitioned form of Halir & Flusser (1998), "Numerically stable direct least squares
fitting of ellipses": minimise ``|D a|^2`` for the conic ``a = [A, B, C, D, E, F]``
(``A x^2 + B xy + C y^2 + D x + E y + F = 0``) subject to ``4AC - B^2 = 1``. The points are
centred and scaled first; the conic is turned into ``[tx, ty, psi, rx, ry]`` in closed form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import NoFit
from ._common import Detector, Hits

# inverse of the constraint block C1 = [[0, 0, 2], [0, -1, 0], [2, 0, 0]]
_C1_INV = np.array([[0.0, 0.0, 0.5], [0.0, -1.0, 0.0], [0.5, 0.0, 0.0]])


def fit_conic_direct(points) -> np.ndarray:
    """The ellipse-specific conic ``[A, B, C, D, E, F]`` (unit norm) through ``points (M, 2)``.

    ``NoFit`` if no eigenvector satisfies the ellipse constraint ``4AC - B^2 > 0``.
    """
    pts = np.asarray(points, dtype=np.float64)
    x, y = pts[:, 0], pts[:, 1]
    d1 = np.stack([x * x, x * y, y * y], axis=-1)  # quadratic part
    d2 = np.stack([x, y, np.ones_like(x)], axis=-1)  # linear part
    s1, s2, s3 = d1.T @ d1, d1.T @ d2, d2.T @ d2
    try:
        t = -np.linalg.solve(s3, s2.T)  # a2 = t a1
    except np.linalg.LinAlgError as exc:
        raise NoFit(f"collinear points (singular linear scatter: {exc})") from exc
    m = _C1_INV @ (s1 + s2 @ t)  # reduced scatter, eigenproblem M a1 = l a1
    _, vecs = np.linalg.eig(m)
    vecs = np.real(vecs)
    cond = 4.0 * vecs[0] * vecs[2] - vecs[1] ** 2
    ok = np.flatnonzero(cond > 0)
    if len(ok) == 0:
        raise NoFit("not an ellipse: no eigenvector with 4AC - B^2 > 0")
    cands = [np.concatenate([vecs[:, k], t @ vecs[:, k]]) for k in ok]
    dmat = np.concatenate([d1, d2], axis=-1)
    best = min(cands, key=lambda a: np.sum((dmat @ a) ** 2) / (4 * a[0] * a[2] - a[1] ** 2))
    return best / np.linalg.norm(best)


def conic_to_ellipse(conic) -> np.ndarray:
    """``[A, B, C, D, E, F]`` -> ``[tx, ty, psi, rx, ry]`` (``rx`` along ``psi``; not canonical)."""
    a, b, c, d, e, f = np.asarray(conic, dtype=np.float64)
    q = np.array([[a, b / 2], [b / 2, c]])
    if not np.linalg.det(q) > 0:
        raise NoFit("not an ellipse: 4AC - B^2 <= 0")
    centre = np.linalg.solve(2.0 * q, [-d, -e])
    fc = f + 0.5 * (d * centre[0] + e * centre[1])  # conic value at the centre
    lam, vec = np.linalg.eigh(q)
    r2 = -fc / lam
    if not np.all(r2 > 0):
        raise NoFit("not an ellipse: imaginary ellipse (empty conic)")
    rx, ry = np.sqrt(r2)
    psi = np.arctan2(vec[1, 0], vec[0, 0])
    return np.array([centre[0], centre[1], psi, rx, ry])


def fit_ellipse_direct(points) -> np.ndarray:
    """Direct fit of ``points (M, 2)`` with centring and scaling for conditioning."""
    pts = np.asarray(points, dtype=np.float64)
    mean = pts.mean(axis=0)
    scale = np.sqrt(np.mean(np.sum((pts - mean) ** 2, axis=-1)))
    if not scale > 0:
        raise NoFit("collinear points (all coincide)")
    e = conic_to_ellipse(fit_conic_direct((pts - mean) / scale))
    e[:2] = e[:2] * scale + mean
    e[3:] *= scale
    return e


@dataclass(kw_only=True)
class DirectDetector(Detector):
    """Fitzgibbon / Halir-Flusser direct fit of the hit points (``conf/detector/direct.yaml``).

    No tunable numbers beyond ``min_hits``: the fit is closed form and unbounded (a
    near-straight arc gives a huge ellipse; that is this method's behaviour, kept as is).
    """

    name = "direct"

    def _fit(self, hits: Hits, geometry) -> np.ndarray:
        return fit_ellipse_direct(hits.points)
