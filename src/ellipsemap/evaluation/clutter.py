"""What a detection of a real scan rests on: the two clutter measures of the real recordings.

A real room is walls, furniture and people; an ellipse detector that has only seen ellipses maps
every wall piece and every sparse cluster as one. Two measures of one scan's ellipses against the
scan's own returns, no labels needed:

- **on a straight wall**: the returns nearest the ellipse's centre belong to a straight run, one
  of consecutive returns (no step between neighbours above ``run_gap``) that spans at least
  ``wall_span`` and lies within ``wall_rms`` (RMS) of one line. A leg, a post or a barrel is
  round or short; a wall, a cupboard's face or a box side is a straight run.
- **unsupported**: no return lies within ``support`` of the ellipse's outline (a circle drawn
  in empty space behind a few sparse returns).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

OUTLINE_SAMPLES = 180  # points along an outline: spacing 1.7 cm at a 0.5 m radius


@dataclass(frozen=True)
class ClutterCriteria:
    window: float = 0.3  # m: the returns within this of the centre are the ellipse's neighbourhood
    run_gap: float = 0.1  # m: a step between neighbouring returns that ends a run
    wall_span: float = 0.3  # m: a straight run at least this long is a wall
    wall_rms: float = 0.015  # m: and within this of its line (RMS)
    support: float = 0.05  # m: a return this near the outline supports the ellipse


def outline(z: np.ndarray) -> np.ndarray:
    """``(K, OUTLINE_SAMPLES, 2)`` points on the outlines of the ellipses ``z`` (K, 5)."""
    z = np.asarray(z, dtype=np.float64).reshape(-1, 5)
    a = np.linspace(0.0, 2.0 * np.pi, OUTLINE_SAMPLES, endpoint=False)
    c, s = np.cos(z[:, 2])[:, None], np.sin(z[:, 2])[:, None]
    u, v = z[:, 3:4] * np.cos(a), z[:, 4:5] * np.sin(a)
    return np.stack([z[:, :1] + c * u - s * v, z[:, 1:2] + s * u + c * v], axis=-1)


def unsupported(z: np.ndarray, points: np.ndarray, criteria: ClutterCriteria) -> np.ndarray:
    """(K,) whether no return of ``points`` (n, 2; finite, in beam order) lies within
    ``criteria.support`` of each ellipse's outline."""
    z = np.asarray(z, dtype=np.float64).reshape(-1, 5)
    if len(z) == 0:
        return np.zeros(0, bool)
    if len(points) == 0:
        return np.ones(len(z), bool)
    o = outline(z)  # (K, S, 2)
    out = np.ones(len(z), bool)
    for k in range(len(z)):
        near = points[np.hypot(*(points - z[k, :2]).T) <= z[k, 3:5].max() + criteria.support]
        if len(near):
            d = np.hypot(*(near[:, None, :] - o[k][None, :, :]).transpose(2, 0, 1)).min()
            out[k] = d > criteria.support
    return out


def straight_run(points: np.ndarray, i: int, criteria: ClutterCriteria) -> bool:
    """Whether return ``i`` of ``points`` (n, 2, in beam order) lies on a straight run."""
    steps = np.hypot(*np.diff(points, axis=0).T)
    lo = i
    while lo > 0 and steps[lo - 1] <= criteria.run_gap:
        lo -= 1
    hi = i
    while hi < len(steps) and steps[hi] <= criteria.run_gap:
        hi += 1
    run = points[lo : hi + 1]
    if len(run) < 3:
        return False
    centred = run - run.mean(axis=0)
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    along = centred @ vt[0]
    rms = sv[1] / np.sqrt(len(run)) if len(sv) > 1 else 0.0
    return bool(np.ptp(along) >= criteria.wall_span and rms <= criteria.wall_rms)


def on_wall(z: np.ndarray, points: np.ndarray, criteria: ClutterCriteria) -> np.ndarray:
    """(K,) whether each ellipse of ``z`` rests on a straight run of ``points`` (n, 2; finite, in
    beam order): the return nearest its centre, within ``criteria.window``, lies on one."""
    z = np.asarray(z, dtype=np.float64).reshape(-1, 5)
    out = np.zeros(len(z), bool)
    if len(points) < 3:
        return out
    for k in range(len(z)):
        d = np.hypot(*(points - z[k, :2]).T)
        i = int(d.argmin())
        out[k] = d[i] <= criteria.window and straight_run(points, i, criteria)
    return out


def scan_points(ranges: np.ndarray, geometry, range_max: float) -> np.ndarray:
    """The returns of one scan (n, 2) in the sensor frame, in beam order: finite ranges in
    ``[geometry.range_min, range_max]``."""
    r = np.asarray(ranges, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r >= geometry.range_min) & (r <= range_max)
    return geometry.to_points(np.where(ok, r, np.nan))[ok]
