"""Learning-rate schedules over the training budget, time or steps.

A schedule is a factor of the peak ``lr`` as a function of the progress ``p`` in ``[0, 1]``
through the run. The progress is the larger of the fraction of ``max_time`` spent (Lightning's
``Timer``, whose elapsed time survives a resume) and the fraction of the steps
``max_epochs`` / ``max_steps`` allow; a time-budgeted run thus anneals to its end whatever the
machine's speed, and an epoch-budgeted one (the paper profile) is deterministic.

- ``constant``: 1 (the paper: Adam at 1e-4).
- ``onecycle``: cosine warm-up from ``1 / div_start`` to 1 over the first ``warmup`` of the
  run, then cosine annealing to ``1 / div_final`` (``torch.optim.lr_scheduler.OneCycleLR``'s
  shape, without its momentum cycling).
- ``cosine``: linear warm-up over ``warmup``, then cosine annealing to ``1 / div_final``.
"""

from __future__ import annotations

import math

SCHEDULES = ("constant", "onecycle", "cosine")


def lr_factor(
    progress: float,
    schedule: str = "constant",
    warmup: float = 0.0,
    div_start: float = 25.0,
    div_final: float = 1e4,
) -> float:
    """The factor of the peak lr at ``progress`` (clipped to ``[0, 1]``)."""
    if schedule not in SCHEDULES:
        raise ValueError(f"schedule must be one of {SCHEDULES}, got {schedule!r}")
    if schedule == "constant":
        return 1.0
    p = min(max(float(progress), 0.0), 1.0)
    start, end = 1.0 / div_start, 1.0 / div_final
    if p < warmup:
        w = p / warmup
        if schedule == "onecycle":
            return start + (1.0 - start) * (1.0 - math.cos(math.pi * w)) / 2.0
        return start + (1.0 - start) * w
    q = (p - warmup) / (1.0 - warmup) if warmup < 1.0 else 1.0
    return end + (1.0 - end) * (1.0 + math.cos(math.pi * q)) / 2.0


def budget_progress(trainer) -> float:
    """How far ``trainer`` is through its budget: max(time fraction, step fraction), in [0, 1]."""
    from lightning.pytorch.callbacks import Timer  # seconds to import: lr_factor runs without it

    fractions = []
    for cb in trainer.callbacks:
        if isinstance(cb, Timer) and cb.time_remaining() is not None:
            elapsed = cb.time_elapsed()
            total = elapsed + cb.time_remaining()
            if total > 0:
                fractions.append(elapsed / total)
    total_steps = trainer.estimated_stepping_batches
    if math.isfinite(total_steps) and total_steps > 0:
        fractions.append(trainer.global_step / total_steps)
    return min(1.0, max(fractions)) if fractions else 0.0


def adam_on_budget(module, params, lr: float, weight_decay: float, schedule: dict) -> dict:
    """Lightning's ``configure_optimizers`` answer: Adam at ``lr`` scaled every step by
    :func:`lr_factor` of ``module.trainer``'s budget progress (steps, samples or time), not of the
    step count."""
    import torch  # the schedule itself is plain Python

    opt = torch.optim.Adam(params, lr=float(lr), weight_decay=float(weight_decay))
    s = schedule

    def factor(_step):
        return lr_factor(
            budget_progress(module.trainer), s["name"], s["warmup"], s["div_start"], s["div_final"]
        )

    sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
    return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}
