"""Robot poses from a recording: a time series per source, interpolated to a scan's stamp.

Quaternions are ROS-ordered ``(x, y, z, w)``. A pose handed to ``SituationAwareness`` is
``(x, y, z, roll, pitch, yaw)``.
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


class PoseTrack:
    """Timestamped poses ``(p (3,), q (4,))`` of one frame in another.

    ``at(stamp)``: interpolated between the neighbours when they are at most ``max_gap`` apart
    (position linear, rotation normalised-linear), else the nearest one within ``max_age``, else
    None. A static track (``tf_static``) holds one value for all time.
    """

    def __init__(self, max_age: float = 0.2, max_gap: float | None = None, static: bool = False):
        self.max_age = float(max_age)
        self.max_gap = 2.0 * self.max_age if max_gap is None else float(max_gap)
        self.static = static
        self._stamps: list[float] = []
        self._values: list[np.ndarray] = []
        self._sorted = None

    def __len__(self) -> int:
        return len(self._stamps)

    def add(self, stamp: float, p, q) -> bool:
        v = np.concatenate([np.asarray(p, np.float64).reshape(3), np.asarray(q, np.float64).reshape(4)])
        n = np.linalg.norm(v[3:])
        if not (math.isfinite(stamp) and np.all(np.isfinite(v)) and n > 1e-9):
            return False
        v[3:] /= n
        self._stamps.append(float(stamp))
        self._values.append(v)
        self._sorted = None
        return True

    def _arrays(self):
        if self._sorted is None:
            order = np.argsort(np.asarray(self._stamps), kind="stable")
            self._sorted = (np.asarray(self._stamps)[order], np.asarray(self._values).reshape(-1, 7)[order])
        return self._sorted

    def at(self, stamp: float):
        if not self._stamps:
            return None
        stamps, values = self._arrays()
        if self.static:
            v = values[-1]
            return v[:3], v[3:]
        n = len(stamps)
        i = int(np.searchsorted(stamps, stamp, side="left"))
        if 0 < i < n and stamps[i] - stamps[i - 1] <= self.max_gap:
            t0, t1 = stamps[i - 1], stamps[i]
            a = (stamp - t0) / (t1 - t0) if t1 > t0 else 1.0
            v0, v1 = values[i - 1], values[i]
            p = v0[:3] + a * (v1[:3] - v0[:3])
            q1 = v1[3:] if np.dot(v0[3:], v1[3:]) >= 0 else -v1[3:]
            q = v0[3:] + a * (q1 - v0[3:])
            return p, q / np.linalg.norm(q)
        j = min((k for k in (i - 1, i) if 0 <= k < n), key=lambda k: abs(stamps[k] - stamp))
        if abs(stamps[j] - stamp) <= self.max_age:
            return values[j][:3], values[j][3:]
        return None


class TfTree:
    """Transforms ``parent -> child`` from ``tf`` / ``tf_static``; a chain lookup by composition.

    Each child has one parent (the first one seen, as in tf2). ``lookup(target, source, stamp)``
    composes the transforms from ``source`` up to ``target`` (an ancestor of it).
    """

    def __init__(self, max_age: float = 0.2):
        self.max_age = max_age
        self.parent: dict[str, str] = {}
        self.tracks: dict[str, PoseTrack] = {}
        self.conflicts = 0

    @staticmethod
    def clean(frame: str) -> str:
        return str(frame).strip().lstrip("/")

    def add(self, parent: str, child: str, stamp: float, p, q, static: bool = False) -> bool:
        parent, child = self.clean(parent), self.clean(child)
        if not parent or not child or parent == child:
            return False
        known = self.parent.setdefault(child, parent)
        if known != parent:
            self.conflicts += 1
            return False
        track = self.tracks.get(child)
        if track is None:
            track = self.tracks[child] = PoseTrack(self.max_age, static=static)
        return track.add(stamp, p, q)

    def chain(self, source: str, target: str | None = None) -> list[str] | None:
        """Frames from ``source`` up to ``target`` (default: the root), or None if not connected."""
        source = self.clean(source)
        if source not in self.parent:
            return None
        chain, seen = [source], {source}
        while chain[-1] in self.parent and chain[-1] != target:
            nxt = self.parent[chain[-1]]
            if nxt in seen:
                return None  # a loop
            chain.append(nxt)
            seen.add(nxt)
        if target is not None and chain[-1] != self.clean(target):
            return None
        return chain

    def root(self, source: str) -> str | None:
        c = self.chain(source)
        return c[-1] if c else None

    def lookup(self, target: str, source: str, stamp: float):
        """``(p, q)`` of ``source`` in ``target`` at ``stamp``, or None."""
        chain = self.chain(source, target)
        if chain is None:
            return None
        p, q = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
        for child in chain[:-1]:  # T_target_source = T_parent_child ... composed
            edge = self.tracks[child].at(stamp)
            if edge is None:
                return None
            pe, qe = edge
            p = pe + quat_rotate(qe, p)
            q = quat_multiply(qe, q)
        return p, q
