"""The paper's characteristic-points loss (eq. 1) and the MSE / MAE metrics, in torch.

Ellipses are ``(..., 5)`` tensors ``[tx, ty, psi, rx, ry]``. Characteristic points:
``P1,2 = t +- rx [cos psi, sin psi]``, ``P3,4 = t +- ry [-sin psi, cos psi]``.

Everything is computed in at least float32 with autocast off (bf16 autocast safe); float64
inputs stay float64. The Euclidean norm has a zero gradient, not NaN, where a distance is 0.
``reduction``: ``"mean"`` (over the batch, the paper's), ``"sum"`` or ``"none"`` (per scan).
"""

from __future__ import annotations

import contextlib
import math

import torch

REDUCTIONS = ("mean", "sum", "none")


def _prepare(pred, target):
    dtype = torch.promote_types(torch.promote_types(pred.dtype, target.dtype), torch.float32)
    return pred.to(dtype), target.to(dtype)


def _no_autocast(t):
    if t.device.type in ("cpu", "cuda") and torch.is_autocast_enabled(t.device.type):
        return torch.autocast(device_type=t.device.type, enabled=False)
    return contextlib.nullcontext()


def _reduce(per_scan, reduction):
    if reduction == "mean":
        return per_scan.mean()
    if reduction == "sum":
        return per_scan.sum()
    if reduction == "none":
        return per_scan
    raise ValueError(f"reduction must be one of {REDUCTIONS}, got {reduction!r}")


def safe_norm(d, dim=-1):
    """Euclidean norm over ``dim``, exact, with gradient 0 (not NaN) where the norm is 0."""
    sq = (d * d).sum(dim=dim)
    positive = sq > 0
    return torch.where(
        positive, torch.sqrt(torch.where(positive, sq, torch.ones_like(sq))), torch.zeros_like(sq)
    )


def characteristic_points(params):
    """``(..., 4, 2)``: P1, P2, P3, P4 of ellipses ``(..., 5)``."""
    t = params[..., 0:2]
    c, s = torch.cos(params[..., 2]), torch.sin(params[..., 2])
    u = torch.stack([c, s], dim=-1) * params[..., 3:4]
    v = torch.stack([-s, c], dim=-1) * params[..., 4:5]
    return torch.stack([t + u, t - u, t + v, t - v], dim=-2)


def _points_loss_per_scan(pred, target, symmetric):
    pp, pt = characteristic_points(pred), characteristic_points(target)
    loss = safe_norm(pp - pt).mean(dim=-1)
    if symmetric:  # psi + pi swaps P1 <-> P2 and P3 <-> P4
        flipped = pp[..., [1, 0, 3, 2], :]
        loss = torch.minimum(loss, safe_norm(flipped - pt).mean(dim=-1))
    return loss


def characteristic_points_loss(pred, target, reduction: str = "mean"):
    """Paper eq. (1): mean over scans of the mean Euclidean distance of the 4 points (m)."""
    with _no_autocast(pred):
        pred, target = _prepare(pred, target)
        return _reduce(_points_loss_per_scan(pred, target, symmetric=False), reduction)


def characteristic_points_loss_symmetric(pred, target, reduction: str = "mean"):
    """Eq. (1) per scan, the smaller of ``pred`` and ``pred`` turned by pi; then reduced."""
    with _no_autocast(pred):
        pred, target = _prepare(pred, target)
        return _reduce(_points_loss_per_scan(pred, target, symmetric=True), reduction)


def mse(pred, target, reduction: str = "mean"):
    """Mean squared error over the five outputs (per scan for ``reduction="none"``)."""
    with _no_autocast(pred):
        pred, target = _prepare(pred, target)
        return _reduce(((pred - target) ** 2).mean(dim=-1), reduction)


def mae(pred, target, reduction: str = "mean"):
    """Mean absolute error over the five outputs (per scan for ``reduction="none"``)."""
    with _no_autocast(pred):
        pred, target = _prepare(pred, target)
        return _reduce((pred - target).abs().mean(dim=-1), reduction)


LOSSES = {
    "points": characteristic_points_loss,
    "points_symmetric": characteristic_points_loss_symmetric,
    "mse": mse,
    "mae": mae,
}


# --- canonical form and the training objective ------------------------------------------------


def canonical(params):
    """Torch twin of :func:`ellipsemap.geometry.canonical`: swap the radii where ``ry > rx``
    (turning psi by pi/2), then wrap psi to ``[-pi/2, pi/2)``. Differentiable almost everywhere."""
    tx, ty, psi, rx, ry = params.unbind(-1)
    swap = ry > rx
    psi = psi + torch.where(swap, torch.full_like(psi, math.pi / 2), torch.zeros_like(psi))
    psi = torch.remainder(psi + math.pi / 2, math.pi) - math.pi / 2
    return torch.stack([tx, ty, psi, torch.where(swap, ry, rx), torch.where(swap, rx, ry)], -1)


def radii_loss(pred, target, reduction: str = "mean"):
    """Auxiliary: mean absolute error of ``rx, ry`` (m)."""
    with _no_autocast(pred):
        pred, target = _prepare(pred, target)
        return _reduce((pred[..., 3:5] - target[..., 3:5]).abs().mean(dim=-1), reduction)


def orientation_loss(pred, target, reduction: str = "mean"):
    """Auxiliary: ``(rx* - ry*) |sin(psi - psi*)|`` (m), i.e. half the distance of the doubled-angle
    unit vectors ``(cos 2psi, sin 2psi)`` weighted by the target's anisotropy: blind to the
    psi / psi + pi ambiguity, zero for a circle (whose orientation is undefined)."""
    with _no_autocast(pred):
        pred, target = _prepare(pred, target)
        u = torch.stack([torch.cos(2 * pred[..., 2]), torch.sin(2 * pred[..., 2])], -1)
        v = torch.stack([torch.cos(2 * target[..., 2]), torch.sin(2 * target[..., 2])], -1)
        weight = (target[..., 3] - target[..., 4]).clamp(min=0)
        return _reduce(weight * 0.5 * safe_norm(u - v), reduction)


OBJECTIVES = {"eq1": characteristic_points_loss, "symmetric": characteristic_points_loss_symmetric}


def objective(pred, target, loss: str = "symmetric", aux_radii: float = 0.0, aux_orientation: float = 0.0):
    """The training loss: eq. (1) (``"eq1"``) or its psi + pi symmetric form (``"symmetric"``),
    plus ``aux_radii`` x :func:`radii_loss` and ``aux_orientation`` x :func:`orientation_loss`
    (both in metres, like eq. 1). Returns ``(total, {name: term})``."""
    if loss not in OBJECTIVES:
        raise ValueError(f"loss must be one of {tuple(OBJECTIVES)}, got {loss!r}")
    terms = {loss: OBJECTIVES[loss](pred, target)}
    if aux_radii:
        terms["radii"] = radii_loss(pred, target)
    if aux_orientation:
        terms["orientation"] = orientation_loss(pred, target)
    total = terms[loss]
    if aux_radii:
        total = total + aux_radii * terms["radii"]
    if aux_orientation:
        total = total + aux_orientation * terms["orientation"]
    return total, terms


def ellipse_metrics(pred, target):
    """Per-scan evaluation metrics ``{loss, loss_symmetric, mse, mae}`` of predictions put in
    canonical form first (targets are canonical by construction): eq. (1), its symmetric form,
    and MSE / MAE over the five outputs (psi in radians), as in the paper's Table IV."""
    with _no_autocast(pred):
        pred, target = _prepare(pred, target)
        pred = canonical(pred)
        return {
            "loss": characteristic_points_loss(pred, target, reduction="none"),
            "loss_symmetric": characteristic_points_loss_symmetric(pred, target, reduction="none"),
            "mse": mse(pred, target, reduction="none"),
            "mae": mae(pred, target, reduction="none"),
        }
