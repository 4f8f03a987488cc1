"""The paper's characteristic-points loss (eq. 1) and the MSE / MAE metrics, in torch.

Ellipses are ``(..., 5)`` tensors ``[tx, ty, psi, rx, ry]``. Characteristic points:
``P1,2 = t +- rx [cos psi, sin psi]``, ``P3,4 = t +- ry [-sin psi, cos psi]``.

Everything is computed in at least float32 with autocast off (bf16 autocast safe); float64
inputs stay float64. The Euclidean norm has a zero gradient, not NaN, where a distance is 0.
``reduction``: ``"mean"`` (over the batch, the paper's), ``"sum"`` or ``"none"`` (per scan).
"""

from __future__ import annotations

import contextlib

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
    return torch.where(positive, torch.sqrt(torch.where(positive, sq, torch.ones_like(sq))),
                       torch.zeros_like(sq))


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
