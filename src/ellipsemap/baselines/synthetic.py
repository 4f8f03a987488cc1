"""Random scans from the paper's dataset distribution, for the baselines' tests and benchmark:
the dataset's own generator (``ellipsemap.data.synthesize``), densified."""

from __future__ import annotations

import numpy as np

from ..data.distribution import EllipseDistribution
from ..data.synthesize import synthesize
from ..sensor import LidarGeometry


def paper_scans(
    n: int,
    seed: int = 0,
    geometry: LidarGeometry | None = None,
    *,
    noise_sd: float = 0.01,
    min_hits: int = 5,
    r_min: float = 0.05,
    r_max: float = 0.5,
):
    """``(params (n, 5), scans (n, n_beams))``: canonical ground truth and noisy segmented scans."""
    g = LidarGeometry() if geometry is None else geometry
    dist = EllipseDistribution(rx_min=r_min, rx_max=r_max, ry_min=r_min)
    scans = synthesize(np.random.default_rng(seed), n, g, dist, noise_sd, min_hits)
    return scans.params, scans.dense(g.n_beams)
