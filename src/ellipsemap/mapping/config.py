"""The mapping's numbers, as one dataclass whose defaults equal ``conf/runtime/mapping.yaml``.

The code holds none of these numbers; a test checks that the defaults below and the YAML agree.
Units: m, s, rad. See the YAML for what each one means.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from ellipsemap.settings import check_kinds

ASSIGNMENT_COSTS = ("likelihood", "mahalanobis")


@dataclass(frozen=True)
class MappingConfig:
    # process model (eqs. 8-12): continuous white noise, Q integrated over dt
    sigma_a: float = 0.5
    sigma_alpha: float = 1.0
    sigma_r: float = 0.005
    # the mean velocity of an unseen element decays (Singer's model; the covariance stays eqs. 8-12's)
    coast_decay_time: float = 1.0
    coast_decay_after: float = 0.3
    # default detection noise R (eqs. 13-15)
    detection_sigma: tuple = field(default=(0.03, 0.03, 0.05, 0.02, 0.02))  # 5 sd, or a row per range
    detection_sigma_contour: float = 0.02
    detection_sigma_psi_max: float = 1.5708
    detection_frame: str = "sensor"
    detection_sigma_range: tuple[float, ...] = ()
    # association
    gate_probability: float = 0.999
    axis_swap: bool = True
    assignment_cost: str = "likelihood"
    # initiation (eqs. 16-20)
    init_sigma_v: float = 1.0
    init_sigma_w: float = 1.0
    min_radius: float = 0.01
    # life cycle
    confirm_hits: int = 3
    confirm_window: int = 5
    max_age: float = 1.0
    max_position_trace: float = 16.0
    max_tentative_misses: int = 3
    occlusion_margin: float = 0.1
    occlusion_fraction: float = 0.5
    duplicate_fraction: float = 0.5
    initiation_clearance: float = 1.0
    partial_inflation: tuple[float, ...] = field(default=(4.0, 4.0, 100.0, 100.0, 100.0))
    partial_position_sigma: float = 1.0
    partial_reach: float = 4.0
    partial_hidden_fraction: float = 0.0
    partial_initiation_scans: int = 5
    partial_initiation_radius: float = 0.3
    manoeuvre_sigma_v: float = 1.0
    manoeuvre_horizon: float = 0.2
    manoeuvre_max_gap: float = 1.0

    def __post_init__(self):
        check_kinds(self, "mapping")
        rows = np.atleast_2d(np.asarray(self.detection_sigma, dtype=np.float64))
        ranges = tuple(float(r) for r in self.detection_sigma_range)
        object.__setattr__(self, "detection_sigma_range", ranges)
        if rows.ndim != 2 or rows.shape[1] != 5 or len(rows) != max(len(ranges), 1):
            raise ValueError(
                "detection_sigma needs 5 sd [tx, ty, psi, rx, ry], or one such row per "
                f"range of detection_sigma_range (got {len(rows)} row(s) of {rows.shape[1:]}, "
                f"{len(ranges)} range(s))"
            )
        if not np.all(np.isfinite(rows) & (rows > 0)):
            raise ValueError(f"detection_sigma must be finite and > 0, got {rows.tolist()}")
        if len(ranges) > 1 and np.any(np.diff(ranges) <= 0):
            raise ValueError("detection_sigma_range must increase")
        object.__setattr__(
            self,
            "detection_sigma",
            tuple(float(v) for v in rows[0])
            if not ranges
            else tuple(tuple(float(v) for v in row) for row in rows),
        )
        object.__setattr__(self, "partial_inflation", tuple(float(s) for s in self.partial_inflation))
        if len(self.partial_inflation) != 5:
            raise ValueError("partial_inflation needs 5 entries: [tx, ty, psi, rx, ry]")
        if self.partial_position_sigma < 0:
            raise ValueError("partial_position_sigma must be >= 0 (0 = a partial view updates nothing)")
        if self.detection_frame not in ("sensor", "polar"):
            raise ValueError(
                f"detection_frame={self.detection_frame!r}: sensor ([tx, ty] sd) or polar "
                "([range, cross-range] sd about the detection's bearing)"
            )
        if self.partial_initiation_scans < 0 or self.partial_initiation_radius <= 0:
            raise ValueError(
                "partial_initiation_scans must be >= 0 (0 = a partial view never starts an element) "
                "and partial_initiation_radius > 0 (m)"
            )
        if not 0.0 <= self.partial_hidden_fraction <= 1.0:
            raise ValueError(
                "partial_hidden_fraction must lie in [0, 1] (0 = a partial view updates whole only an "
                "element never seen whole)"
            )
        if self.partial_reach <= 0:
            raise ValueError("partial_reach must be > 0 (times the element's major radius; .inf = no test)")
        if self.manoeuvre_sigma_v < 0 or self.manoeuvre_horizon < 0:
            raise ValueError(
                "manoeuvre_sigma_v and manoeuvre_horizon must be >= 0 (manoeuvre_sigma_v 0 = no "
                "manoeuvre re-gate; manoeuvre_horizon 0 = the change made at the last update)"
            )
        if self.manoeuvre_max_gap < 0:
            raise ValueError(
                "manoeuvre_max_gap must be >= 0 (s since an element's last update; 0 = no re-gate)"
            )
        if not self.coast_decay_time > 0:
            raise ValueError(
                f"coast_decay_time={self.coast_decay_time!r} must be > 0 (s; .inf = an unseen element "
                "keeps its velocity, eqs. 8-9)"
            )
        if not self.coast_decay_after >= 0:
            raise ValueError(
                f"coast_decay_after={self.coast_decay_after!r} must be >= 0 (s unseen before the velocity "
                "starts to decay; .inf = never)"
            )
        if self.initiation_clearance < 0:
            raise ValueError("initiation_clearance must be >= 0 (times an element's radii; 0 = no test)")
        if self.assignment_cost not in ASSIGNMENT_COSTS:
            raise ValueError(f"assignment_cost={self.assignment_cost!r} must be one of {ASSIGNMENT_COSTS}")
        if not 0.0 < self.gate_probability < 1.0:
            raise ValueError("gate_probability must lie in (0, 1)")
        if not 1 <= self.confirm_hits <= self.confirm_window <= 64:
            raise ValueError("need 1 <= confirm_hits <= confirm_window <= 64")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None, **overrides) -> "MappingConfig":
        """From a mapping (a dict, an OmegaConf node); unknown keys are an error."""
        values = dict(d or {}, **overrides)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(values) - names
        if unknown:
            raise KeyError(f"unknown mapping config keys: {sorted(unknown)}")
        tuples = ("detection_sigma", "partial_inflation", "detection_sigma_range")
        return cls(**{k: (tuple(v) if k in tuples else v) for k, v in values.items()})

    @classmethod
    def from_yaml(cls, path: str | Path, **overrides) -> "MappingConfig":
        """From a YAML file such as ``conf/runtime/mapping.yaml``."""
        with open(path) as fh:
            return cls.from_dict(yaml.safe_load(fh) or {}, **overrides)

    def replace(self, **overrides) -> "MappingConfig":
        return dataclasses.replace(self, **overrides)
