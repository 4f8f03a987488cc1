"""The simulator's tilted-scan ray caster: beams in level frames, cast at elliptical cylinders,
walls and the floor.

Beam ``i`` leaves the sensor along ``d = R_WS [cos a_i, sin a_i, 0]``. Against a vertical
cylinder or wall only the horizontal part of the ray matters: in the level frame L (the sensor's
horizontal position, heading ``yaw_robot + yaw_mount``) the beam's horizontal projection has
bearing ``b_i = atan2(h_y, h_x)`` and length ``|h| = cos(elevation)``; the 2D range ``rho`` along
that bearing (the sensor's own ray caster, :func:`ellipsemap.sensor.ray_ellipse_range`) becomes
the measured 3D range ``rho / |h|``. When robot and mount are level, ``b_i`` are the beam angles
themselves and the scan equals ``LidarGeometry.cast`` of the objects in the sensor frame. Nearest
surface per beam (occlusion); the range window is the caller's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ellipsemap.sensor import ray_ellipse_range

# what a beam hit, in ``owner`` arrays: an object's id (>= 0) or one of these
MISS, WALL, FLOOR = -1, -2, -3

_CULL_MARGIN = 1e-9  # rad added to the bounding circle's half-angle (rounding of bearings)


@dataclass(frozen=True)
class Beams:
    """Each stamp's beams in its level sensor frame L (origin: the sensor's horizontal position;
    heading: ``yaw_robot + yaw_mount``): ``bearing (F, B)`` of each beam's horizontal part in L
    (continuous, increasing along the beams while the tilt is under 90 deg: ``upright (F,)``),
    ``horizontal (F, B)`` its length (``cos(elevation)``), ``dz (F, B)`` its vertical component;
    ``origin (F, 2)``, ``heading (F,)`` and ``z (F,)`` (the sensor's height)."""

    origin: np.ndarray
    heading: np.ndarray
    bearing: np.ndarray
    horizontal: np.ndarray
    dz: np.ndarray
    z: np.ndarray
    upright: np.ndarray


def level_beams(r_ws, p_ws, heading, angles, tilted) -> Beams:
    """The beams at ``angles (B,)`` of sensors at ``R_WS (F, 3, 3)``, ``p_WS (F, 3)`` in their level
    frames of ``heading (F,)``. Frames not ``tilted (F,)`` keep the beam angles as bearings."""
    F, B = len(heading), len(angles)
    a = angles
    bearing = np.broadcast_to(a, (F, B)).copy()
    horizontal = np.ones((F, B))
    dz = np.zeros((F, B))
    upright = r_ws[:, 2, 2] > 0
    if tilted.any():
        # M = Rz(-heading) R_WS[:2, :2] maps a beam's direction u = [cos a, sin a] in S to its
        # horizontal part h = M u in L; the bearing is a + angle(u -> h), continuous in a
        r, hd = r_ws[tilted], heading[tilted]
        ch, sh = np.cos(hd), np.sin(hd)
        m00 = ch * r[:, 0, 0] + sh * r[:, 1, 0]
        m01 = ch * r[:, 0, 1] + sh * r[:, 1, 1]
        m10 = -sh * r[:, 0, 0] + ch * r[:, 1, 0]
        m11 = -sh * r[:, 0, 1] + ch * r[:, 1, 1]
        cc, cs, ss = _beam_products(a)
        dot = m00[:, None] * cc + (m01 + m10)[:, None] * cs + m11[:, None] * ss
        cross = m10[:, None] * cc + (m11 - m00)[:, None] * cs - m01[:, None] * ss
        bearing[tilted] = a + np.arctan2(cross, dot)
        # with det M = R_WS[2, 2] > 0 and every beam turned by under 90 deg (dot > 0) the
        # bearings are continuous and increase along the beams
        upright[tilted] &= (dot > 0).all(axis=1)
        vz = r[:, 2, 0, None] * np.cos(a) + r[:, 2, 1, None] * np.sin(a)
        dz[tilted] = vz
        horizontal[tilted] = np.sqrt(np.maximum(1.0 - vz * vz, 0.0))
    return Beams(p_ws[:, :2], heading, bearing, horizontal, dz, p_ws[:, 2], upright)


def _beam_products(a):
    return np.cos(a) ** 2, np.cos(a) * np.sin(a), np.sin(a) ** 2


def cast_beams(beams: Beams, angles, local=None, ids=(), walls=None, floor=False, dense=False):
    """``(nearest (F, B), owner (F, B))``: the distance to the nearest surface along each beam
    before the range window (NaN: nothing at all), and what it is (nearest wins; on a tie the
    first object, objects before walls before the floor).

    ``local (F, E, 5)``: the objects with ``ids (E,)`` as ellipses in the level frames (None: no
    objects); ``walls (W, 2, 2)``: wall segments in the world (None: no walls); ``floor``: the
    plane ``z = 0``; ``angles (B,)``: the beam angles in the sensor frame.

    Objects are cast only on the beams that can reach them (``dense=False``): those whose
    bearing lies within ``asin(rx / d)`` of the centre's (the bounding circle, a conservative
    cull), found by a binary search in each frame's monotonic bearings. ``dense=True`` casts
    every beam at every object (the reference; same result)."""
    origin, heading, bearing, horizontal = beams.origin, beams.heading, beams.bearing, beams.horizontal
    F, B = bearing.shape
    nearest = np.full((F, B), np.inf)
    owner = np.full((F, B), MISS, np.int64)
    if local is not None:
        if dense or not beams.upright.all():  # tilted near or past 90 deg: no cull
            s = ray_ellipse_range(bearing[:, None, :], local[:, :, None, :]) / horizontal[:, None, :]
            for k, oid in enumerate(ids):
                _take_nearer(nearest, owner, s[:, k], oid)
        else:
            _cast_culled(nearest, owner, local, bearing, horizontal, ids)
    if walls is not None:
        ch, sh = np.cos(heading)[:, None, None], np.sin(heading)[:, None, None]
        w = walls  # (W, 2, 2)
        dx = w[None, :, :, 0] - origin[:, None, None, 0]
        dy = w[None, :, :, 1] - origin[:, None, None, 1]
        lx, ly = ch * dx + sh * dy, -sh * dx + ch * dy  # (F, W, 2)
        if (bearing == angles).all():  # level: the beam directions are fixed
            cx, cy = np.cos(angles), np.sin(angles)
        else:
            cx, cy = np.cos(bearing)[:, None, :], np.sin(bearing)[:, None, :]
        s = (
            _ray_segment_range(cx, cy, lx[..., 0, None], ly[..., 0, None], lx[..., 1, None], ly[..., 1, None])
            / horizontal[:, None, :]
        )
        with np.errstate(all="ignore"):
            _take_nearer(nearest, owner, np.fmin.reduce(s, axis=1), WALL)
    if floor:
        with np.errstate(divide="ignore", invalid="ignore"):
            _take_nearer(nearest, owner, np.where(beams.dz < 0, beams.z[:, None] / -beams.dz, np.nan), FLOOR)
    nearest[np.isinf(nearest)] = np.nan
    return nearest, owner


def _take_nearer(nearest, owner, s, label):
    """Where ``s`` (> 0 or NaN) is strictly nearer than ``nearest``, take it and ``label``."""
    with np.errstate(invalid="ignore"):
        nearer = s < nearest
    nearest[nearer] = s[nearer]
    owner[nearer] = label


def _cast_culled(nearest, owner, local, bearing, horizontal, ids):
    """Cast objects ``local (F, E, 5)`` (level frames) on the beams their bounding circles can
    reach, updating ``nearest`` / ``owner`` (F, B) in place, one object after the other.

    A frame's (continuous) bearings increase along the beams (the horizontal projection of a
    tilted plane keeps its orientation while the tilt is under 90 deg), so each object's interval
    ``[phi - alpha, phi + alpha]`` (shifted by multiples of 2 pi) is a run of beams found by
    ``searchsorted``; rows are offset so that one search serves every frame."""
    F, E, _ = local.shape
    B = bearing.shape[1]
    bmin, bmax = float(bearing.min()), float(bearing.max())
    row = np.arange(F) * (bmax - bmin + 4.0)  # rows apart: one sorted array for all frames
    flat = (bearing + row[:, None]).ravel()
    tx, ty, rx = local[..., 0], local[..., 1], local[..., 3]
    d = np.hypot(tx, ty)
    phi = np.arctan2(ty, tx)
    with np.errstate(invalid="ignore", divide="ignore"):
        alpha = np.arcsin(np.minimum(rx / d, 1.0)) + _CULL_MARGIN
    whole = ~(d > rx * (1 + 1e-9))  # sensor in or on the bounding circle
    base = np.arange(F) * B
    for k, oid in enumerate(ids):
        lo, hi = phi[:, k] - alpha[:, k], phi[:, k] + alpha[:, k]
        kmin = math.floor((bmin - hi.max()) / (2 * np.pi))
        kmax = math.ceil((bmax - lo.min()) / (2 * np.pi))
        shift = 2 * np.pi * np.arange(kmin, kmax + 1)[:, None]  # (K, 1)
        qlo = np.clip(lo + shift, bmin - 1.0, bmax + 1.0) + row  # (K, F)
        qhi = np.clip(hi + shift, bmin - 1.0, bmax + 1.0) + row
        i0 = np.searchsorted(flat, qlo.ravel(), "left").reshape(qlo.shape) - base
        i1 = np.searchsorted(flat, qhi.ravel(), "right").reshape(qhi.shape) - base
        if whole[:, k].any():  # every beam once (from the first shift)
            i0[:, whole[:, k]] = 0
            i1[:, whole[:, k]] = 0
            i1[0, whole[:, k]] = B
        n = np.maximum(i1 - i0, 0).ravel()
        total = int(n.sum())
        if not total:
            continue
        fi = np.repeat(np.tile(np.arange(F), len(shift)), n)
        beam = np.arange(total) - np.repeat(np.cumsum(n) - n, n) + np.repeat(i0.ravel(), n)
        s = ray_ellipse_range(bearing[fi, beam], local[fi, k]) / horizontal[fi, beam]
        with np.errstate(invalid="ignore"):
            nearer = s < nearest[fi, beam]
        nearest[fi[nearer], beam[nearer]] = s[nearer]
        owner[fi[nearer], beam[nearer]] = oid


def _ray_segment_range(dx, dy, x0, y0, x1, y1):
    """Distance along rays from the origin with unit directions ``(dx, dy)`` to segments
    ``(x0, y0) -> (x1, y1)`` (broadcast); NaN where a ray misses (parallel rays miss)."""
    ex, ey = x1 - x0, y1 - y0
    den = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = (x0 * ey - y0 * ex) / den
        u = (x0 * dy - y0 * dx) / den
    return np.where((den != 0) & (rho > 0) & (u >= 0) & (u <= 1), rho, np.nan)
