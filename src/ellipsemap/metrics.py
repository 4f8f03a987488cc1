"""Detection metrics, as the paper reports them (Tables IV-V), in numpy.

- ``loss``: eq. (1) on the prediction in canonical form (mean distance of the 4 points, m);
- ``loss_symmetric``: eq. (1) up to psi + pi (the map resolves that ambiguity);
- ``mse``, ``mae``: over the five outputs ``[tx, ty, psi, rx, ry]`` (m and rad), both in
  canonical form, with the psi error taken modulo pi (an ellipse turned by pi is the same
  ellipse; a raw difference would count 3.14 rad for a psi of -pi/2 + eps against pi/2 - eps).
"""

from __future__ import annotations

import numpy as np

from ellipsemap.geometry import PSI, canonical, points_loss, points_loss_symmetric, wrap_half


def parameter_errors(pred, target) -> np.ndarray:
    """``(N, 5)`` signed errors of canonical predictions, psi modulo pi."""
    p, t = canonical(pred), canonical(target)
    err = p - t
    err[:, PSI] = wrap_half(err[:, PSI])
    return err


def per_scan(pred, target) -> dict:
    p = canonical(pred)
    return {"loss": points_loss(p, target), "loss_symmetric": points_loss_symmetric(p, target),
            "abs_error": np.abs(parameter_errors(p, target))}


def summarize(pred, target) -> dict:
    """``{"loss", "loss_symmetric", "mse", "mae", "n"}`` over the scans."""
    s = per_scan(pred, target)
    err = s["abs_error"]
    return {"loss": float(s["loss"].mean()), "loss_symmetric": float(s["loss_symmetric"].mean()),
            "mse": float((err ** 2).mean()), "mae": float(err.mean()), "n": int(len(err))}
