"""Classical ellipse detectors: one segmented scan in, one ellipse ``[tx, ty, psi, rx, ry]`` out.

numpy / scipy only, and PyYAML for ``load_detector_config`` (the runtime half may use them; nothing
here imports torch or ``learn``).

Every detector is a small dataclass whose keyword arguments are its tunable numbers; the
values used by the pipeline live in ``conf/detector/<name>.yaml`` (plain dicts of these
keyword arguments) and the same values are the keyword defaults here.

- ``least_squares``: the paper's baseline (Table V): bounded trust-region least squares of the
  algebraic ellipse residual on the Cartesian hit points.
- ``ransac``: the paper's RANSAC (Table V): 3-point circle candidates, inlier count, refit of
  the inliers with the least-squares fit.
- ``direct``: the closed-form ellipse-specific direct fit (Fitzgibbon 1999, in the numerically
  stable form of Halir & Flusser 1998).
- ``sensor_aware``: a geometric fit in range space that knows the sensor: ray-cast ranges of
  the candidate against the measured ranges, the beams beside the segment must miss it, the
  dataset's size prior, multi-start.

API::

    det = build_detector("sensor_aware", **cfg)     # cfg: the YAML dict
    params = det.fit(ranges, geometry)              # (5,), canonical; raises NoFit
    batch = det.fit_batch(segments, geometry)       # (N, 5), NaN rows where no fit
"""

from __future__ import annotations

from pathlib import Path

import yaml


class NoFit(ValueError):
    """A detector could not produce an ellipse from this segment; the message says why
    (fewer than 5 hits, collinear points, not an ellipse, fit diverged)."""


# Submodules import NoFit from here, so it is defined before them.
from ._common import Detector, extract_hits  # noqa: E402
from .direct import DirectDetector, conic_to_ellipse, fit_conic_direct  # noqa: E402
from .least_squares import LeastSquaresDetector, fit_algebraic  # noqa: E402
from .ransac import RansacDetector  # noqa: E402
from .sensor_aware import SensorAwareDetector  # noqa: E402

DETECTORS: dict[str, type[Detector]] = {
    "least_squares": LeastSquaresDetector,
    "ransac": RansacDetector,
    "direct": DirectDetector,
    "sensor_aware": SensorAwareDetector,
}


def build_detector(name: str, **cfg) -> Detector:
    """The detector registered as ``name``, built from its config keyword arguments.

    Unknown names raise ``KeyError`` listing the registered ones; unknown or misspelled keys
    raise ``TypeError`` (a config typo must not be silently ignored).
    """
    try:
        cls = DETECTORS[name]
    except KeyError:
        raise KeyError(f"unknown detector {name!r}; registered: {sorted(DETECTORS)}") from None
    return cls(**cfg)


def load_detector_config(name: str, conf_dir="conf/detector") -> dict:
    """The keyword arguments in ``<conf_dir>/<name>.yaml`` (an empty file means the defaults).

    A convenience for scripts outside Hydra.
    """
    path = Path(conf_dir) / f"{name}.yaml"
    cfg = yaml.safe_load(path.read_text()) or {}
    if not isinstance(cfg, dict):
        raise ValueError(f"{path}: expected a mapping of keyword arguments, got {type(cfg).__name__}")
    return cfg


__all__ = [
    "NoFit",
    "Detector",
    "extract_hits",
    "DETECTORS",
    "build_detector",
    "load_detector_config",
    "LeastSquaresDetector",
    "RansacDetector",
    "DirectDetector",
    "SensorAwareDetector",
    "fit_algebraic",
    "fit_conic_direct",
    "conic_to_ellipse",
]
