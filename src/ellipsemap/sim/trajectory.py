"""Analytic planar trajectories: position, velocity, orientation and turn rate at any stamp.

Every trajectory gives, vectorised over an array of stamps ``t`` (seconds):
``position(t) (..., 2)``, ``velocity(t) (..., 2)``, ``psi(t) (...)`` (continuous, not wrapped)
and ``turn_rate(t) (...)``, all exact (no integration, no finite differences).

Orientation is either ``"fixed"``: ``psi(t) = psi + turn_rate * t`` (the body keeps its world
orientation while it moves, apart from its own turn rate), or ``"path"``: the body turns with
its path, ``psi(t) = heading(t) + psi + turn_rate * t`` where ``heading`` is the direction of
the velocity (``psi`` is then the angle from the direction of motion to the body's x axis).

Kinds: :class:`Static`, :class:`Linear` (constant velocity, optionally shuttling back and forth),
:class:`Circle`; :class:`Sinusoid` is the scalar tilt signal of the robot's roll and pitch.
:func:`trajectory_from_dict` builds one from its config mapping (angles in degrees there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ORIENTATIONS = ("fixed", "path")


def _t(t):
    return np.asarray(t, dtype=np.float64)


def _check_orientation(orientation):
    if orientation not in ORIENTATIONS:
        raise ValueError(f"orientation={orientation!r} must be one of {ORIENTATIONS}")


class Trajectory:
    """A planar body's motion. Subclasses define ``position``, ``velocity`` and ``heading``."""

    psi: float = 0.0
    turn_rate: float = 0.0
    orientation: str = "fixed"

    def position(self, t) -> np.ndarray:
        raise NotImplementedError

    def velocity(self, t) -> np.ndarray:
        raise NotImplementedError

    def heading(self, t) -> np.ndarray:
        """Direction of motion (rad), continuous where the path is smooth."""
        raise NotImplementedError

    def heading_rate(self, t) -> np.ndarray:
        return np.zeros_like(_t(t))

    def psi_at(self, t) -> np.ndarray:
        """Orientation of the body's x axis in the world (rad, not wrapped)."""
        t = _t(t)
        own = self.psi + self.turn_rate * t
        return own + self.heading(t) if self.orientation == "path" else own

    def turn_rate_at(self, t) -> np.ndarray:
        """``d psi / dt`` (rad/s)."""
        t = _t(t)
        w = np.full(t.shape, float(self.turn_rate))
        return w + self.heading_rate(t) if self.orientation == "path" else w

    def state(self, t):
        """``(position (..., 2), velocity (..., 2), psi (...), w (...))`` at the stamps."""
        return self.position(t), self.velocity(t), self.psi_at(t), self.turn_rate_at(t)


@dataclass(frozen=True)
class Static(Trajectory):
    """At rest at ``position``; it may still spin in place at ``turn_rate``."""

    position_xy: tuple = (0.0, 0.0)
    psi: float = 0.0
    turn_rate: float = 0.0
    orientation: str = "fixed"

    def __post_init__(self):
        if self.orientation != "fixed":
            raise ValueError("a static trajectory has no path to turn with: orientation must be 'fixed'")

    def position(self, t):
        t = _t(t)
        return np.broadcast_to(np.asarray(self.position_xy, np.float64), t.shape + (2,)).copy()

    def velocity(self, t):
        return np.zeros(_t(t).shape + (2,))

    def heading(self, t):
        return np.zeros_like(_t(t))


@dataclass(frozen=True)
class Linear(Trajectory):
    """``start + velocity * t``; with ``span`` (s) it turns back every ``span`` seconds
    (a shuttle between ``start`` and ``start + velocity * span``; the velocity flips sign at the
    turning points, where it takes the value of the leg that begins there)."""

    start: tuple = (0.0, 0.0)
    velocity_xy: tuple = (0.0, 0.0)
    span: float | None = None
    psi: float = 0.0
    turn_rate: float = 0.0
    orientation: str = "fixed"

    def __post_init__(self):
        _check_orientation(self.orientation)
        if self.span is not None and not (math.isfinite(self.span) and self.span > 0):
            raise ValueError(f"span={self.span!r} must be a positive number of seconds or None")
        if self.orientation == "path" and not np.any(np.asarray(self.velocity_xy, np.float64)):
            raise ValueError("orientation 'path' needs a non-zero velocity")

    def _leg(self, t):
        """``(s, sign)``: elapsed time along the line and the direction of travel."""
        t = _t(t)
        if self.span is None:
            return t, np.ones_like(t)
        u = np.mod(t, 2.0 * self.span)
        back = u >= self.span
        return np.where(back, 2.0 * self.span - u, u), np.where(back, -1.0, 1.0)

    def position(self, t):
        s, _ = self._leg(t)
        return np.asarray(self.start, np.float64) + s[..., None] * np.asarray(self.velocity_xy, np.float64)

    def velocity(self, t):
        _, sign = self._leg(t)
        return sign[..., None] * np.asarray(self.velocity_xy, np.float64)

    def heading(self, t):
        _, sign = self._leg(t)
        vx, vy = self.velocity_xy
        return math.atan2(vy, vx) + np.where(sign < 0, math.pi, 0.0)


@dataclass(frozen=True)
class Circle(Trajectory):
    """``centre + radius [cos th, sin th]`` with ``th = phase + angular_speed * t``
    (counter-clockwise for a positive ``angular_speed``, rad/s)."""

    centre: tuple = (0.0, 0.0)
    radius: float = 1.0
    angular_speed: float = 0.0
    phase: float = 0.0
    psi: float = 0.0
    turn_rate: float = 0.0
    orientation: str = "fixed"

    def __post_init__(self):
        _check_orientation(self.orientation)
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"radius={self.radius!r} must be > 0")
        if self.orientation == "path" and self.angular_speed == 0:
            raise ValueError("orientation 'path' needs a non-zero angular_speed")

    def _theta(self, t):
        return self.phase + self.angular_speed * _t(t)

    def position(self, t):
        th = self._theta(t)
        return np.asarray(self.centre, np.float64) + self.radius * np.stack([np.cos(th), np.sin(th)], -1)

    def velocity(self, t):
        th = self._theta(t)
        return (self.radius * self.angular_speed) * np.stack([-np.sin(th), np.cos(th)], -1)

    def heading(self, t):
        return self._theta(t) + math.copysign(math.pi / 2, self.angular_speed)

    def heading_rate(self, t):
        return np.full(_t(t).shape, float(self.angular_speed))

    @property
    def period(self) -> float:
        return 2 * math.pi / abs(self.angular_speed) if self.angular_speed else math.inf


@dataclass(frozen=True)
class Sinusoid:
    """``offset + amplitude * sin(2 pi t / period + phase)`` (a robot's roll, pitch or yaw wobble; rad)."""

    amplitude: float = 0.0
    period: float = 1.0
    phase: float = 0.0
    offset: float = 0.0

    @property
    def zero(self) -> bool:
        return self.amplitude == 0.0 and self.offset == 0.0

    def __post_init__(self):
        if not (math.isfinite(self.period) and self.period > 0):
            raise ValueError(f"period={self.period!r} must be > 0")

    def value(self, t):
        t = _t(t)
        if self.amplitude == 0.0:
            return np.full(t.shape, float(self.offset))
        return self.offset + self.amplitude * np.sin(2 * math.pi / self.period * t + self.phase)

    def rate(self, t):
        k = 2 * math.pi / self.period
        return self.amplitude * k * np.cos(k * _t(t) + self.phase)

    @classmethod
    def from_dict(cls, d) -> "Sinusoid":
        d = dict(d or {})
        _no_extra(d, {"amplitude_deg", "period", "phase_deg", "offset_deg"}, "tilt")
        return cls(
            math.radians(float(d.get("amplitude_deg", 0.0))),
            float(d.get("period", 1.0)),
            math.radians(float(d.get("phase_deg", 0.0))),
            math.radians(float(d.get("offset_deg", 0.0))),
        )


# --- from config --------------------------------------------------------------------------------

_COMMON = {"type", "psi_deg", "turn_rate_deg", "orientation"}
_KEYS = {
    "static": _COMMON | {"position"},
    "linear": _COMMON | {"start", "velocity", "span"},
    "circle": _COMMON | {"centre", "radius", "period", "angular_speed_deg", "clockwise", "phase_deg"},
}


def _no_extra(d, allowed, what):
    extra = set(d) - set(allowed)
    if extra:
        raise ValueError(f"{what}: unknown keys {sorted(extra)} (allowed: {sorted(allowed)})")


def _xy(v, key):
    a = tuple(float(x) for x in v)
    if len(a) != 2:
        raise ValueError(f"{key}={v!r} must be [x, y]")
    return a


def trajectory_from_dict(d, *, psi_deg=0.0, turn_rate_deg=0.0) -> Trajectory:
    """Build a trajectory from its config mapping; ``psi_deg`` / ``turn_rate_deg`` are the
    defaults when the mapping does not give them (the owning object's values)."""
    d = dict(d)
    kind = d.get("type")
    if kind not in _KEYS:
        raise ValueError(f"trajectory type={kind!r} must be one of {sorted(_KEYS)}")
    _no_extra(d, _KEYS[kind], f"{kind} trajectory")
    psi = math.radians(float(d.get("psi_deg", psi_deg)))
    w = math.radians(float(d.get("turn_rate_deg", turn_rate_deg)))
    orientation = d.get("orientation", "fixed")
    if kind == "static":
        return Static(_xy(d.get("position", (0.0, 0.0)), "position"), psi, w, orientation)
    if kind == "linear":
        span = d.get("span")
        return Linear(
            _xy(d.get("start", (0.0, 0.0)), "start"),
            _xy(d.get("velocity", (0.0, 0.0)), "velocity"),
            None if span is None else float(span),
            psi,
            w,
            orientation,
        )
    if ("period" in d) == ("angular_speed_deg" in d):
        raise ValueError("circle trajectory: give exactly one of period (s) and angular_speed_deg (deg/s)")
    if "period" in d:
        period = float(d["period"])
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"circle trajectory: period={period!r} must be > 0")
        speed = 2 * math.pi / period
    else:
        speed = math.radians(float(d["angular_speed_deg"]))
    if d.get("clockwise", False):
        speed = -speed
    return Circle(
        _xy(d.get("centre", (0.0, 0.0)), "centre"),
        float(d.get("radius", 1.0)),
        speed,
        math.radians(float(d.get("phase_deg", 0.0))),
        psi,
        w,
        orientation,
    )
