"""The mapping's numbers, as one dataclass whose defaults equal ``conf/runtime/mapping.yaml``.

The code holds none of these numbers; a test checks that the defaults below and the YAML agree.
Each field declares its range (:func:`ellipsemap.settings.setting`), refused outside it at load.
Units: m, s, rad. See the YAML for what each one means.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from ellipsemap.settings import check_settings, setting

ASSIGNMENT_COSTS = ("likelihood", "mahalanobis")


# Ceilings where a larger value overflows the filter: with every stamp within input.max_abs_stamp
# (<= 1e12 s, so dt <= 2e12 s), an sd up to SD_MAX keeps sd^2 dt^3 near 1e43 and the products of
# covariances (S, its determinant) far from the float's 1.8e308
SD_MAX = "1e3"
FRACTION = "[0, 1]"


@dataclass(frozen=True)
class MappingConfig:
    # process model (eqs. 8-12): continuous white noise, Q integrated over dt
    sigma_a: float = setting(f"[0, {SD_MAX}]", 0.5, note="m/s^2 per sqrt(Hz); squared times dt^3 in Q")
    sigma_alpha: float = setting(f"[0, {SD_MAX}]", 1.0, note="rad/s^2 per sqrt(Hz); squared times dt^3 in Q")
    sigma_r: float = setting(f"[0, {SD_MAX}]", 0.005, note="m per sqrt(s); squared times dt in Q")
    # the mean velocity of an unseen element decays (Singer's model; the covariance stays eqs. 8-12's)
    coast_decay_time: float = setting("(0, inf]", 1.0, note="s; .inf = an unseen element keeps its velocity")
    coast_decay_after: float = setting("[0, inf]", 0.3, note="s unseen before the decay; .inf = never")
    # default detection noise R (eqs. 13-15)
    detection_sigma: tuple = setting(  # 5 sd, or a row per range
        f"(0, {SD_MAX}]", (0.03, 0.03, 0.05, 0.02, 0.02), note="sd of [tx, ty, psi, rx, ry] (m, m, rad, m, m)"
    )
    detection_sigma_contour: float = setting(f"[0, {SD_MAX}]", 0.02, note="m rad; 0 = psi sd constant")
    detection_sigma_psi_max: float = setting(f"(0, {SD_MAX}]", 1.5708, note="rad")
    detection_frame: str = "sensor"
    detection_sigma_range: tuple[float, ...] = setting("[0, inf)", (), increasing=True, note="m")
    # association
    gate_probability: float = setting("(0, 1)", 0.999, note="of the chi-square gate")
    axis_swap: bool = True
    assignment_cost: str = "likelihood"
    reach_speed: float = setting("[0, inf]", 1.5, note="m/s; .inf = no reach test")
    reach_margin: float = setting("[0, inf]", 1.0, note="m; .inf = no reach test")
    # initiation (eqs. 16-20)
    init_sigma_v: float = setting(f"[0, {SD_MAX}]", 1.0, note="m/s; squared times dt^2 in the prediction")
    init_sigma_w: float = setting(f"[0, {SD_MAX}]", 1.0, note="rad/s; squared times dt^2 in the prediction")
    min_radius: float = setting("(0, 10]", 0.01, note="m; the largest object is 1 m across")
    # life cycle
    confirm_hits: int = setting("[1, 64]", 3, note="hits within confirm_window")
    confirm_window: int = setting("[1, 64]", 5, order=">= confirm_hits", note="scans: a 64-bit history")
    max_age: float = setting("(0, inf)", 1.0, note="s")
    max_position_trace: float = setting("(0, inf)", 16.0, note="m^2")
    max_tentative_misses: int = setting("[1, 1e6]", 3, note="consecutive misses; 0: every new one goes")
    occlusion_margin: float = setting("[0, inf)", 0.1, note="m")
    occlusion_fraction: float = setting("(0, 1]", 0.5, note="of the element's beams; 0 would hide it always")
    duplicate_fraction: float = setting(FRACTION, 0.5, note="of the larger major radius; 0 = no test")
    initiation_clearance: float = setting("[0, 100]", 1.0, note="times an element's radii; 0 = no test")
    partial_inflation: tuple[float, ...] = setting(
        "[1, 1e6]", (4.0, 4.0, 100.0, 100.0, 100.0), size=5, note="of R's variances [tx, ty, psi, rx, ry]"
    )
    partial_position_sigma: float = setting(f"[0, {SD_MAX}]", 1.0, note="m; 0 = no update")
    partial_reach: float = setting("(0, inf]", 4.0, note="times the element's major radius; .inf = no test")
    partial_hidden_fraction: float = setting(FRACTION, 0.0, note="0 = only an element never seen whole")
    partial_initiation_scans: int = setting("[0, 1e6]", 5, note="scans; 0 = a partial view never starts one")
    partial_initiation_radius: float = setting("(0, inf)", 0.3, note="m")
    manoeuvre_sigma_v: float = setting(f"[0, {SD_MAX}]", 1.0, note="m/s; 0 = off")
    manoeuvre_horizon: float = setting(
        "[0, 1e6]", 0.2, note="s; squared with manoeuvre_sigma_v in the re-gate's covariance"
    )
    manoeuvre_max_gap: float = setting("[0, inf)", 1.0, note="s since the last update; 0 = no re-gate")

    def __post_init__(self):
        check_settings(self, "mapping")
        rows = np.atleast_2d(np.asarray(self.detection_sigma, dtype=np.float64))
        ranges = tuple(float(r) for r in self.detection_sigma_range)
        object.__setattr__(self, "detection_sigma_range", ranges)
        if rows.ndim != 2 or rows.shape[1] != 5 or len(rows) != max(len(ranges), 1):
            raise ValueError(
                "mapping.detection_sigma needs 5 sd [tx, ty, psi, rx, ry], or one such row per "
                f"range of mapping.detection_sigma_range (got {len(rows)} row(s) of {rows.shape[1:]}, "
                f"{len(ranges)} range(s))"
            )
        object.__setattr__(
            self,
            "detection_sigma",
            tuple(float(v) for v in rows[0])
            if not ranges
            else tuple(tuple(float(v) for v in row) for row in rows),
        )
        object.__setattr__(self, "partial_inflation", tuple(float(s) for s in self.partial_inflation))
        if self.detection_frame not in ("sensor", "polar"):
            raise ValueError(
                f"mapping.detection_frame={self.detection_frame!r}: sensor ([tx, ty] sd) or polar "
                "([range, cross-range] sd about the detection's bearing)"
            )
        if self.assignment_cost not in ASSIGNMENT_COSTS:
            cost = self.assignment_cost
            raise ValueError(f"mapping.assignment_cost={cost!r} must be one of {ASSIGNMENT_COSTS}")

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
