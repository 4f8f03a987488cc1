"""The scan clock: which stamps the map may take, and when time itself has jumped.

A robot's clock is not always monotonic: a header glitch (nanoseconds taken for seconds) puts
one scan far in the future, a looped bag or a restarted simulator sends time back. Adopting a
glitch would leave every later scan "stale" and stop the runtime for good; ignoring a real jump
back would do the same. So:

- a stamp more than ``max_forward_jump`` ahead of the last one is refused as a glitch, unless
  ``confirm_scans`` consecutive scans agree on the new time line (each ahead of the one before
  by at most ``max_forward_jump``): then time has jumped, and the map restarts on it;
- a stamp behind the last one by at most ``max_backward_jump`` is an out-of-order scan (stale);
- further back, time has jumped back: ``backward="reset"`` restarts the map there,
  ``backward="refuse"`` refuses the scan as stale.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# the verdicts of ClockPolicy.judge
ACCEPT, DUPLICATE, STALE, GLITCH, RESET = "accept", "duplicate", "stale", "glitch", "reset"
BACKWARD = ("reset", "refuse")


@dataclass
class ClockPolicy:
    max_forward_jump: float
    max_backward_jump: float
    backward: str = "reset"
    confirm_scans: int = 5
    _pending: list = field(default_factory=list, repr=False)

    def __post_init__(self):
        if self.backward not in BACKWARD:
            raise ValueError(f"input.clock_backward={self.backward!r} must be one of {', '.join(BACKWARD)}")
        if not (self.max_forward_jump > 0 and self.max_backward_jump >= 0):
            raise ValueError(
                "input.clock_max_forward_jump must be > 0 and input.clock_max_backward_jump >= 0 (s)"
            )
        if int(self.confirm_scans) < 1:
            raise ValueError("input.clock_confirm_scans must be >= 1")

    def judge(self, stamp: float, last: float | None) -> str:
        """The verdict on a scan at ``stamp`` when the last accepted one was at ``last``."""
        if last is None:
            return ACCEPT
        if stamp == last:
            return DUPLICATE
        if stamp < last:
            self._pending.clear()
            if last - stamp <= self.max_backward_jump or self.backward == "refuse":
                return STALE
            return RESET
        if stamp - last <= self.max_forward_jump:
            self._pending.clear()
            return ACCEPT
        # far ahead: a glitch, unless the scans since agree on this new time line
        if self._pending and not (0 < stamp - self._pending[-1] <= self.max_forward_jump):
            self._pending.clear()
        self._pending.append(stamp)
        if len(self._pending) >= self.confirm_scans:
            self._pending.clear()
            return RESET
        return GLITCH
