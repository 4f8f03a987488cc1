"""LIDAR geometry and ray casting of ellipses.

Sensor frame S: x forward, y left, angles counter-clockwise; beam ``i`` points at
``angle_min + i * angle_increment``. A scan is one range per beam; a miss is NaN.
The default geometry is the Hokuyo UTM-30LX limited to 10 m, as in the paper.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class LidarGeometry:
    """Beam layout and range window of a planar LIDAR (the fields of a ROS ``LaserScan``)."""

    angle_min: float = math.radians(-135.0)
    angle_increment: float = math.radians(0.25)
    n_beams: int = 1081
    range_min: float = 0.1
    range_max: float = 10.0

    def __post_init__(self):
        problems = []
        if not (isinstance(self.n_beams, (int, np.integer)) and self.n_beams > 0):
            problems.append(f"n_beams={self.n_beams!r} must be a positive integer")
        if not (math.isfinite(self.angle_increment) and self.angle_increment > 0):
            problems.append(f"angle_increment={self.angle_increment!r} must be a finite angle > 0")
        if not math.isfinite(self.angle_min):
            problems.append(f"angle_min={self.angle_min!r} must be finite")
        if not (math.isfinite(self.range_min) and self.range_min >= 0):
            problems.append(f"range_min={self.range_min!r} must be finite and >= 0")
        if not (math.isfinite(self.range_max) and self.range_max > self.range_min):
            problems.append(f"range_max={self.range_max!r} must be finite and > range_min={self.range_min!r}")
        if not problems and (self.n_beams - 1) * self.angle_increment >= 2 * math.pi + 1e-9:
            problems.append(
                f"n_beams={self.n_beams} x angle_increment={self.angle_increment} covers more than 360 deg"
            )
        if problems:
            raise ValueError("invalid LIDAR geometry: " + "; ".join(problems))

    # --- construction ------------------------------------------------------------------------
    @classmethod
    def from_config(cls, cfg) -> "LidarGeometry":
        """From the ``sensor`` config group (angles in degrees there, radians here)."""
        return cls(
            angle_min=math.radians(float(cfg["angle_min_deg"])),
            angle_increment=math.radians(float(cfg["angle_increment_deg"])),
            n_beams=int(cfg["n_beams"]),
            range_min=float(cfg["range_min"]),
            range_max=float(cfg["range_max"]),
        )

    @classmethod
    def from_laser_scan(
        cls,
        msg=None,
        *,
        angle_min=None,
        angle_max=None,
        angle_increment=None,
        range_min=None,
        range_max=None,
        n_beams=None,
    ) -> "LidarGeometry":
        """From a ``sensor_msgs/LaserScan`` (any object with its fields) or the fields themselves.

        ``n_beams`` is ``len(msg.ranges)``; ``angle_max`` must agree with it to half a beam.
        """
        if msg is not None:
            angle_min, angle_max = float(msg.angle_min), float(msg.angle_max)
            angle_increment = float(msg.angle_increment)
            range_min, range_max = float(msg.range_min), float(msg.range_max)
            n_beams = len(msg.ranges)
        if n_beams is None:
            n_beams = int(round((angle_max - angle_min) / angle_increment)) + 1
        geometry = cls(
            angle_min=float(angle_min),
            angle_increment=float(angle_increment),
            n_beams=int(n_beams),
            range_min=float(range_min),
            range_max=float(range_max),
        )
        if angle_max is not None and abs(geometry.angle_max - angle_max) > 0.5 * abs(angle_increment) + 1e-9:
            raise ValueError(
                f"inconsistent LaserScan: {n_beams} beams from angle_min={angle_min:.6f} by "
                f"angle_increment={angle_increment:.6g} end at {geometry.angle_max:.6f} rad, "
                f"but angle_max={angle_max:.6f}"
            )
        return geometry

    # --- layout ------------------------------------------------------------------------------
    @property
    def angle_max(self) -> float:
        return self.angle_min + (self.n_beams - 1) * self.angle_increment

    @cached_property
    def angles(self) -> np.ndarray:
        angles = self.angle_min + np.arange(self.n_beams) * self.angle_increment
        angles.flags.writeable = False
        return angles

    def describe(self) -> str:
        return (
            f"{self.n_beams} beams from {math.degrees(self.angle_min):.3f} deg by "
            f"{math.degrees(self.angle_increment):.4f} deg, range [{self.range_min:g}, {self.range_max:g}] m"
        )

    def as_dict(self) -> dict:
        return asdict(self)

    def same_as(self, other: "LidarGeometry", tol: float = 1e-9) -> bool:
        a, b = self.as_dict(), other.as_dict()
        return all(abs(a[k] - b[k]) <= tol for k in a)

    # --- scans -------------------------------------------------------------------------------
    def apply_window(self, ranges):
        """Misses as NaN: non-finite ranges and ranges outside ``[range_min, range_max]``."""
        r = np.array(ranges, dtype=np.float64, copy=True)
        with np.errstate(invalid="ignore"):
            r[~((r >= self.range_min) & (r <= self.range_max))] = np.nan
        return r

    def to_points(self, ranges):
        """Cartesian points ``(..., n_beams, 2)`` in the sensor frame (NaN for misses)."""
        r = np.asarray(ranges, dtype=np.float64)
        return np.stack([r * np.cos(self.angles), r * np.sin(self.angles)], axis=-1)

    def cast(self, ellipses):
        """One scan of several ellipses ``(E, 5)`` (sensor frame): nearest hit per beam (occlusion)."""
        e = np.asarray(ellipses, dtype=np.float64).reshape(-1, 5)
        if len(e) == 0:
            return np.full(self.n_beams, np.nan)
        r = ray_ellipse_range(self.angles[None, :], e[:, None, :])
        with np.errstate(all="ignore"):
            nearest = np.fmin.reduce(r, axis=0)
        return self.apply_window(nearest)

    def cast_each(self, ellipses):
        """One scan per ellipse: ``(N, 5) -> (N, n_beams)``."""
        e = np.asarray(ellipses, dtype=np.float64).reshape(-1, 5)
        return self.apply_window(ray_ellipse_range(self.angles[None, :], e[:, None, :]))


def ray_ellipse_range(angles, ellipses):
    """Distance from the sensor origin along each ray to its first crossing of the ellipse.

    Broadcasts ``angles (...)`` against ``ellipses (..., 5)``; NaN where the ray misses. The
    ellipse is its outline: seen from outside the first crossing is the near surface; from
    inside (an ellipse enclosing the sensor, like a room) or on it, the wall ahead, at
    ``t > 0``. A ray tangent to within rounding hits at the tangent point.

    In the ellipse frame, scaled by the radii, the ray is ``o + t e`` and the ellipse the unit
    circle: ``A t^2 + 2 B t + C = 0`` with ``A = |e|^2, B = o.e, C = |o|^2 - 1``; the roots are
    taken in their cancellation-free forms.
    """
    e = np.asarray(ellipses, dtype=np.float64)
    tx, ty, psi, rx, ry = (e[..., k] for k in range(5))
    a = np.asarray(angles, dtype=np.float64)
    c, s = np.cos(psi), np.sin(psi)
    dx, dy = np.cos(a), np.sin(a)
    ex, ey = (c * dx + s * dy) / rx, (c * dy - s * dx) / ry
    ox, oy = -(c * tx + s * ty) / rx, (s * tx - c * ty) / ry
    A = ex * ex + ey * ey
    B = ox * ex + oy * ey
    C = ox * ox + oy * oy - 1.0
    D = B * B - A * C
    outside = C > _ON_OUTLINE
    tangent = D >= -_TANGENT * B * B
    with np.errstate(invalid="ignore", divide="ignore"):
        sq = np.sqrt(np.maximum(D, 0.0))
        near = C / (sq - B)  # entry root, from outside
        far = np.where(B <= 0, (sq - B) / A, -C / (B + sq))  # exit root, from inside or on it
        t = np.where(outside, np.where(tangent & (B < 0), near, np.nan), far)
    return t


_ON_OUTLINE = 1e-12  # |C| below this: the sensor is on the outline
_TANGENT = 1e-12  # D above -this * B^2: a grazing ray, counted as tangent


def angular_extent(ellipses):
    """Bearings ``(lo, hi)`` of the two tangents from the sensor origin to each ellipse.

    In the frame turned to the centre's bearing ``phi`` (centre at ``(d, 0)``), a line through
    the origin at angle ``alpha`` is tangent when the centre's distance to it equals the
    ellipse's support: ``n^T (c c^T - Q) n = 0`` with ``Q = rx^2 u u^T + ry^2 v v^T``, a
    quadratic in ``tan(alpha)``. NaN where the ellipse reaches the origin's half plane
    (extent >= 180 deg, or the origin inside).
    """
    e = np.asarray(ellipses, dtype=np.float64)
    tx, ty, psi, rx, ry = (e[..., k] for k in range(5))
    phi = np.arctan2(ty, tx)
    d2 = tx * tx + ty * ty
    b = psi - phi
    cb, sb = np.cos(b), np.sin(b)
    q11 = rx * rx * cb * cb + ry * ry * sb * sb
    q12 = (rx * rx - ry * ry) * cb * sb
    q22 = rx * rx * sb * sb + ry * ry * cb * cb
    k11, k12, k22 = d2 - q11, -q12, -q22
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.sqrt(k12 * k12 - k11 * k22)
        lo = phi + np.arctan((k12 - root) / k11)
        hi = phi + np.arctan((k12 + root) / k11)
    ok = k11 > 0
    return np.where(ok, lo, np.nan), np.where(ok, hi, np.nan)
