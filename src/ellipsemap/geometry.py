"""Ellipse parameters, canonical form, characteristic points, SO(2) quaternions and frames.

Conventions (docs/design.md): an ellipse is ``[tx, ty, psi, rx, ry]``; canonical form has
``rx >= ry > 0`` and ``psi`` in ``[-pi/2, pi/2)``. Every function is vectorised over leading
axes. Angles are radians.
"""

from __future__ import annotations

import numpy as np

TX, TY, PSI, RX, RY = range(5)


def wrap_angle(a):
    """Wrap angles to ``[-pi, pi)``."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def wrap_half(a):
    """Wrap angles to ``[-pi/2, pi/2)``: an ellipse's orientation is defined modulo pi."""
    return (np.asarray(a) + np.pi / 2) % np.pi - np.pi / 2


def canonical(params):
    """Canonical form: swap radii so that ``rx >= ry`` (turning psi by pi/2), wrap psi modulo pi."""
    p = np.array(params, dtype=np.float64, copy=True)
    swap = p[..., RY] > p[..., RX]
    rx = np.where(swap, p[..., RY], p[..., RX])
    ry = np.where(swap, p[..., RX], p[..., RY])
    p[..., PSI] = wrap_half(p[..., PSI] + np.where(swap, np.pi / 2, 0.0))
    p[..., RX], p[..., RY] = rx, ry
    return p


def characteristic_points(params):
    """Characteristic points ``(..., 4, 2)``: ``P1,2 = t +- rx u``, ``P3,4 = t +- ry v``.

    ``u = [cos psi, sin psi]`` is the ellipse's x axis and ``v = [-sin psi, cos psi]`` its y axis.
    """
    p = np.asarray(params, dtype=np.float64)
    t = p[..., TX : TY + 1]
    c, s = np.cos(p[..., PSI]), np.sin(p[..., PSI])
    u = np.stack([c, s], axis=-1) * p[..., RX, None]
    v = np.stack([-s, c], axis=-1) * p[..., RY, None]
    return np.stack([t + u, t - u, t + v, t - v], axis=-2)


def points_loss(pred, target):
    """Paper eq. (1) per scan: mean Euclidean distance of the four characteristic points (m)."""
    d = characteristic_points(pred) - characteristic_points(target)
    return np.linalg.norm(d, axis=-1).mean(axis=-1)


def points_loss_symmetric(pred, target):
    """Eq. (1) up to the detector's psi / psi + pi ambiguity (P1 <-> P2, P3 <-> P4)."""
    flipped = np.array(pred, dtype=np.float64, copy=True)
    flipped[..., PSI] += np.pi
    return np.minimum(points_loss(pred, target), points_loss(flipped, target))


def rot2(theta):
    """2D rotation matrices ``(..., 2, 2)``."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def rot3(roll, pitch, yaw):
    """3D rotation ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (ZYX Euler, aerospace / ROS convention)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


# --- SO(2) as simplified unit quaternions q = [cos(psi/2), sin(psi/2)] (Sect. V) --------------


def quat_from_angle(psi):
    psi = np.asarray(psi, dtype=np.float64)
    return np.stack([np.cos(psi / 2), np.sin(psi / 2)], axis=-1)


def quat_to_angle(q):
    """Angle in ``[-pi, pi)`` of a simplified quaternion (q and -q are the same rotation)."""
    q = np.asarray(q, dtype=np.float64)
    return wrap_angle(2.0 * np.arctan2(q[..., 1], q[..., 0]))


def quat_mul(p, q):
    """Product ``p (x) q`` of simplified quaternions: the rotation by ``angle(p) + angle(q)``."""
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    return np.stack(
        [p[..., 0] * q[..., 0] - p[..., 1] * q[..., 1], p[..., 0] * q[..., 1] + p[..., 1] * q[..., 0]],
        axis=-1,
    )


def quat_conj(q):
    q = np.asarray(q, dtype=np.float64)
    return np.stack([q[..., 0], -q[..., 1]], axis=-1)


def quat_normalize(q):
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_exp(dtheta):
    """Exponential map: the quaternion of a rotation vector (here a scalar angle)."""
    return quat_from_angle(dtheta)


def quat_log(q):
    """Logarithmic map: the angle of ``q``, in ``[-pi, pi)``."""
    return quat_to_angle(q)


def quat_boxplus(q, dtheta):
    """Error-state injection ``q (x) Exp(dtheta)`` (``q_true = q (x) [1, dtheta/2]`` to first order)."""
    return quat_normalize(quat_mul(q, quat_exp(dtheta)))


def quat_boxminus(q1, q0):
    """The error angle ``dtheta`` with ``q1 = q0 (+) dtheta``: ``Log(q0* (x) q1)``."""
    return quat_log(quat_mul(quat_conj(q0), q1))


# --- frames ------------------------------------------------------------------------------------


def transform_points(points, pose):
    """Points ``(..., 2)`` from a frame with pose ``(x, y, yaw)`` in the parent to the parent."""
    x, y, yaw = pose
    return np.asarray(points) @ rot2(yaw).T + np.array([x, y])


def inverse_transform_points(points, pose):
    """Points ``(..., 2)`` from the parent into the frame whose pose is ``(x, y, yaw)``."""
    x, y, yaw = pose
    return (np.asarray(points) - np.array([x, y])) @ rot2(yaw)


def ellipse_to_parent(params, pose):
    """An ellipse expressed in a frame with pose ``(x, y, yaw)``, mapped to the parent frame."""
    p = np.array(params, dtype=np.float64, copy=True)
    p[..., :2] = transform_points(p[..., :2], pose)
    p[..., PSI] = p[..., PSI] + pose[2]
    return p


def ellipse_to_child(params, pose):
    """An ellipse in the parent frame, expressed in the frame with pose ``(x, y, yaw)``."""
    p = np.array(params, dtype=np.float64, copy=True)
    p[..., :2] = inverse_transform_points(p[..., :2], pose)
    p[..., PSI] = p[..., PSI] - pose[2]
    return p
