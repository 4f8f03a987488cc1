"""What a training budget buys: scans seen, scans per second, and an early warning.

A time budget makes the model depend on the machine: the laptop profile's minutes buy a
million scans on one CPU and a tenth of that on another. :class:`BudgetWatch` measures the
training speed over the first steps, projects the scans the time budget will see, and warns at
once when that is far below what the profile was tuned for, with the expected cost in test
eq. (1) (interpolated in log samples on the profile's reference points) and the overrides that
fix it. ``train.max_samples`` is the budget that means the same on every machine.
"""

from __future__ import annotations

import logging
import math
import time

import lightning as L

log = logging.getLogger("ellipsemap.train")


def expected_loss(samples: float, reference: dict | None) -> float | None:
    """Test eq. (1) expected after ``samples`` scans, from ``reference`` ``{samples: [...],
    loss: [...]}`` (log-linear in samples, extrapolated from the nearest two points)."""
    if not reference or len(reference.get("samples", [])) < 2 or samples <= 0:
        return None
    pts = sorted(zip(reference["samples"], reference["loss"]))
    i = min(max(sum(s <= samples for s, _ in pts) - 1, 0), len(pts) - 2)  # the bracketing pair
    (s0, l0), (s1, l1) = pts[i], pts[i + 1]
    slope = (l1 - l0) / (math.log(s1) - math.log(s0))
    return l0 + slope * (math.log(samples) - math.log(s0))


def max_steps_for(max_samples: int | None, batch_size: int, world_size: int) -> int | None:
    """Optimizer steps that see ``max_samples`` scans in all (None: no sample budget)."""
    if not max_samples:
        return None
    return max(1, math.ceil(max_samples / (batch_size * world_size)))


class BudgetWatch(L.Callback):
    """Scans per second over training steps after ``warmup_steps``; the projection and warning
    after ``probe_steps`` more (``tuned_samples`` None: no warning)."""

    def __init__(
        self,
        net: str,
        batch_size: int,
        max_minutes: float | None,
        tuned_samples: int | None,
        warn_fraction: float,
        reference: dict | None,
        warmup_steps: int = 5,
        probe_steps: int = 20,
    ):
        self.net, self.batch_size, self.max_minutes = net, batch_size, max_minutes
        self.tuned_samples, self.warn_fraction, self.reference = tuned_samples, warn_fraction, reference
        self.warmup_steps, self.probe_steps = warmup_steps, probe_steps
        self.world_size = 1
        self._steps = 0
        self._t0: float | None = None
        self._timed_steps = 0
        self._timed_seconds = 0.0
        self.warned: str | None = None

    def on_train_start(self, trainer, pl_module):
        self.world_size = int(trainer.world_size)

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        self._t0 = time.perf_counter()

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        self._steps += 1
        if self._t0 is not None and self._steps > self.warmup_steps:
            self._timed_seconds += time.perf_counter() - self._t0
            self._timed_steps += 1
            if self._timed_steps == self.probe_steps:
                self._check(trainer)

    @property
    def samples_per_s(self) -> float | None:
        """Scans per second in the training steps (all ranks), None before any timed step."""
        if not self._timed_steps or self._timed_seconds <= 0:
            return None
        return self._timed_steps * self.batch_size * self.world_size / self._timed_seconds

    def _check(self, trainer) -> None:
        rate = self.samples_per_s
        if rate is None or not self.max_minutes or not self.tuned_samples:
            return
        projected = rate * self.max_minutes * 60.0
        if projected >= self.warn_fraction * self.tuned_samples:
            return
        got, tuned = (
            expected_loss(projected, self.reference),
            expected_loss(self.tuned_samples, self.reference),
        )
        cost = (
            f"; expected test eq. (1) about {got:.3f} m against {tuned:.3f} m at the tuned budget"
            if got is not None and tuned is not None
            else ""
        )
        minutes = self.max_minutes * self.tuned_samples / projected
        self.warned = (
            f"{self.net}: this machine trains at {rate:.0f} scans/s, so the "
            f"{self.max_minutes:g}-min budget buys "
            f"about {projected:,.0f} scans, {projected / self.tuned_samples:.0%} of the "
            f"{self.tuned_samples:,} "
            f"the profile was tuned for{cost}. To train as tuned: train.max_samples={self.tuned_samples} "
            f"train.max_time=null (about {minutes:.0f} min here), or "
            f"train.max_time.{self.net}={minutes:.0f}; "
            "check train.precision (auto picks fp32 where bf16 is not native)"
        )
        if trainer.is_global_zero:
            log.warning(self.warned)
