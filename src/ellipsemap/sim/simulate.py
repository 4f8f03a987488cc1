"""Run a world: scans at a rate, with range noise, beside the ground truth of every object.

    rec = run("table6/psi=45")                    # a Recording: stacked arrays, iterable as Frames
    for frame in Simulation(load_scenario("multi"), seed=1).frames(10.0):
        frame.stamp, frame.ranges, frame.robot_pose, frame.objects()

Deterministic for a seed: each :meth:`Simulation.frames` / :meth:`Simulation.run` call starts a
fresh ``numpy.random.Generator`` from the seed and draws one ``(n_beams,)`` block of standard
normals per frame, in order, whatever the batch size. Noise is added to the distance to the
nearest surface, then the range window applies (a noisy return outside it is a miss, as in the
synthetic dataset). Frames are computed in batches, vectorised over frames, objects and beams.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from ellipsemap.sensor import LidarGeometry
from ellipsemap.sim.scenario import load_scenario
from ellipsemap.sim.world import MISS, TRUTH_FIELDS, World

__all__ = ["ObjectTruth", "Frame", "Recording", "Simulation", "run"]


@dataclass(frozen=True)
class ObjectTruth:
    """One object's ground truth at a stamp, in the world: centre ``t``, velocity ``v``,
    orientation ``psi`` (wrapped to [-pi, pi)), turn rate ``w``, radii ``rx >= ry``."""

    id: int
    t: np.ndarray
    v: np.ndarray
    psi: float
    w: float
    rx: float
    ry: float
    name: str = ""

    @property
    def r(self) -> np.ndarray:
        return np.array([self.rx, self.ry])

    @property
    def ellipse(self) -> np.ndarray:
        return np.array([self.t[0], self.t[1], self.psi, self.rx, self.ry])


@dataclass(frozen=True)
class Frame:
    """One scan and the truth behind it.

    ``ranges`` (n_beams,): measured (noise, window; NaN = miss); ``ranges_true``: the same without
    noise; ``robot_pose`` (6,): ``(x, y, z, roll, pitch, yaw)`` of the robot in the world;
    ``ids`` (E,), ``truth`` (E, 8): ``[tx, ty, vx, vy, psi, w, rx, ry]`` per object (world);
    ``owner`` (n_beams,): the id each noise-free beam sees, or ``WALL`` / ``FLOOR`` / ``MISS``.
    """

    index: int
    stamp: float
    ranges: np.ndarray
    ranges_true: np.ndarray
    robot_pose: np.ndarray
    ids: np.ndarray
    truth: np.ndarray
    owner: np.ndarray
    names: tuple = ()

    @property
    def ellipses(self) -> np.ndarray:
        """``(E, 5)``: the objects as ``[tx, ty, psi, rx, ry]`` in the world."""
        return self.truth[:, [0, 1, 4, 6, 7]]

    @property
    def n_hits(self) -> np.ndarray:
        """``(E,)``: beams whose noise-free return is each object (0: hidden or out of view)."""
        return (self.owner[None, :] == self.ids[:, None]).sum(axis=1)

    def objects(self) -> list[ObjectTruth]:
        names = self.names or ("",) * len(self.ids)
        return [
            ObjectTruth(
                int(i), g[0:2].copy(), g[2:4].copy(), float(g[4]), float(g[5]), float(g[6]), float(g[7]), n
            )
            for i, g, n in zip(self.ids, self.truth, names)
        ]


@dataclass
class Recording:
    """A whole run as stacked arrays (``N`` frames, ``E`` objects, ``B`` beams); iterating or
    indexing gives :class:`Frame` s. ``truth`` columns are ``TRUTH_FIELDS``."""

    stamps: np.ndarray  # (N,)
    ranges: np.ndarray  # (N, B)
    ranges_true: np.ndarray  # (N, B)
    robot_pose: np.ndarray  # (N, 6)
    ids: np.ndarray  # (E,)
    truth: np.ndarray  # (N, E, 8)
    owner: np.ndarray  # (N, B)
    geometry: LidarGeometry
    names: tuple = ()
    mount: tuple = (0.0, 0.0, 0.0)  # planar (x, y, yaw) of the sensor in the robot
    fields = TRUTH_FIELDS

    def __len__(self) -> int:
        return len(self.stamps)

    def __getitem__(self, k):
        """A :class:`Frame` for an integer, a shorter :class:`Recording` for a slice."""
        if isinstance(k, slice):
            return Recording(
                self.stamps[k],
                self.ranges[k],
                self.ranges_true[k],
                self.robot_pose[k],
                self.ids,
                self.truth[k],
                self.owner[k],
                self.geometry,
                self.names,
                self.mount,
            )
        k = range(len(self))[k]
        return Frame(
            k,
            float(self.stamps[k]),
            self.ranges[k],
            self.ranges_true[k],
            self.robot_pose[k],
            self.ids,
            self.truth[k],
            self.owner[k],
            self.names,
        )

    def __iter__(self) -> Iterator[Frame]:
        return (self[k] for k in range(len(self)))

    @property
    def n_hits(self) -> np.ndarray:
        """``(N, E)``: beams per frame whose noise-free return is each object."""
        return (self.owner[:, None, :] == self.ids[None, :, None]).sum(axis=2)

    def save(self, path) -> None:
        """All arrays and the sensor geometry in one ``.npz``."""
        g = self.geometry
        np.savez_compressed(
            path,
            stamps=self.stamps,
            ranges=self.ranges,
            ranges_true=self.ranges_true,
            robot_pose=self.robot_pose,
            ids=self.ids,
            truth=self.truth,
            owner=self.owner,
            names=np.array(self.names, dtype=str),
            mount=np.array(self.mount),
            geometry=np.array([g.angle_min, g.angle_increment, g.n_beams, g.range_min, g.range_max]),
        )

    @classmethod
    def load(cls, path) -> "Recording":
        with np.load(path) as z:
            a = z["geometry"]
            g = LidarGeometry(float(a[0]), float(a[1]), int(a[2]), float(a[3]), float(a[4]))
            return cls(
                z["stamps"],
                z["ranges"],
                z["ranges_true"],
                z["robot_pose"],
                z["ids"],
                z["truth"],
                z["owner"],
                g,
                tuple(str(n) for n in z["names"]),
                tuple(float(x) for x in z["mount"]),
            )


class Simulation:
    """Scans of a :class:`World` (or a ``Scenario``, which also gives the default duration and rate).

    ``noise_sd`` overrides the world's; ``batch`` frames are cast at once (memory only: the
    scans do not depend on it).
    """

    def __init__(self, world, seed: int = 0, *, noise_sd: float | None = None, batch: int = 128):
        self.scenario = None if isinstance(world, World) else world
        self.world: World = world if isinstance(world, World) else world.world
        self.seed = seed
        self.noise_sd = float(self.world.noise_sd if noise_sd is None else noise_sd)
        if not (math.isfinite(self.noise_sd) and self.noise_sd >= 0):
            raise ValueError(f"noise_sd={noise_sd!r} must be >= 0")
        if batch < 1:
            raise ValueError(f"batch={batch!r} must be >= 1")
        self.batch = int(batch)

    @property
    def geometry(self) -> LidarGeometry:
        return self.world.geometry

    def stamps(
        self, duration: float | None = None, rate_hz: float | None = None, start: float = 0.0
    ) -> np.ndarray:
        """``start + k / rate_hz`` for ``k = 0 .. round(duration * rate_hz) - 1``."""
        if duration is None:
            duration = getattr(self.scenario, "duration", None)
        if rate_hz is None:
            rate_hz = getattr(self.scenario, "rate_hz", None) or 20.0
        if duration is None:
            raise ValueError("duration is needed (a bare World has no default)")
        if not (math.isfinite(duration) and duration >= 0 and math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"duration={duration!r} must be >= 0 and rate_hz={rate_hz!r} > 0")
        return start + np.arange(int(round(duration * rate_hz))) / float(rate_hz)

    def frames(
        self, duration: float | None = None, rate_hz: float | None = None, start: float = 0.0, *, stamps=None
    ) -> Iterator[Frame]:
        """Frames one by one (computed ``batch`` at a time); ``stamps`` overrides the schedule."""
        for chunk in self._chunks(duration, rate_hz, start, stamps):
            yield from chunk

    def run(
        self, duration: float | None = None, rate_hz: float | None = None, start: float = 0.0, *, stamps=None
    ) -> Recording:
        """The whole run as one :class:`Recording`."""
        t = self._schedule(duration, rate_hz, start, stamps)
        parts = [self._batch(t[i : i + self.batch], rng) for i, rng in self._slices(len(t))]
        w = self.world
        B, E = w.geometry.n_beams, len(w.objects)
        if parts:
            cat = [np.concatenate([p[j] for p in parts]) for j in range(5)]
        else:
            cat = [
                np.zeros((0, B)),
                np.zeros((0, B)),
                np.zeros((0, 6)),
                np.zeros((0, E, 8)),
                np.zeros((0, B), np.int64),
            ]
        return Recording(
            t,
            cat[0],
            cat[1],
            cat[2],
            w.ids,
            cat[3],
            cat[4],
            w.geometry,
            tuple(o.name for o in w.objects),
            w.mount.planar(),
        )

    # --- internals -----------------------------------------------------------------------------
    def _schedule(self, duration, rate_hz, start, stamps):
        if stamps is not None:
            return np.asarray(stamps, np.float64).reshape(-1)
        return self.stamps(duration, rate_hz, start)

    def _slices(self, n):
        rng = np.random.default_rng(self.seed)
        for i in range(0, n, self.batch):
            yield i, rng

    def _batch(self, t, rng):
        w = self.world
        nearest, owner = w.cast_raw(t)
        noise = rng.standard_normal((len(t), w.geometry.n_beams))
        true = w.geometry.apply_window(nearest)
        owner[np.isnan(true)] = MISS
        measured = w.geometry.apply_window(nearest + self.noise_sd * noise) if self.noise_sd else true.copy()
        pose = w.robot.pose(t)
        pose[:, 3:] = (pose[:, 3:] + np.pi) % (2 * np.pi) - np.pi
        return measured, true, pose, w.truth(t), owner

    def _chunks(self, duration, rate_hz, start, stamps):
        t = self._schedule(duration, rate_hz, start, stamps)
        w = self.world
        names = tuple(o.name for o in w.objects)
        ids = w.ids
        for i, rng in self._slices(len(t)):
            tb = t[i : i + self.batch]
            measured, true, pose, truth, owner = self._batch(tb, rng)
            yield [
                Frame(i + j, float(tb[j]), measured[j], true[j], pose[j], ids, truth[j], owner[j], names)
                for j in range(len(tb))
            ]

    # --- config ------------------------------------------------------------------------------
    @classmethod
    def from_config(cls, cfg) -> "Simulation":
        """From a composed config with the ``sim`` group (``conf/sim/default.yaml``), the
        ``sensor`` group and the top-level ``seed``; ``sim.duration`` / ``rate_hz`` stay on the
        scenario (``Simulation.scenario``) for :meth:`run` to default to."""
        sim = cfg["sim"]
        geometry = LidarGeometry.from_config(cfg["sensor"]) if "sensor" in cfg else None
        scenario = load_scenario(str(sim["scenario"]), geometry=geometry)
        if sim.get("duration") is not None:
            scenario.duration = float(sim["duration"])
        if sim.get("rate_hz") is not None:
            scenario.rate_hz = float(sim["rate_hz"])
        seed = sim.get("seed")
        seed = cfg.get("seed", 0) if seed is None else seed
        return cls(scenario, int(seed), noise_sd=sim.get("noise_sd"), batch=int(sim.get("batch", 128)))


def run(
    scenario,
    duration: float | None = None,
    rate_hz: float | None = None,
    *,
    seed: int = 0,
    noise_sd: float | None = None,
    geometry: LidarGeometry | None = None,
) -> Recording:
    """Simulate a scenario (a name from ``list_scenarios()``, a YAML path, a mapping, a
    ``Scenario`` or a ``World``) for ``duration`` s at ``rate_hz`` (defaults: the scenario's)."""
    if not isinstance(scenario, World) and not hasattr(scenario, "world"):
        scenario = load_scenario(scenario, geometry=geometry)
    return Simulation(scenario, seed, noise_sd=noise_sd).run(duration, rate_hz)
