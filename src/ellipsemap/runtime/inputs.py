"""The runtime's numeric inputs, parsed once: a stamp, a robot pose, a scan's ranges.

Each parser returns float64 values or raises :class:`InputError` whose ``reason`` is the
``stats()`` key of the skip (``bad_stamp``, ``bad_pose``, ``bad_scan``) and whose message says
what was wrong. What passes is finite where it must be and small enough that the filter's
arithmetic cannot overflow (a stamp's ``dt**3`` in the process noise, a pose's squares), of a
numeric kind (never bool, complex, a date or text), and of the right shape.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

NUMERIC_KINDS = "fiu"  # numpy kinds of real numbers: float, signed and unsigned integer


class InputError(ValueError):
    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def as_stamp(stamp, max_abs: float) -> float:
    """A finite stamp in seconds with ``|stamp| <= max_abs``."""
    if isinstance(stamp, (bool, np.bool_)) or not isinstance(stamp, (numbers.Real, np.number)):
        raise InputError("bad_stamp", f"the stamp {stamp!r} is not a real number of seconds")
    try:
        value = float(stamp)
    except (OverflowError, TypeError, ValueError):
        raise InputError("bad_stamp", f"the stamp {stamp!r} is not representable in float64") from None
    if not math.isfinite(value):
        raise InputError("bad_stamp", f"the stamp {value!r} is not finite")
    if abs(value) > max_abs:
        raise InputError(
            "bad_stamp",
            f"the stamp {value!r} s is beyond input.max_abs_stamp={max_abs:g} s "
            "(nanoseconds taken for seconds?)",
        )
    return value


def _real_array(values, what: str, reason: str) -> np.ndarray:
    """``values`` as a float64 array, refusing non-real kinds and values beyond float64."""
    try:
        raw = np.asarray(values)
        if not isinstance(values, np.ndarray) and raw.dtype.kind in NUMERIC_KINDS and raw.size:
            # a sequence: numpy turns True into 1 beside numbers; a bool is no reading
            items = np.asarray(values, dtype=object).reshape(-1)
            if any(isinstance(v, (bool, np.bool_)) for v in items):
                raise InputError(reason, f"{what} hold a bool, not a number")
    except (OverflowError, TypeError, ValueError) as err:
        if isinstance(err, InputError):
            raise
        raise InputError(reason, f"{what} cannot be read as numbers ({err})") from None
    if raw.dtype.kind == "O":  # Python ints past float64, mixed objects: convert one by one
        try:
            if any(
                isinstance(v, (bool, np.bool_, str, bytes)) or not isinstance(v, (numbers.Real, np.number))
                for v in raw.reshape(-1)
            ):
                raise InputError(reason, f"{what} hold values that are not real numbers")
            return np.array([float(v) for v in raw.reshape(-1)], dtype=np.float64).reshape(raw.shape)
        except OverflowError:
            raise InputError(reason, f"{what} hold a number beyond float64") from None
    if raw.dtype.kind not in NUMERIC_KINDS:
        raise InputError(
            reason,
            f"{what} must be real numbers, got dtype {raw.dtype} "
            "(bool, complex, dates and text are not ranges or poses)",
        )
    with np.errstate(over="raise"):
        try:
            return raw.astype(np.float64)
        except FloatingPointError:
            raise InputError(reason, f"{what} hold a number beyond float64") from None


def as_pose6(robot_pose, max_abs_position: float = math.inf) -> np.ndarray:
    """``(x, y, z, roll, pitch, yaw)`` from a flat sequence of 6, or 3 ``(x, y, yaw)``, finite
    numbers, positions within ``max_abs_position`` metres."""
    p = _real_array(robot_pose, "the robot pose", "bad_pose")
    if p.ndim != 1 or p.size not in (3, 6):
        raise InputError(
            "bad_pose",
            f"the robot pose must be 6 numbers (x, y, z, roll, pitch, yaw) or 3 "
            f"(x, y, yaw), got shape {p.shape}",
        )
    if p.size == 3:
        p = np.array([p[0], p[1], 0.0, 0.0, 0.0, p[2]])
    if not np.all(np.isfinite(p)):
        raise InputError("bad_pose", f"the robot pose {p.tolist()} is not finite")
    if np.any(np.abs(p[:3]) > max_abs_position):
        raise InputError(
            "bad_pose",
            f"the robot position {p[:3].tolist()} is beyond input.max_abs_position={max_abs_position:g} m",
        )
    return p


def as_ranges(ranges) -> np.ndarray:
    """A 1-D float64 array of ranges (NaN and inf kept: the scan's validity is judged later)."""
    r = _real_array(ranges, "the ranges", "bad_scan")
    if r.ndim != 1:
        raise InputError("bad_scan", f"a scan must be 1-D, got shape {r.shape}")
    return r


def valid_beams(r: np.ndarray, max_range: float) -> np.ndarray:
    """Which beams carry a reading: a return (finite, > 0, at most ``max_range``) or a miss (NaN,
    +inf: no return). Zero, negative, -inf and absurd values are the sensor failing, not a view."""
    with np.errstate(invalid="ignore"):
        return np.isnan(r) | (r == np.inf) | ((r > 0) & (r <= max_range))
