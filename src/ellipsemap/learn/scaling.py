"""How the test loss scales with the scans a training run sees: a power law fitted to finished runs.

Each point is one finished run (its schedule annealed over its own budget): ``n`` scans seen,
``loss`` its test eq. (1). A run's per-epoch validation curve is not such a point (its lr was
still high part-way), only an upper bound of what a run of that length would reach. The fit is
the least-squares line in log-log, ``log loss = log a + b log n`` (``b < 0``), the usual form of
a learning curve; it says what ``n`` a target loss needs, and, at a measured scans/s, how long.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PowerLaw:
    a: float  # loss at one scan seen (the intercept; not meaningful on its own)
    b: float  # exponent: the loss falls as n ** b
    n_points: int
    rms_log: float  # root-mean-square residual of log loss (0.1 = about 10 % scatter)

    def loss(self, n):
        return self.a * np.asarray(n, dtype=np.float64) ** self.b

    def samples_for(self, loss: float) -> float:
        """Scans a run must see to reach ``loss`` (inf where the fit does not fall)."""
        if self.b >= 0:
            return math.inf
        return float(math.exp((math.log(loss) - math.log(self.a)) / self.b))


def fit_power_law(samples, losses) -> PowerLaw:
    """The log-log least-squares line through ``(samples, losses)``; needs two distinct ``samples``."""
    n = np.asarray(samples, dtype=np.float64)
    y = np.asarray(losses, dtype=np.float64)
    if n.shape != y.shape or n.ndim != 1:
        raise ValueError("samples and losses must be 1-D and of one length")
    if np.any(n <= 0) or np.any(y <= 0) or not np.all(np.isfinite(n) & np.isfinite(y)):
        raise ValueError("samples and losses must be finite and > 0")
    if len(np.unique(n)) < 2:
        raise ValueError("a power law needs runs of at least two different lengths")
    x, ly = np.log(n), np.log(y)
    b, log_a = np.polyfit(x, ly, 1)
    rms = float(np.sqrt(np.mean((ly - (log_a + b * x)) ** 2)))
    return PowerLaw(float(math.exp(log_a)), float(b), len(n), rms)
