"""Metrics of the simulation in the loop: the paper's Tables VI-IX, CLEAR-MOT and GOSPA.

Tables VI-IX: MSE and maximum absolute error (MaAE) of ``rx, ry, tx, ty`` (m^2, m) and ``psi``
(deg^2, deg) of the mapped element against the truth, from the first frame the object is
mapped on; psi modulo pi, undefined for a circle. Multi-object scenes: CLEAR-MOT (MOTA, MOTP,
id switches, fragmentations) from ``motmetrics``, and GOSPA (Rahmathullah et al. 2017,
alpha = 2) with its cut-off and order from config.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from ellipsemap.geometry import wrap_half

PARAMS = ("rx", "ry", "tx", "ty", "psi")

# The paper's cells that docs/paper.md records (Tables VI-VIII), and its summary claim.
PAPER_CELLS = {
    "table6/psi=45": {
        "mse": {"rx": 2.79e-4, "ry": 1.80e-4, "tx": 3.34e-4, "ty": 4.79e-4, "psi": 8.0},
        "maae": {"psi": 9.05},
    },
    "table6/psi=90": {"mse": {"psi": 987.0}, "maae": {"psi": 89.9}},
    "table6/psi=-90": {"mse": {"psi": 987.0}, "maae": {"psi": 89.9}},
    "table6/psi=0": {"maae": {"rx": 0.128, "tx": 0.137}},
    "table7/rx=0.1": {"maae": {"psi": 50.5}},
    "table7/rx=0.5": {"maae": {"psi": 8.2}},
    "table8/ratio=1": {"maae": {"psi": 134.0}},
    "table8/ratio=5": {"maae": {"psi": 5.7}},
}
PAPER_SUMMARY = {
    "mse": {"rx": 7e-4, "ry": 7e-4, "tx": 7e-4, "ty": 7e-4, "psi": 12.0},
    "maae": {"rx": 0.09, "ry": 0.09, "tx": 0.09, "ty": 0.09, "psi": 11.0},
}


def element_errors(estimates: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``(N, 5)`` errors ``[rx, ry, tx, ty, psi_deg]`` of ``[tx, ty, psi, rx, ry]`` rows."""
    e, t = np.asarray(estimates, float), np.asarray(truth, float)
    return np.stack(
        [
            e[:, 3] - t[:, 3],
            e[:, 4] - t[:, 4],
            e[:, 0] - t[:, 0],
            e[:, 1] - t[:, 1],
            np.degrees(wrap_half(e[:, 2] - t[:, 2])),
        ],
        axis=1,
    )


def table_row(errors: np.ndarray, circle: bool) -> dict:
    """``{"mse": {...}, "maae": {...}}`` of the five parameters; psi None for a circle."""
    if len(errors) == 0:
        return {"mse": dict.fromkeys(PARAMS), "maae": dict.fromkeys(PARAMS)}
    mse = {p: float(np.mean(errors[:, k] ** 2)) for k, p in enumerate(PARAMS)}
    maae = {p: float(np.max(np.abs(errors[:, k]))) for k, p in enumerate(PARAMS)}
    if circle:
        mse["psi"] = maae["psi"] = None
    return {"mse": mse, "maae": maae}


def gospa(truth_xy: np.ndarray, est_xy: np.ndarray, c: float, p: float) -> float:
    """GOSPA with alpha = 2: optimal assignment of distances cut at ``c``, ``c^p / 2`` per
    missed or false object, order ``p``."""
    n, m = len(truth_xy), len(est_xy)
    if n == 0 and m == 0:
        return 0.0
    if n == 0 or m == 0:
        return (c**p / 2 * (n + m)) ** (1 / p)
    d = np.minimum(np.linalg.norm(truth_xy[:, None, :] - est_xy[None, :, :], axis=-1), c) ** p
    rows, cols = linear_sum_assignment(d)
    assigned = d[rows, cols]
    real = assigned < c**p  # a pair at the cut-off is a miss plus a false object
    total = assigned[real].sum() + c**p / 2 * (n + m - 2 * real.sum())
    return float(total ** (1 / p))


class ClearMot:
    """CLEAR-MOT through ``motmetrics``: truth objects vs map elements by centre distance."""

    def __init__(self, max_distance: float):
        import motmetrics as mm  # the train extra: the single-object metrics need none

        self.mm = mm
        self.max_d2 = max_distance**2
        self.acc = mm.MOTAccumulator(auto_id=True)

    def update(self, truth_ids, truth_xy, est_ids, est_xy) -> None:
        d = self.mm.distances.norm2squared_matrix(
            np.asarray(truth_xy).reshape(-1, 2), np.asarray(est_xy).reshape(-1, 2), max_d2=self.max_d2
        )
        self.acc.update(list(truth_ids), list(est_ids), d)

    def summary(self) -> dict:
        names = [
            "mota",
            "motp",
            "num_switches",
            "num_fragmentations",
            "num_false_positives",
            "num_misses",
            "num_objects",
            "mostly_tracked",
            "num_unique_objects",
        ]
        df = self.mm.metrics.create().compute(self.acc, metrics=names, name="run")
        out = {k: float(df[k].iloc[0]) for k in names}
        out["motp_m"] = math.sqrt(out.pop("motp")) if np.isfinite(out["motp"]) else None
        return out
