"""The paper's distribution of synthetic ellipses (docs/paper.md, "Dataset").

Centre anywhere in the sensor's field of view and range window, uniform over the area
(default) or over range; ``psi ~ U[psi_min, psi_max)``, ``rx ~ U[rx_min, rx_max]``,
``ry ~ U[ry_min, rx]``. Rejection of scans the sensor cannot see whole is in ``synthesize``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ellipsemap.sensor import LidarGeometry


@dataclass(frozen=True)
class EllipseDistribution:
    rx_min: float = 0.05
    rx_max: float = 0.5
    ry_min: float = 0.05
    psi_min: float = -math.pi / 2
    psi_max: float = math.pi / 2
    centre: str = "area"

    @classmethod
    def from_config(cls, data_cfg) -> "EllipseDistribution":
        return cls(
            rx_min=float(data_cfg["rx_min"]),
            rx_max=float(data_cfg["rx_max"]),
            ry_min=float(data_cfg["ry_min"]),
            psi_min=math.radians(float(data_cfg["psi_min_deg"])),
            psi_max=math.radians(float(data_cfg["psi_max_deg"])),
            centre=str(data_cfg["centre"]),
        )

    def sample(self, rng: np.random.Generator, n: int, geometry: LidarGeometry) -> np.ndarray:
        """``n`` ellipses ``[tx, ty, psi, rx, ry]`` in the sensor frame (before rejection)."""
        r0, r1 = geometry.range_min, geometry.range_max
        u = rng.random((n, 5))
        if self.centre == "area":  # density proportional to d on [r0, r1]
            d = np.sqrt(r0 * r0 + u[:, 0] * (r1 * r1 - r0 * r0))
        else:
            d = r0 + u[:, 0] * (r1 - r0)
        bearing = geometry.angle_min + u[:, 1] * (geometry.angle_max - geometry.angle_min)
        psi = self.psi_min + u[:, 2] * (self.psi_max - self.psi_min)
        rx = self.rx_min + u[:, 3] * (self.rx_max - self.rx_min)
        ry = self.ry_min + u[:, 4] * (rx - self.ry_min)
        return np.stack([d * np.cos(bearing), d * np.sin(bearing), psi, rx, ry], axis=1)
