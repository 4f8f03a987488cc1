"""The front end: range limiter -> horizontal projection -> arena filter -> segmentation."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ellipsemap.geometry import rot3
from ellipsemap.perception.projection import HorizontalProjection
from ellipsemap.perception.range_limiter import ArenaFilter, RangeLimiter
from ellipsemap.perception.segmentation import AdaptiveBreakpointSegmenter, Segmentation
from ellipsemap.sensor import LidarGeometry
from ellipsemap.settings import check_settings, setting

# counts of beams: above any 2D LIDAR's beams per scan; a larger one only overflows numpy's ints
BEAMS = "[0, 1e5]"
ARENA = dict(size=2, increasing=True, note="[min, max] m in the world; null = unbounded")


@dataclass(frozen=True)
class FrontEndConfig:
    """Every number of the front end (``conf/runtime/perception.yaml``), each with its range."""

    range_min: float = setting("[0, inf)", 0.1, note="m")
    range_max: float = setting("(0, inf)", 10.0, order="> range_min", note="m: the window must hold a range")
    arena_x: tuple | None = setting("(-inf, inf)", None, **ARENA)
    arena_y: tuple | None = setting("(-inf, inf)", None, **ARENA)
    arena_z: tuple | None = setting("(-inf, inf)", None, **ARENA)
    lambda_deg: float = setting("(0, 90)", 20.0, note="deg: an incidence angle")
    lambda_join_deg: float | None = setting("(0, 90)", 8.0, order="<= lambda_deg", note="deg; null = never")
    sigma_r: float = setting("[0, inf)", 0.01, note="m")
    max_gap: int = setting(BEAMS, 2, note="beams")
    min_hits: int = setting("[1, 1e5]", 5, note="returns")
    max_extent: float = setting("(0, inf)", 1.2, note="m")
    drop_fov_edge: bool = True
    max_segments: int = setting("[1, 1e5]", 32, note="clusters per scan; 0 would blind the map")
    near_breaks: bool = True

    def __post_init__(self):
        check_settings(self, "perception")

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
    near: np.ndarray | None = None  # (n_beams,) beams of the level scan that read nearer than range_min

    def blocking(self) -> np.ndarray:
        """The level scan for the occlusion test: a beam that read nearer than the window (a
        covered or dirty sensor, a hand) hides what lies behind it, where the window's NaN would
        say it saw nothing there."""
        return self.level if self.near is None else np.where(self.near, 0.0, self.level)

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
            # nearer than the window (error codes, -inf, a near obstacle): seen, so not a miss;
            # without near_breaks a zero or negative reading is the driver's "no return"
            near = raw < self.cfg.range_min
            if not self.cfg.near_breaks:
                near &= raw > 0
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
            if near.any():
                # the near beams go where they land in the level scan (a turned or flipped
                # mount reorders the beams), projected at the window's near edge
                edge = np.where(near, self.cfg.range_min, np.nan)
                moved, _ = self.projection.rebin(*self.projection.points(edge, roll, pitch))
                near = np.isfinite(moved)
        if segment:
            segmentation = self.segmenter(level, near if self.cfg.near_breaks else None)
        else:
            segmentation = Segmentation([], np.zeros((0, self.geometry.n_beams)))
        sensor_in_h = self.projection.sensor_in_h(roll, pitch)
        return FrontEndResult(level, segmentation, dropped, sensor_in_h, near)
