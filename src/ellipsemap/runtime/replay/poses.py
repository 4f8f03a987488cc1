"""Robot poses from a recording: a time series per source, interpolated to a scan's stamp.

Quaternions are ROS-ordered ``(x, y, z, w)``. A pose handed to ``SituationAwareness`` is
``(x, y, z, roll, pitch, yaw)``. The quaternion helpers and ``pose6`` live in
``ellipsemap.runtime.poses`` (the ROS node needs them too) and are re-exported here.
"""

from __future__ import annotations

import math

import numpy as np

from ellipsemap.runtime.poses import pose6, quat_multiply, quat_rotate, quat_to_rpy, rpy_to_quat, yaw_to_quat

__all__ = [
    "PoseTrack",
    "TfTree",
    "pose6",
    "quat_multiply",
    "quat_rotate",
    "quat_to_rpy",
    "rpy_to_quat",
    "yaw_to_quat",
]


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
