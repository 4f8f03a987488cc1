"""Component 2: horizontal projection of a scan with the robot's attitude.

A return of beam ``i`` is the point ``r_i [cos a_i, sin a_i, 0]`` in the sensor frame. Through
the calibration (``R_S^R``, ``t_S^R``) and the robot's roll and pitch it becomes a point of
the robot's horizontal frame H (the robot frame turned level: same origin, same yaw). Its
horizontal range and bearing are re-binned onto the beam layout (the nearest beam's bearing;
the nearer point wins a shared beam), so the CNN sees a level scan. The level scan's frame L
is the sensor's: origin at the sensor projected into H, x axis turned by the sensor's yaw in
the robot; ``sensor_in_h`` gives its planar pose in H, the calibration the map should use.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ellipsemap.geometry import rot3
from ellipsemap.sensor import LidarGeometry


@dataclass
class Projected:
    ranges: np.ndarray  # (n_beams,) level scan, NaN = miss
    points_h: np.ndarray  # (n_beams, 3) each original beam's point in H (NaN for misses)
    moved: int  # returns re-binned to another beam


class HorizontalProjection:
    def __init__(self, geometry: LidarGeometry, calib_rotation=np.eye(3), calib_translation=np.zeros(3)):
        self.geometry = geometry
        self.R_SR = np.asarray(calib_rotation, dtype=np.float64)
        self.t_SR = np.asarray(calib_translation, dtype=np.float64)
        self.yaw_SR = float(np.arctan2(self.R_SR[1, 0], self.R_SR[0, 0]))
        a = geometry.angles
        self._dirs = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)

    def points(self, ranges: np.ndarray, roll: float, pitch: float):
        """Each beam's return in H, ``p_H = R(roll, pitch) (R_S^R p_S + t_S^R)``, and the sensor in H."""
        tilt = rot3(roll, pitch, 0.0)
        p_s = np.asarray(ranges, dtype=np.float64)[:, None] * self._dirs
        return (p_s @ self.R_SR.T + self.t_SR) @ tilt.T, tilt @ self.t_SR

    def rebin(self, points_h: np.ndarray, origin_h: np.ndarray) -> tuple[np.ndarray, int]:
        """Level scan from points of H (NaN rows are misses); the nearer return wins a beam."""
        g = self.geometry
        rel = points_h[:, :2] - origin_h[:2]
        rng = np.hypot(rel[:, 0], rel[:, 1])
        out = np.full(g.n_beams, np.nan)
        src = np.flatnonzero(np.isfinite(rng))
        if len(src) == 0:
            return out, 0
        bearing = np.arctan2(rel[src, 1], rel[src, 0]) - self.yaw_SR
        offset = (bearing - g.angle_min) % (2 * np.pi)  # bearings from angle_min
        offset = np.where(offset > 2 * np.pi - g.angle_increment / 2, offset - 2 * np.pi, offset)
        beam = np.rint(offset / g.angle_increment).astype(np.int64)
        inside = (beam >= 0) & (beam < g.n_beams)
        beam, src = beam[inside], src[inside]
        order = np.argsort(-rng[src], kind="stable")  # write far to near
        out[beam[order]] = rng[src[order]]
        return out, int((beam != src).sum())

    def __call__(self, ranges: np.ndarray, roll: float, pitch: float) -> Projected:
        points_h, origin_h = self.points(ranges, roll, pitch)
        level, moved = self.rebin(points_h, origin_h)
        return Projected(ranges=level, points_h=points_h, moved=moved)

    def sensor_in_h(self, roll: float, pitch: float) -> tuple[float, float, float]:
        """Planar pose ``(x, y, yaw)`` of the level scan's frame L in H."""
        origin = rot3(roll, pitch, 0.0) @ self.t_SR
        return float(origin[0]), float(origin[1]), self.yaw_SR

    def is_level(self, roll: float, pitch: float) -> bool:
        """No tilt and a sensor mounted level: the scan is its own projection."""
        return roll == 0.0 and pitch == 0.0 and abs(self.R_SR[2, 2] - 1.0) < 1e-12
