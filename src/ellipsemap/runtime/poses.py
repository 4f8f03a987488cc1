"""Rotations and poses as ROS writes them: quaternions ``(x, y, z, w)`` (products, rotation of a
vector, to and from roll / pitch / yaw in the Z-Y-X convention) and ``pose6``, the
``(x, y, z, roll, pitch, yaw)`` that ``SituationAwareness`` takes, from a position and a quaternion.
"""

from __future__ import annotations

import math

import numpy as np


def quat_multiply(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def quat_rotate(q, v):
    """``R(q) v`` for a unit quaternion."""
    x, y, z, w = q
    u = np.array([x, y, z])
    v = np.asarray(v, dtype=np.float64)
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_to_rpy(q):
    """Roll, pitch, yaw (Z-Y-X, the ROS convention) of a quaternion ``(x, y, z, w)``."""
    x, y, z, w = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def yaw_to_quat(yaw: float):
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def rpy_to_quat(roll: float, pitch: float, yaw: float):
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def pose6(p, q) -> tuple | None:
    """``(x, y, z, roll, pitch, yaw)`` from a position and a quaternion; None if not finite."""
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    n = float(np.linalg.norm(q)) if np.all(np.isfinite(q)) else math.nan
    if not (np.all(np.isfinite(p)) and math.isfinite(n) and n > 1e-9):
        return None
    return (float(p[0]), float(p[1]), float(p[2]), *quat_to_rpy(q / n))
