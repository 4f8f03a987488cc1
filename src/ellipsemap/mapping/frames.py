"""The two inputs that place a detection in the world: the robot pose and the sensor calibration.

The robot pose is an input, not estimated (paper eq. 7): ``(x, y, yaw)`` for a level robot or
``(x, y, z, roll, pitch, yaw)``. Mapping happens in the horizontal plane: the front end has
already projected the scan with the robot's attitude (Fig. 3, component 2), so only ``x, y``
and ``yaw`` are used (for ZYX Euler angles the heading of the projected x axis is ``yaw``).
The calibration is the sensor's planar pose in the robot frame, ``t_S^R`` (2,) and
``q_S^R`` (a simplified quaternion); identity when the sensor frame is the robot frame.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ellipsemap.geometry import quat_from_angle


def rotation(yaw: float) -> np.ndarray:
    """The 2D rotation matrix R(yaw) (2, 2) of one angle (``geometry.rot2`` is the vectorised one)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def planar_pose(robot_pose) -> np.ndarray:
    """``(x, y, yaw)`` of a robot pose given as ``(x, y, yaw)`` or ``(x, y, z, roll, pitch, yaw)``."""
    p = np.asarray(robot_pose, dtype=np.float64).reshape(-1)
    if p.size == 3:
        return p.copy()
    if p.size == 6:
        return p[[0, 1, 5]].copy()
    raise ValueError(f"robot_pose must have 3 or 6 entries, got {p.size}")


@dataclass(frozen=True)
class Calibration:
    """Sensor pose in the robot frame: translation ``t`` = t_S^R (2,), rotation ``q`` = q_S^R (2,)."""

    t: tuple[float, float] = (0.0, 0.0)
    q: tuple[float, float] = (1.0, 0.0)

    @classmethod
    def from_pose(cls, x: float, y: float, yaw: float) -> "Calibration":
        return cls((float(x), float(y)), tuple(float(c) for c in quat_from_angle(yaw)))

    @functools.cached_property
    def yaw(self) -> float:
        """psi_S^R in [-pi, pi)."""
        return (2.0 * math.atan2(self.q[1], self.q[0]) + math.pi) % (2.0 * math.pi) - math.pi

    @functools.cached_property
    def t_array(self) -> np.ndarray:
        return np.asarray(self.t, dtype=np.float64)


IDENTITY = Calibration()


def as_calibration(calib) -> Calibration:
    """None (identity), a :class:`Calibration`, or a planar pose ``(x, y, yaw)`` of the sensor."""
    if calib is None:
        return IDENTITY
    if isinstance(calib, Calibration):
        return calib
    c = np.asarray(calib, dtype=np.float64).reshape(-1)
    if c.size != 3:
        raise ValueError("calib must be a Calibration or (x, y, yaw) of the sensor in the robot")
    return Calibration.from_pose(*c)
