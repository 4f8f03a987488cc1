"""Random scans from the paper's dataset distribution, for the baselines' tests and benchmark.

A small, self-contained stand-in for the data module's generator (so the baselines can be
checked on their own): one ellipse per scan, centre uniform over the area of the sensor's
field of view between ``range_min`` and ``range_max``, ``psi ~ U[-pi/2, pi/2]``,
``rx ~ U[0.05, 0.5]``, ``ry ~ U[0.05, rx]``, Gaussian range noise (sd 0.01 m) on the hits.
Discarded, as in the paper: ellipses partly outside the range window (nearest point closer than
``range_min`` or farthest beyond ``range_max``) or the field of view, and scans with fewer than
``min_hits`` hits.
"""

from __future__ import annotations

import numpy as np

from ..geometry import canonical
from ..sensor import LidarGeometry, angular_extent


def paper_scans(n: int, seed: int = 0, geometry: LidarGeometry | None = None, *,
                noise_sd: float = 0.01, min_hits: int = 5, r_min: float = 0.05,
                r_max: float = 0.5):
    """``(params (n, 5), scans (n, n_beams))``: canonical ground truth and noisy segmented scans."""
    g = LidarGeometry() if geometry is None else geometry
    rng = np.random.default_rng(seed)
    params, scans = [], []
    have = 0
    while have < n:
        k = max(2 * (n - have), 64)
        d = np.sqrt(rng.uniform(g.range_min ** 2, g.range_max ** 2, k))
        bearing = rng.uniform(g.angle_min, g.angle_max, k)
        psi = rng.uniform(-np.pi / 2, np.pi / 2, k)
        rx = rng.uniform(r_min, r_max, k)
        ry = rng.uniform(r_min, rx)
        p = canonical(np.stack([d * np.cos(bearing), d * np.sin(bearing), psi, rx, ry], axis=-1))
        lo, hi = angular_extent(p)
        with np.errstate(invalid="ignore"):
            ok = ((d - rx >= g.range_min) & (d + rx <= g.range_max)
                  & (lo >= g.angle_min) & (hi <= g.angle_max))
        p = p[ok]
        s = g.cast_each(p)
        s = g.apply_window(s + rng.normal(0.0, noise_sd, s.shape))
        ok = np.sum(np.isfinite(s), axis=1) >= min_hits
        params.append(p[ok])
        scans.append(s[ok])
        have += int(ok.sum())
    return np.concatenate(params)[:n], np.concatenate(scans)[:n]
