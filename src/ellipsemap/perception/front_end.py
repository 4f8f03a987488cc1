"""The front end: range limiter -> horizontal projection -> arena filter -> segmentation."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ellipsemap.geometry import rot3
from ellipsemap.perception.projection import HorizontalProjection
from ellipsemap.perception.range_limiter import ArenaFilter, RangeLimiter
from ellipsemap.perception.segmentation import AdaptiveBreakpointSegmenter, Segmentation
from ellipsemap.sensor import LidarGeometry
from ellipsemap.settings import check_kinds


@dataclass(frozen=True)
class FrontEndConfig:
    """Every number of the front end (``conf/runtime/perception.yaml``)."""

    range_min: float = 0.1
    range_max: float = 10.0
    arena_x: tuple | None = None
    arena_y: tuple | None = None
    arena_z: tuple | None = None
    lambda_deg: float = 20.0
    lambda_join_deg: float | None = 8.0
    sigma_r: float = 0.01
    max_gap: int = 2
    min_hits: int = 5
    max_extent: float = 1.2
    drop_fov_edge: bool = True
    max_segments: int = 32
    near_breaks: bool = True

    def __post_init__(self):
        check_kinds(self, "perception")

    @classmethod
    def from_dict(cls, d: dict | None) -> "FrontEndConfig":
        d = dict(d or {})
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown perception setting(s) {sorted(unknown)}; known: {sorted(names)}")
        for k in ("arena_x", "arena_y", "arena_z"):
            if d.get(k) is not None:
                d[k] = tuple(float(v) for v in d[k])
        return cls(**d)


@dataclass
class FrontEndResult:
    level: np.ndarray  # (n_beams,) the limited, projected, filtered scan
    segmentation: Segmentation
    dropped: dict = field(default_factory=dict)  # returns removed by each step
    sensor_in_h: tuple = (0.0, 0.0, 0.0)  # planar pose of the level scan in the robot's level frame

    @property
    def segments(self) -> np.ndarray:
        return self.segmentation.scans


class FrontEnd:
    def __init__(
        self,
        geometry: LidarGeometry,
        cfg: FrontEndConfig = FrontEndConfig(),
        calib_rotation=np.eye(3),
        calib_translation=np.zeros(3),
    ):
        self.geometry, self.cfg = geometry, cfg
        self.limiter = RangeLimiter(cfg.range_min, cfg.range_max)
        self.projection = HorizontalProjection(geometry, calib_rotation, calib_translation)
        self.arena = ArenaFilter(cfg.arena_x, cfg.arena_y, cfg.arena_z)
        self.segmenter = AdaptiveBreakpointSegmenter(
            geometry,
            lambda_deg=cfg.lambda_deg,
            lambda_join_deg=cfg.lambda_join_deg,
            sigma_r=cfg.sigma_r,
            max_gap=cfg.max_gap,
            min_hits=cfg.min_hits,
            max_extent=cfg.max_extent,
            drop_fov_edge=cfg.drop_fov_edge,
            max_segments=cfg.max_segments,
        )

    def __call__(self, ranges, robot_pose, segment: bool = True) -> FrontEndResult:
        """``robot_pose``: ``(x, y, z, roll, pitch, yaw)`` of the robot in the world; ``segment``
        False leaves the segmentation empty (a detector of the whole level scan needs none)."""
        x, y, z, roll, pitch, yaw = robot_pose
        raw = np.asarray(ranges, dtype=np.float64)
        limited = self.limiter(raw)
        with np.errstate(invalid="ignore"):
            # nearer than the window (error codes, -inf, a near obstacle): seen, so not a miss
            barriers = raw < self.cfg.range_min if self.cfg.near_breaks else None
        dropped = {"range": int(np.isfinite(raw).sum() - np.isfinite(limited).sum())}
        if self.projection.is_level(roll, pitch) and not self.arena.active:
            level = limited
        else:
            points_h, origin_h = self.projection.points(limited, roll, pitch)
            if self.arena.active:
                world = points_h @ rot3(0.0, 0.0, yaw).T + np.array([x, y, z])
                outside = np.isfinite(limited) & ~self.arena.keep(world)
                dropped["arena"] = int(outside.sum())
                points_h[outside] = np.nan
            level, _ = self.projection.rebin(points_h, origin_h)
            level = self.limiter(level)  # the level scan is a measurement too: inside the window
            if barriers is not None and barriers.any():
                # the barriers go where their beams land in the level scan (a turned or flipped
                # mount reorders the beams), projected at the window's near edge
                near = np.where(barriers, self.cfg.range_min, np.nan)
                moved, _ = self.projection.rebin(*self.projection.points(near, roll, pitch))
                barriers = np.isfinite(moved)
        if segment:
            segmentation = self.segmenter(level, barriers)
        else:
            segmentation = Segmentation([], np.zeros((0, self.geometry.n_beams)))
        return FrontEndResult(level, segmentation, dropped, self.projection.sensor_in_h(roll, pitch))
