"""``ScanFrame``: one LIDAR scan with its sensor geometry, stamp, robot pose and frame id, as the
replay's readers and the ROS glue hand it to ``SituationAwareness.process``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ellipsemap.sensor import LidarGeometry


@dataclass(frozen=True)
class ScanFrame:
    """One scan: ``stamp`` (s), ranges as recorded (float64, inf/NaN/0 kept), the sensor's
    geometry, the robot pose ``(x, y, yaw)`` or ``(x, y, z, roll, pitch, yaw)`` in the world
    (None: none known at this stamp), and the sensor's frame id."""

    stamp: float
    ranges: np.ndarray
    geometry: LidarGeometry
    pose: tuple | None
    frame_id: str = "laser"
