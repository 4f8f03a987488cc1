"""Detection metrics, as the paper reports them (Tables IV-V), in numpy.

- ``loss``: eq. (1) on the prediction in canonical form (mean distance of the 4 points, m);
- ``loss_symmetric``: eq. (1) up to psi + pi (the map resolves that ambiguity);
- ``mse``, ``mae``: over the five outputs ``[tx, ty, psi, rx, ry]`` (m and rad) of prediction
  and target in canonical form, the raw differences (the paper's, and the training stage's);
- ``mse_wrapped``, ``mae_wrapped``: the same with the psi error taken modulo pi (an ellipse
  turned by pi is the same ellipse; the raw difference counts ~3.1 rad for psi = -pi/2 + eps
  against pi/2 - eps).
"""

from __future__ import annotations

import numpy as np

from ellipsemap.geometry import PSI, canonical, points_loss, points_loss_symmetric, wrap_half


def parameter_errors(pred, target, psi_modulo_pi: bool = True) -> np.ndarray:
    """``(N, 5)`` signed errors of canonical predictions (psi modulo pi unless told otherwise)."""
    err = canonical(pred) - canonical(target)
    if psi_modulo_pi:
        err[:, PSI] = wrap_half(err[:, PSI])
    return err


def per_scan(pred, target) -> dict:
    p = canonical(pred)
    return {
        "loss": points_loss(p, target),
        "loss_symmetric": points_loss_symmetric(p, target),
        "abs_error": np.abs(parameter_errors(p, target)),
    }


def summarize(pred, target) -> dict:
    """``{"loss", "loss_symmetric", "mse", "mae", "mse_wrapped", "mae_wrapped", "n"}`` over the scans."""
    s = per_scan(pred, target)
    raw, wrapped = np.abs(parameter_errors(pred, target, psi_modulo_pi=False)), s["abs_error"]
    return {
        "loss": float(s["loss"].mean()),
        "loss_symmetric": float(s["loss_symmetric"].mean()),
        "mse": float((raw**2).mean()),
        "mae": float(raw.mean()),
        "mse_wrapped": float((wrapped**2).mean()),
        "mae_wrapped": float(wrapped.mean()),
        "n": int(len(raw)),
    }


MAD_TO_SD = 1.482602218505602  # sd of a Gaussian = 1.4826 x its median absolute deviation


def robust_sd(err, elongated) -> list[float]:
    """1.4826 x the median absolute deviation of each column of ``err`` (N, 5); psi's over the rows
    ``elongated`` only (NaN where no row counts)."""
    sd = []
    for k in range(5):
        e = err[elongated, k] if k == PSI else err[:, k]
        sd.append(float(MAD_TO_SD * np.median(np.abs(e - np.median(e)))) if len(e) else float("nan"))
    return sd


def detection_sigma(pred, target, min_anisotropy: float = 1.2) -> list[float]:
    """Robust sd (1.4826 x median absolute deviation) of each error ``[tx, ty, psi, rx, ry]`` of
    canonical predictions: the detection noise R of the map (eqs. 13-15) as measured, robust to
    the few gross errors the association gate rejects anyway. Psi modulo pi, over targets with
    ``rx >= min_anisotropy ry`` (a near circle's orientation has no error to measure)."""
    target = np.asarray(target)
    return robust_sd(parameter_errors(pred, target), target[:, 3] >= min_anisotropy * target[:, 4])


def detection_sigma_polar(
    pred, target, range_edges, min_count: int = 50, min_anisotropy: float = 1.2
) -> dict:
    """The detection noise R per range, with the centre's error split along and across the line of
    sight: ``{"range": [m per row], "sigma": [[s_range, s_cross, psi, rx, ry] per row], "n": [...]}``.

    A scan sees an object's near side, so the centre's error is mostly in depth and grows with
    the range (fewer beams); across the line of sight it is a fraction of the beam spacing. Rows
    are the bins of the true centre's range between ``range_edges``, each at the median range of
    its scans, robust sd as :func:`detection_sigma`; bins with fewer than ``min_count`` scans are
    left out. The map interpolates the rows at each detection's range (``detection_frame: polar``).
    """
    pred, target = canonical(pred), canonical(target)
    err = parameter_errors(pred, target)
    d = np.hypot(target[:, 0], target[:, 1])
    los = target[:, :2] / np.maximum(d, 1e-9)[:, None]
    along = (err[:, :2] * los).sum(1)
    across = err[:, 1] * los[:, 0] - err[:, 0] * los[:, 1]
    polar = np.column_stack([along, across, err[:, 2:]])
    elongated = target[:, 3] >= min_anisotropy * target[:, 4]
    psi_all = robust_sd(polar, elongated)[PSI]
    rows = {"range": [], "sigma": [], "n": []}
    for lo, hi in zip(range_edges[:-1], range_edges[1:]):
        k = (d >= lo) & (d < hi)
        if k.sum() < min_count:
            continue
        sd = robust_sd(polar[k], elongated[k])
        if (k & elongated).sum() < min_count:  # too few elongated shapes: psi of all ranges
            sd[PSI] = psi_all
        rows["range"].append(float(np.median(d[k])))
        rows["sigma"].append(sd)
        rows["n"].append(int(k.sum()))
    return rows
