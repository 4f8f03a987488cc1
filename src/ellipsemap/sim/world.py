"""The simulated world: elliptical cylinders on trajectories, walls, a robot carrying a LIDAR.

Objects are infinite vertical cylinders with an elliptical cross-section (the paper's elliptical
cylinders), walls are infinite vertical planes over a line segment, the optional floor is the
plane ``z = 0``. The robot's pose is ``(x, y, z, roll, pitch, yaw)`` with
``R_WR = rot3(roll, pitch, yaw)`` (ZYX); the LIDAR sits on it at the :class:`SensorMount`
``t_S^R`` (3,) and ``R_RS = rot3(roll, pitch, yaw)`` of S in R (identity by default).

Casting (:meth:`World.cast`) is :mod:`ellipsemap.sim.raycast`'s: the scene gives it the beams in
each stamp's level sensor frame, its objects there, its walls and floor; the range window is
applied here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ellipsemap.geometry import rot3
from ellipsemap.sensor import LidarGeometry
from ellipsemap.sim.raycast import FLOOR, MISS, WALL, Beams, cast_beams, level_beams
from ellipsemap.sim.trajectory import Sinusoid, Static, Trajectory, trajectory_from_dict

__all__ = [
    "FLOOR",
    "MISS",
    "TRUTH_FIELDS",
    "WALL",
    "Beams",
    "Robot",
    "SensorMount",
    "SimObject",
    "Wall",
    "World",
    "object_from_dict",
    "walls_from_config",
]

TRUTH_FIELDS = ("tx", "ty", "vx", "vy", "psi", "w", "rx", "ry")


def _rot3_batch(roll, pitch, yaw):
    """``(F, 3, 3)`` rotations of :func:`ellipsemap.geometry.rot3` for arrays of angles."""
    roll, pitch, yaw = np.broadcast_arrays(
        *(np.asarray(a, np.float64).reshape(-1) for a in (roll, pitch, yaw))
    )
    return np.moveaxis(rot3(roll, pitch, yaw), -1, 0)


@dataclass(frozen=True)
class SimObject:
    """An elliptical cylinder: radii ``rx >= ry > 0`` and the trajectory of its centre and x axis."""

    id: int
    rx: float
    ry: float
    trajectory: Trajectory
    name: str = ""

    def __post_init__(self):
        if not (isinstance(self.id, (int, np.integer)) and self.id >= 0):
            raise ValueError(f"object id={self.id!r} must be an integer >= 0")
        if not (math.isfinite(self.rx) and math.isfinite(self.ry) and self.rx >= self.ry > 0):
            raise ValueError(
                f"object {self.id}: radii rx={self.rx!r}, ry={self.ry!r} must satisfy rx >= ry > 0"
            )

    def truth(self, t) -> np.ndarray:
        """``(..., 8)``: ``[tx, ty, vx, vy, psi, w, rx, ry]`` in the world, psi wrapped to [-pi, pi)."""
        t = np.asarray(t, np.float64)
        p, v, psi, w = self.trajectory.state(t)
        psi = (psi + np.pi) % (2 * np.pi) - np.pi
        r = np.broadcast_to(np.array([self.rx, self.ry]), t.shape + (2,))
        return np.concatenate([p, v, psi[..., None], w[..., None], r], axis=-1)

    def ellipse(self, t) -> np.ndarray:
        """``(..., 5)``: ``[tx, ty, psi, rx, ry]`` in the world at the stamps (psi not wrapped)."""
        t = np.asarray(t, np.float64)
        p = self.trajectory.position(t)
        psi = self.trajectory.psi_at(t)
        r = np.broadcast_to(np.array([self.rx, self.ry]), t.shape + (2,))
        return np.concatenate([p, psi[..., None], r], axis=-1)


@dataclass(frozen=True)
class Wall:
    """A vertical wall over the segment from ``p0`` to ``p1`` (world, m)."""

    p0: tuple
    p1: tuple

    def __post_init__(self):
        if np.allclose(self.p0, self.p1):
            raise ValueError(f"wall {self.p0} -> {self.p1} has no length")


@dataclass(frozen=True)
class SensorMount:
    """The LIDAR in the robot frame: translation ``t`` = t_S^R (3,) and ZYX angles (rad)."""

    t: tuple = (0.0, 0.0, 0.0)
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    @property
    def level(self) -> bool:
        return self.roll == 0.0 and self.pitch == 0.0

    def rotation(self) -> np.ndarray:
        return rot3(self.roll, self.pitch, self.yaw)

    def planar(self) -> tuple[float, float, float]:
        """``(x, y, yaw)`` of the sensor in the robot's plane: what the runtime's calibration takes
        (``ellipsemap.mapping.frames.as_calibration`` accepts it)."""
        r = self.rotation()
        return (float(self.t[0]), float(self.t[1]), math.atan2(r[1, 0], r[0, 0]))

    @classmethod
    def from_dict(cls, d) -> "SensorMount":
        d = dict(d or {})
        extra = set(d) - {"t", "roll_deg", "pitch_deg", "yaw_deg"}
        if extra:
            raise ValueError(f"mount: unknown keys {sorted(extra)}")
        t = tuple(float(x) for x in d.get("t", (0.0, 0.0, 0.0)))
        if len(t) != 3:
            raise ValueError(f"mount t={t!r} must be [x, y, z]")
        return cls(t, *(math.radians(float(d.get(k, 0.0))) for k in ("roll_deg", "pitch_deg", "yaw_deg")))


@dataclass(frozen=True)
class Robot:
    """The robot: a planar trajectory (x, y, and yaw = the trajectory's psi plus an optional
    sinusoidal ``yaw`` wobble), altitude ``z`` and sinusoidal roll and pitch (zero: level)."""

    trajectory: Trajectory = field(default_factory=Static)
    z: float = 1.0
    roll: Sinusoid = field(default_factory=Sinusoid)
    pitch: Sinusoid = field(default_factory=Sinusoid)
    yaw: Sinusoid = field(default_factory=Sinusoid)

    @property
    def level(self) -> bool:
        return self.roll.zero and self.pitch.zero

    def pose(self, t) -> np.ndarray:
        """``(..., 6)``: ``(x, y, z, roll, pitch, yaw)`` in the world (yaw not wrapped)."""
        t = np.asarray(t, np.float64)
        p = self.trajectory.position(t)
        return np.concatenate(
            [
                p,
                np.full(t.shape + (1,), float(self.z)),
                self.roll.value(t)[..., None],
                self.pitch.value(t)[..., None],
                self.yaw_at(t)[..., None],
            ],
            axis=-1,
        )

    def yaw_at(self, t) -> np.ndarray:
        t = np.asarray(t, np.float64)
        yaw = self.trajectory.psi_at(t)
        return yaw + self.yaw.value(t) if not self.yaw.zero else yaw

    def twist(self, t) -> np.ndarray:
        """``(..., 3)``: ``(vx, vy, yaw rate)`` of the robot in the world."""
        t = np.asarray(t, np.float64)
        w = self.trajectory.turn_rate_at(t) + self.yaw.rate(t)
        return np.concatenate([self.trajectory.velocity(t), w[..., None]], axis=-1)

    @classmethod
    def from_dict(cls, d) -> "Robot":
        d = dict(d or {})
        extra = set(d) - {"trajectory", "yaw_deg", "turn_rate_deg", "z", "roll", "pitch", "yaw"}
        if extra:
            raise ValueError(f"robot: unknown keys {sorted(extra)}")
        traj = trajectory_from_dict(
            d.get("trajectory", {"type": "static"}),
            psi_deg=d.get("yaw_deg", 0.0),
            turn_rate_deg=d.get("turn_rate_deg", 0.0),
        )
        return cls(
            traj, float(d.get("z", 1.0)), *(Sinusoid.from_dict(d.get(k)) for k in ("roll", "pitch", "yaw"))
        )


@dataclass(frozen=True)
class World:
    """Objects, walls, the robot, its LIDAR (geometry and mount), range noise and the floor."""

    objects: tuple = ()
    walls: tuple = ()
    robot: Robot = field(default_factory=Robot)
    geometry: LidarGeometry = field(default_factory=LidarGeometry)
    mount: SensorMount = field(default_factory=SensorMount)
    noise_sd: float = 0.0
    floor: bool = False

    def __post_init__(self):
        object.__setattr__(self, "objects", tuple(self.objects))
        object.__setattr__(self, "walls", tuple(self.walls))
        ids = [o.id for o in self.objects]
        if len(set(ids)) != len(ids):
            raise ValueError(f"object ids {ids} must be unique")
        if not (math.isfinite(self.noise_sd) and self.noise_sd >= 0):
            raise ValueError(f"noise_sd={self.noise_sd!r} must be >= 0")

    @property
    def ids(self) -> np.ndarray:
        return np.array([o.id for o in self.objects], dtype=np.int64)

    # --- ground truth -----------------------------------------------------------------------
    def truth(self, stamps) -> np.ndarray:
        """``(F, E, 8)``: every object's ``[tx, ty, vx, vy, psi, w, rx, ry]`` at each stamp."""
        t = np.asarray(stamps, np.float64).reshape(-1)
        if not self.objects:
            return np.zeros((len(t), 0, 8))
        return np.stack([o.truth(t) for o in self.objects], axis=1)

    def ellipses(self, stamps) -> np.ndarray:
        """``(F, E, 5)``: every object as ``[tx, ty, psi, rx, ry]`` in the world."""
        t = np.asarray(stamps, np.float64).reshape(-1)
        if not self.objects:
            return np.zeros((len(t), 0, 5))
        return np.stack([o.ellipse(t) for o in self.objects], axis=1)

    def sensor_poses(self, stamps):
        """``(R_WS (F, 3, 3), p_WS (F, 3))`` of the LIDAR in the world."""
        pose = self.robot.pose(np.asarray(stamps, np.float64).reshape(-1))
        r_wr = _rot3_batch(pose[:, 3], pose[:, 4], pose[:, 5])
        r_ws = r_wr @ self.mount.rotation()
        p_ws = pose[:, :3] + r_wr @ np.asarray(self.mount.t, np.float64)
        return r_ws, p_ws

    def level_frames(self, stamps) -> "Beams":
        """The beams in each stamp's level sensor frame L (see :class:`Beams`). Level frames
        (robot and mount without roll and pitch) get the beam angles themselves."""
        stamps = np.asarray(stamps, np.float64).reshape(-1)
        pose = self.robot.pose(stamps)
        r_ws, p_ws = self.sensor_poses(stamps)
        heading = pose[:, 5] + self.mount.yaw
        tilted = ~((pose[:, 3] == 0.0) & (pose[:, 4] == 0.0) & self.mount.level)
        return level_beams(r_ws, p_ws, heading, self.geometry.angles, tilted)

    def objects_in_level_frames(self, stamps, origin=None, heading=None) -> np.ndarray:
        """``(F, E, 5)``: the objects as ellipses in each stamp's level sensor frame L."""
        if origin is None:
            beams = self.level_frames(stamps)
            origin, heading = beams.origin, beams.heading
        e = self.ellipses(stamps)
        ch, sh = np.cos(heading)[:, None], np.sin(heading)[:, None]
        dx, dy = e[..., 0] - origin[:, None, 0], e[..., 1] - origin[:, None, 1]
        return np.stack(
            [ch * dx + sh * dy, -sh * dx + ch * dy, e[..., 2] - heading[:, None], e[..., 3], e[..., 4]],
            axis=-1,
        )

    # --- casting ---------------------------------------------------------------------------
    def cast(self, stamps, *, with_owner=True, dense=False):
        """Noise-free scans at the stamps: ``ranges (F, B)`` (window applied, NaN = miss) and
        ``owner (F, B)``: the id of the object each beam sees, or ``WALL``, ``FLOOR``, ``MISS``
        (``MISS`` also where the nearest surface is outside the range window)."""
        nearest, owner = self.cast_raw(stamps, dense=dense)
        ranges = self.geometry.apply_window(nearest)
        if not with_owner:
            return ranges
        owner[np.isnan(ranges)] = MISS
        return ranges, owner

    def cast_raw(self, stamps, *, dense=False):
        """``(nearest (F, B), owner (F, B))``: the distance to the nearest surface along each beam
        before the range window (NaN: nothing at all), and what it is (nearest wins; on a tie
        the first object, objects before walls before the floor). ``dense=True``: no culling of
        the beams cast at each object (the reference; same result), see
        :func:`ellipsemap.sim.raycast.cast_beams`."""
        stamps = np.asarray(stamps, np.float64).reshape(-1)
        beams = self.level_frames(stamps)
        local = self.objects_in_level_frames(stamps, beams.origin, beams.heading) if self.objects else None
        walls = np.array([[wl.p0, wl.p1] for wl in self.walls], np.float64) if self.walls else None
        return cast_beams(beams, self.geometry.angles, local, self.ids, walls, floor=self.floor, dense=dense)

    # --- config -----------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, d, *, geometry: LidarGeometry | None = None, trajectories=None) -> "World":
        """From a scenario mapping (see ``conf/sim/scenario/``). ``trajectories``: named
        trajectory mappings an object may refer to by key."""
        d = dict(d)
        if geometry is None:
            geometry = LidarGeometry.from_config(d["sensor"]) if d.get("sensor") else LidarGeometry()
        objects = [object_from_dict(o, i, trajectories or {}) for i, o in enumerate(d.get("objects") or [])]
        return cls(
            tuple(objects),
            tuple(walls_from_config(d.get("walls") or [])),
            Robot.from_dict(d.get("robot")),
            geometry,
            SensorMount.from_dict(d.get("mount")),
            float(d.get("noise_sd", 0.0)),
            bool(d.get("floor", False)),
        )


_OBJECT_KEYS = {"id", "name", "rx", "ry", "ratio", "psi_deg", "turn_rate_deg", "trajectory"}


def object_from_dict(d, index=0, trajectories=None) -> SimObject:
    """An object mapping: ``id`` (default: its index), ``name``, ``rx`` and ``ry`` or ``ratio``
    (``ry = rx / ratio``), ``psi_deg`` and ``turn_rate_deg`` (deg/s), and ``trajectory``: a
    mapping or the key of one in ``trajectories``."""
    d = dict(d)
    extra = set(d) - _OBJECT_KEYS
    if extra:
        raise ValueError(f"object {index}: unknown keys {sorted(extra)} (allowed: {sorted(_OBJECT_KEYS)})")
    rx = float(d["rx"])
    if ("ry" in d) == ("ratio" in d):
        raise ValueError(f"object {index}: give exactly one of ry and ratio (rx / ry)")
    ry = float(d["ry"]) if "ry" in d else rx / float(d["ratio"])
    traj = d.get("trajectory", {"type": "static"})
    if not isinstance(traj, dict):
        if traj not in (trajectories or {}):
            raise ValueError(
                f"object {index}: trajectory {traj!r} is not one of {sorted(trajectories or {})}"
            )
        traj = trajectories[traj]
    return SimObject(
        int(d.get("id", index)),
        rx,
        ry,
        trajectory_from_dict(traj, psi_deg=d.get("psi_deg", 0.0), turn_rate_deg=d.get("turn_rate_deg", 0.0)),
        str(d.get("name", "")),
    )


def walls_from_config(items) -> list[Wall]:
    """Walls as ``[[x0, y0], [x1, y1]]`` segments, or ``{points: [...], closed: bool}`` polylines."""
    walls = []
    for item in items:
        if isinstance(item, dict):
            extra = set(item) - {"points", "closed"}
            if extra:
                raise ValueError(f"wall polyline: unknown keys {sorted(extra)}")
            pts = [tuple(float(c) for c in p) for p in item["points"]]
            if item.get("closed", False):
                pts = pts + pts[:1]
        else:
            pts = [tuple(float(c) for c in p) for p in item]
        if len(pts) < 2 or any(len(p) != 2 for p in pts):
            raise ValueError(f"wall {item!r} needs at least two [x, y] points")
        walls += [Wall(a, b) for a, b in zip(pts[:-1], pts[1:])]
    return walls
