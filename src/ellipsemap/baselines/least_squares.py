"""The paper's least-squares baseline (Table V: "Least Squares, Dogleg, bounded").

Bounded trust-region least squares (``scipy.optimize.least_squares``, dogleg in a box by
default) of the algebraic ellipse residual of the Cartesian hit points ``p_i``::

    f_i = (x_i' / rx)^2 + (y_i' / ry)^2 - 1,   [x_i', y_i'] = R(psi)^T (p_i - t)

over ``[tx, ty, psi, rx, ry]`` with the radii bounded. The residual does not know the sensor:
a partial arc is fitted as well by many ellipses, which is why the paper reports 0.34 m.

Choice (the paper does not give its bounds): radii in ``[0.01, 0.5]`` m, the dataset's largest
radius as the upper bound. The algebraic residual of a point at distance ``d`` from the ellipse
is about ``2 d / r``, so it favours large radii and the fit of a partial arc runs to the upper
bound: a wider box costs eq. (1) accordingly, and this one matches the paper's figure
(``reports/detectors.md``; ``benchmarks/bench_baselines.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .. import geometry as geo
from . import NoFit
from ._common import Detector, Hits


def algebraic_residual(params, points):
    p = np.asarray(params, dtype=np.float64)
    c, s = np.cos(p[geo.PSI]), np.sin(p[geo.PSI])
    dx, dy = points[:, 0] - p[geo.TX], points[:, 1] - p[geo.TY]
    xe, ye = c * dx + s * dy, -s * dx + c * dy
    return (xe / p[geo.RX]) ** 2 + (ye / p[geo.RY]) ** 2 - 1.0


def algebraic_jacobian(params, points):
    p = np.asarray(params, dtype=np.float64)
    c, s = np.cos(p[geo.PSI]), np.sin(p[geo.PSI])
    rx2, ry2 = p[geo.RX] ** 2, p[geo.RY] ** 2
    dx, dy = points[:, 0] - p[geo.TX], points[:, 1] - p[geo.TY]
    xe, ye = c * dx + s * dy, -s * dx + c * dy
    gx, gy = 2.0 * xe / rx2, 2.0 * ye / ry2  # df/dx', df/dy'
    return np.stack(
        [
            -c * gx + s * gy,  # d/dtx
            -s * gx - c * gy,  # d/dty
            gx * ye - gy * xe,  # d/dpsi (dx'/dpsi = y', dy'/dpsi = -x')
            -gx * xe / p[geo.RX],  # d/drx = -2 x'^2 / rx^3
            -gy * ye / p[geo.RY],
        ],
        axis=-1,
    )  # d/dry


def initial_guess(points, radius_bounds):
    """Centroid pushed away from the sensor, axes and radii from the points' spread (PCA)."""
    lo, hi = radius_bounds
    m = points.mean(axis=0)
    w, v = np.linalg.eigh(np.cov(points.T, bias=True))
    major = v[:, 1]
    rx = float(np.clip(np.sqrt(2.0 * max(w[1], 0.0)), lo, hi))
    ry = float(np.clip(0.5 * rx, lo, hi))
    t = m + m / max(np.linalg.norm(m), 1e-12) * ry
    return np.array([t[0], t[1], np.arctan2(major[1], major[0]), rx, ry])


def fit_algebraic(
    points, x0, radius_bounds=(0.01, 0.5), method="dogbox", max_nfev=200, tol=1e-8
) -> np.ndarray:
    """Bounded least squares of the algebraic residual from ``x0``; ``NoFit`` if it fails."""
    lo, hi = radius_bounds
    x0 = np.array(x0, dtype=np.float64)
    x0[3:] = np.clip(x0[3:], lo * (1 + 1e-9), hi * (1 - 1e-9))
    bounds = ([-np.inf, -np.inf, -np.inf, lo, lo], [np.inf, np.inf, np.inf, hi, hi])
    try:
        res = least_squares(
            algebraic_residual,
            x0,
            jac=algebraic_jacobian,
            bounds=bounds,
            method=method,
            max_nfev=max_nfev,
            ftol=tol,
            xtol=tol,
            gtol=tol,
            args=(points,),
        )
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise NoFit(f"fit diverged: {exc}") from exc
    if res.status < 0 or not np.all(np.isfinite(res.x)):
        raise NoFit(f"fit diverged: {res.message}")
    return res.x


@dataclass(kw_only=True)
class LeastSquaresDetector(Detector):
    """The paper's bounded algebraic least-squares fit (``conf/detector/least_squares.yaml``)."""

    name = "least_squares"
    radius_min: float = 0.01
    radius_max: float = 0.5
    method: str = "dogbox"  # scipy's dogleg-in-a-box; "trf" also takes bounds
    max_nfev: int = 200
    tol: float = 1e-8

    def _fit(self, hits: Hits, geometry) -> np.ndarray:
        bounds = (self.radius_min, self.radius_max)
        x0 = initial_guess(hits.points, bounds)
        return fit_algebraic(hits.points, x0, bounds, self.method, self.max_nfev, self.tol)
