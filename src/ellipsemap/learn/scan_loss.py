"""The one-pass detector's training loss: objectness per return, eq. (1) per object.

- Objectness: binary cross-entropy over the beams that returned (a miss is on no object),
  positive where the return lies on an ellipse, negative on walls, boxes and clutter; plus the
  positives' cross-entropy averaged over each object's returns and then over objects, so that
  a thin far object's 9 returns are not outvoted by a near one's 200 (as in the shape terms).
- Shape: every return on an ellipse predicts that whole ellipse; the loss is the paper's
  characteristic-points distance (eq. 1) in its psi + pi symmetric form, plus the radii term of
  the per-segment recipe (:func:`ellipsemap.learn.loss.objective`), averaged over the object's
  returns and then over objects, so a near object of 200 returns weighs what a far one of 5 does.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from ellipsemap.learn.loss import characteristic_points_loss_symmetric, radii_loss


def scan_objective(
    logit,
    ellipse,
    hit,
    owner,
    objects,
    objectness: float = 1.0,
    aux_radii: float = 1.0,
    objectness_objects: float = 0.0,
):
    """``logit (B, n)``, ``ellipse (B, n, 5)`` the net's; ``hit (B, n)`` bool, ``owner (B, n)``
    long (-1: no ellipse), ``objects (B, K, 5)`` the labels. Returns ``(total, {name: term})``,
    every term a scalar; ``points`` in metres per object, ``objectness_objects`` the positives'
    cross-entropy per object."""
    logit, ellipse = logit.float(), ellipse.float()
    positive = (owner >= 0) & hit
    target = positive.to(logit.dtype)
    bce = F.binary_cross_entropy_with_logits(logit, target, reduction="none")
    n_hit = hit.sum().clamp(min=1)
    terms = {"objectness": (bce * hit).sum() / n_hit}

    b, beam = torch.nonzero(positive, as_tuple=True)
    k = owner[b, beam]
    if len(b) == 0:
        zero = ellipse.sum() * 0.0
        terms.update({"points": zero, "radii": zero, "objectness_objects": zero})
    else:
        pred = ellipse[b, beam]
        true = objects[b, k].to(pred.dtype)
        obj = b * objects.shape[1] + k  # one id per (scan, object)
        _, inverse, counts = torch.unique(obj, return_inverse=True, return_counts=True)
        weight = 1.0 / counts[inverse].to(pred.dtype) / len(counts)
        terms["points"] = (weight * characteristic_points_loss_symmetric(pred, true, reduction="none")).sum()
        terms["radii"] = (weight * radii_loss(pred, true, reduction="none")).sum()
        terms["objectness_objects"] = (weight * bce[b, beam]).sum()
    total = (
        objectness * terms["objectness"]
        + objectness_objects * terms["objectness_objects"]
        + terms["points"]
        + aux_radii * terms["radii"]
    )
    return total, terms
