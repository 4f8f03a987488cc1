"""The scan clock: which stamps the map may take, and when time itself has jumped.

A robot's clock is not always monotonic: a header glitch (nanoseconds taken for seconds, a zeroed
stamp) puts one scan far from the others, a looped bag or a restarted simulator sends time back,
a paused recording leaves a gap. Adopting a lone glitch would expire every element at it or
restart the map; refusing a real jump would stop the runtime for good. So the clock is a small
state machine over *time lines* (docs/design.md, "The scan clock"):

- **no line** (at the start, after a restart): the first scan starts the current line.
- **on the line** ``last``: a stamp in ``(last, last + step]`` is accepted, with ``step`` the
  larger of ``max_step`` and ``step_periods`` times the line's scan period (the median of its
  last ``period_steps`` steps: a log decimated to one scan a second is a line too), at most
  ``max_forward_jump``; one in ``[last - back, last)`` is out of order (stale), with ``back``
  the larger of ``max_backward_jump`` and ``step``; ``last`` itself is a duplicate. Any other
  stamp is *off the line*: it is held, not used, on a pending line.
- **pending**: up to ``candidate_lines`` candidate lines of held scans, each on one side of
  ``last`` (ahead or behind). An off-line scan on the same side and within ``[first - back,
  newest + max_forward_jump]`` of one joins it, out of order or not (a duplicate of a held stamp
  is a duplicate); else it starts a candidate, and when there are too many the one with the
  fewest scans, least recently joined, is dropped (glitches: ``clock_glitch``). A scan accepted
  on the current line drops them all. When ``confirm_scans`` scans agree on one, the line is
  real: the map restarts when it begins more than ``max_forward_jump`` ahead or, with
  ``backward="reset"``, lies behind (else it goes on across the gap); the other candidates are
  dropped, and the held scans are processed in stamp order: a confirmed jump loses no scan.

With ``backward="refuse"`` no line behind the current one is ever confirmed: such scans are
stale. A line that keeps sending scans is not lost among glitches: k scans on it, with fewer
than ``candidate_lines - 1`` glitches between two of them, either extend the current line or
confirm it (property tests check it over random stamp sequences). A glitch within ``step`` of
the line is taken as one of its scans: nothing in a stamp tells them apart.
"""

from __future__ import annotations

import bisect
import statistics
from collections import deque
from dataclasses import dataclass, field

# the verdicts of ScanClock.judge
ACCEPT, DUPLICATE, STALE, HELD, CONFIRMED = "accept", "duplicate", "stale", "held", "confirmed"
BACKWARD = ("reset", "refuse")


@dataclass
class Confirmation:
    """A pending line confirmed: its held scans in stamp order, and whether the map restarts."""

    held: list  # [(stamp, payload)], increasing stamps, the confirming scan among them
    restart: bool


@dataclass
class ScanClock:
    max_forward_jump: float
    max_backward_jump: float
    max_step: float
    backward: str = "reset"
    confirm_scans: int = 5
    step_periods: float = 4.0
    period_steps: int = 16
    candidate_lines: int = 4
    last: float | None = None
    _lines: list = field(default_factory=list, repr=False)  # the pending lines (_Line)
    _tick: int = field(default=0, repr=False)
    _steps: deque = field(default=None, repr=False)
    discarded: int = 0  # held scans dropped as glitches since the last call to take_discarded

    def __post_init__(self):
        if self.backward not in BACKWARD:
            raise ValueError(f"input.clock_backward={self.backward!r} must be one of {', '.join(BACKWARD)}")
        if not (0 < self.max_step <= self.max_forward_jump and self.max_backward_jump >= 0):
            raise ValueError(
                f"input.clock_max_step={self.max_step!r} must be > 0 and at most "
                f"input.clock_max_forward_jump={self.max_forward_jump!r}, and "
                f"input.clock_max_backward_jump={self.max_backward_jump!r} >= 0 (s)"
            )
        if int(self.confirm_scans) < 1:
            raise ValueError("input.clock_confirm_scans must be >= 1")
        if not self.step_periods >= 1:
            raise ValueError(f"input.clock_step_periods={self.step_periods!r} must be >= 1 (scan periods)")
        if int(self.period_steps) < 1 or int(self.candidate_lines) < 1:
            raise ValueError("input.clock_period_steps and input.clock_candidate_lines must be >= 1")
        self._steps = deque(maxlen=int(self.period_steps))
        self._new_period()

    @property
    def period(self) -> float | None:
        """The current line's scan period: the median of its last steps (None before two scans)."""
        return statistics.median(self._steps) if self._steps else None

    @property
    def step(self) -> float:
        """The largest step ahead taken at once."""
        return self._step

    @property
    def back(self) -> float:
        """How far behind the last scan a scan is out of order rather than off the line."""
        return max(self.max_backward_jump, self._step)

    def _new_period(self) -> None:
        period = self.period
        step = self.max_step if period is None else max(self.max_step, self.step_periods * period)
        self._step = min(step, self.max_forward_jump)  # a step past the jump would never restart

    @property
    def pending(self) -> int:
        """Scans held on pending lines."""
        return sum(len(c.held) for c in self._lines)

    @property
    def held_stamps(self) -> list[float]:
        """The stamps of the held scans, increasing."""
        return sorted(t for c in self._lines for t, _ in c.held)

    def judge(self, stamp: float, payload=None) -> tuple[str, Confirmation | None]:
        """The verdict on a usable scan at ``stamp``; ``payload`` is what the caller needs to
        process it later, kept while the scan is held. ``CONFIRMED`` comes with the
        :class:`Confirmation`; the scan is then among its held scans, not to be processed alone."""
        last = self.last
        if last is None:
            self.last = stamp
            return ACCEPT, None
        if stamp == last or any(stamp == t for line in self._lines for t, _ in line.held):
            return DUPLICATE, None
        step, back = self.step, self.back
        if last - back <= stamp < last:
            return STALE, None
        if last < stamp <= last + step:
            self._discard()
            self._advance(stamp)
            return ACCEPT, None
        if stamp < last - back and self.backward == "refuse":
            return STALE, None
        ahead = stamp > last
        line = next((c for c in self._lines if c.fits(stamp, ahead, back, self.max_forward_jump)), None)
        if line is None:
            if len(self._lines) >= self.candidate_lines:  # the least supported, least recent goes
                victim = min(self._lines, key=lambda c: (len(c.held), c.touched))
                self._lines.remove(victim)
                self.discarded += len(victim.held)
            line = _Line(ahead)
            self._lines.append(line)
        self._tick += 1
        line.touched = self._tick
        bisect.insort(line.held, (stamp, payload), key=lambda h: h[0])
        if len(line.held) < self.confirm_scans:
            return HELD, None
        self._lines.remove(line)
        self._discard()  # the other candidates were glitches
        held = line.held
        restart = not ahead or held[0][0] - last > self.max_forward_jump
        if restart:
            self._steps.clear()
            self._new_period()
            self.last = None
        for t, _ in held:
            self._advance(t)
        return CONFIRMED, Confirmation(held, restart)

    def _advance(self, stamp: float) -> None:
        if self.last is not None:
            self._steps.append(stamp - self.last)
            self._new_period()
        self.last = stamp

    def take_discarded(self) -> int:
        """Held scans dropped as glitches since the last call."""
        n, self.discarded = self.discarded, 0
        return n

    def _discard(self) -> None:
        self.discarded += self.pending
        self._lines = []


@dataclass
class _Line:
    """A pending time line: its held scans, on one side of the current line."""

    ahead: bool
    held: list = field(default_factory=list)  # [(stamp, payload)], increasing
    touched: int = 0  # when a scan last joined it

    def fits(self, stamp: float, ahead: bool, back: float, forward: float) -> bool:
        return ahead == self.ahead and self.held[0][0] - back <= stamp <= self.held[-1][0] + forward
