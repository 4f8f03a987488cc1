"""Synthetic scenes of many objects, for a detector that reads the whole scan at once.

A scene holds up to ``n_max`` ellipses from the paper's distribution, each accepted by the
single-object generator's rules (wholly inside the field of view, off the sensor's half plane,
seen inside the range window) and clear of every ellipse already placed; some are placed
touching one already there, at a small gap, because neighbours that nearly touch are what
segmentation gets wrong. Walls and rectangular boxes, which are not ellipses, clutter it.
Every beam returns the nearest surface, with Gaussian range noise.

Every body is centrally symmetric and convex: ``[x, y, angle, a, b]`` is an ellipse with radii
``a >= b`` or a box with half-sides ``a, b`` along its axes (a wall is a box with ``b = 0``).
Its support function along a unit normal ``n`` is ``sqrt((a n.u)^2 + (b n.v)^2)`` (ellipse) or
``a |n.u| + b |n.v|`` (box). The signed distance between two such bodies is the signed
distance of the centre offset ``p`` to their Minkowski sum, ``max_n n.p - h_A(n) - h_B(n)``:
positive is the gap, negative an overlap (or one inside the other). Any ``n`` gives a lower
bound, so a positive value is a proof that the two are apart. Placing a body touching another
solves the same sum along a ray: the centre offset ``s u`` at which the gap is ``g`` has
``s = min_n (h_A(n) + h_B(n) + g) / n.u``. Both are one-dimensional searches over ``n``,
vectorised over every pair at once.

Scenes are synthesised a batch at a time (placement vectorised over the scenes of a batch,
ray casting over beams x bodies x scenes). A shard file is a sequence of NPY records, a JSON
``meta`` and one zlib-compressed record per array (ranges as ``RangeCodec`` codes, delta-coded
along the beams; every array's bytes split into planes), byte-identical for the same content.
"""

from __future__ import annotations

import json
import math
import zlib
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from ellipsemap.data.distribution import EllipseDistribution
from ellipsemap.data.store import CARD, SPLITS, RangeCodec, atomic_write_bytes, sha256_file
from ellipsemap.geometry import canonical
from ellipsemap.sensor import LidarGeometry, angular_extent, ray_ellipse_range

BATCH = 2000  # scenes placed together; part of the random stream (changing it changes the files)

# Rejection reasons, per kind of body, as the card counts them.
ELLIPSE_REJECTIONS = ("extent", "fov", "range", "unseen", "overlap", "given_up")
CLUTTER_REJECTIONS = ("sensor", "range", "overlap", "given_up")
_EXTENT, _FOV, _RANGE, _UNSEEN, _OVERLAP, _SENSOR = 1, 2, 3, 4, 5, 6
_REASON = {
    _EXTENT: "extent",
    _FOV: "fov",
    _RANGE: "range",
    _UNSEEN: "unseen",
    _OVERLAP: "overlap",
    _SENSOR: "sensor",
}

# The searches over the normal's angle: a grid over the half circle that can hold the answer,
# then golden-section steps around the best grid point (each shrinks the bracket by 0.618).
_GAP_GRID, _GAP_STEPS = 24, 24
_TOUCH_GRID, _TOUCH_STEPS = 16, 24
_INVPHI = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True)
class SceneConfig:
    """What goes into a scene (conf/scenes): counts, probabilities and sizes."""

    n_min: int = 0
    n_max: int = 12
    p_touch: float = 0.4
    gap_min: float = 0.005
    gap_max: float = 0.10
    p_wall: float = 0.5
    max_walls: int = 3
    wall_length: tuple = (1.0, 8.0)
    max_boxes: int = 4
    box_side: tuple = (0.1, 1.0)
    max_attempts: int = 50
    touching: float = 0.05

    @classmethod
    def from_config(cls, c) -> "SceneConfig":
        return cls(
            n_min=int(c["n_min"]),
            n_max=int(c["n_max"]),
            p_touch=float(c["p_touch"]),
            gap_min=float(c["gap_min"]),
            gap_max=float(c["gap_max"]),
            p_wall=float(c["p_wall"]),
            max_walls=int(c["max_walls"]),
            wall_length=tuple(float(v) for v in c["wall_length"]),
            max_boxes=int(c["max_boxes"]),
            box_side=tuple(float(v) for v in c["box_side"]),
            max_attempts=int(c["max_attempts"]),
            touching=float(c["touching"]),
        )


# --- distances between bodies -------------------------------------------------------------------


class _Pairs:
    """Pairs of bodies: ``a`` always an ellipse, ``b`` an ellipse or a box (``b_ellipse``)."""

    def __init__(self, a, b, b_ellipse: bool):
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        self.b_ellipse = b_ellipse
        self.v = {
            "dx": b[:, 0] - a[:, 0],
            "dy": b[:, 1] - a[:, 1],
            "ca": np.cos(a[:, 2]),
            "sa": np.sin(a[:, 2]),
            "aa": a[:, 3],
            "ab": a[:, 4],
            "cb": np.cos(b[:, 2]),
            "sb": np.sin(b[:, 2]),
            "ba": b[:, 3],
            "bb": b[:, 4],
        }

    def take(self, idx) -> "_Pairs":
        out = object.__new__(_Pairs)
        out.b_ellipse, out.v = self.b_ellipse, {k: x[idx] for k, x in self.v.items()}
        return out

    def f(self, theta):
        """``n.p - h_A(n) - h_B(n)`` at normal angle ``theta`` (per pair, any trailing axes)."""
        v = {k: x.reshape(x.shape + (1,) * (theta.ndim - 1)) for k, x in self.v.items()}
        ct, st = np.cos(theta), np.sin(theta)
        u, w = ct * v["ca"] + st * v["sa"], st * v["ca"] - ct * v["sa"]
        h = np.sqrt((v["aa"] * u) ** 2 + (v["ab"] * w) ** 2)
        u, w = ct * v["cb"] + st * v["sb"], st * v["cb"] - ct * v["sb"]
        if self.b_ellipse:
            h += np.sqrt((v["ba"] * u) ** 2 + (v["bb"] * w) ** 2)
        else:
            h += v["ba"] * np.abs(u) + v["bb"] * np.abs(w)
        return ct * v["dx"] + st * v["dy"] - h


def _golden(f, lo, hi, steps):
    """Largest value of each row's ``f`` on ``[lo, hi]`` found by golden-section search (``f``
    unimodal there): the value, and where."""
    c, d = hi - _INVPHI * (hi - lo), lo + _INVPHI * (hi - lo)
    fc, fd = f(c), f(d)
    for _ in range(steps):
        left = fc > fd
        hi, lo = np.where(left, d, hi), np.where(left, lo, c)
        x = np.where(left, hi - _INVPHI * (hi - lo), lo + _INVPHI * (hi - lo))
        fx = f(x)
        c, d, fc, fd = (
            np.where(left, x, d),
            np.where(left, c, x),
            np.where(left, fx, fd),
            np.where(left, fc, fx),
        )
    better = fc > fd
    return np.where(better, fc, fd), np.where(better, c, d)


def signed_gap(pairs: _Pairs, certify_only: bool = False):
    """Signed distance between the bodies of each pair (m): the gap, or minus the overlap.

    A positive answer is a maximum over normals where the function is quasi-concave (its
    superlevel sets are the normals of lines that separate the two), so a grid over the half
    circle facing the offset (the only normals with ``n.p > 0``) and golden steps around the
    best grid point find it. ``certify_only``: refine only pairs no grid normal separates
    (enough to tell apart from overlapping).
    """
    n = len(pairs.v["dx"])
    if n == 0:
        return np.zeros(0)
    facing = np.arctan2(pairs.v["dy"], pairs.v["dx"])
    step = math.pi / _GAP_GRID
    grid = facing[:, None] + (np.arange(_GAP_GRID) + 0.5) * step - math.pi / 2
    values = pairs.f(grid)
    j = np.argmax(values, axis=1)
    best, at = values[np.arange(n), j], grid[np.arange(n), j]
    todo = np.flatnonzero(best <= 0) if certify_only else np.arange(n)
    if todo.size:
        refined, _ = _golden(pairs.take(todo).f, at[todo] - step, at[todo] + step, _GAP_STEPS)
        best[todo] = np.maximum(best[todo], refined)
    return best


def offset_at_gap(pairs: _Pairs, phi, gap):
    """Distance ``s`` along bearing ``phi`` from body a's centre at which body b, centred there,
    is ``gap`` from a (the pairs' own offsets are ignored).

    ``(h_A + h_B + gap) / cos(theta - phi)`` over normals within 90 deg of the bearing is
    quasi-convex (its sublevel sets are the normals of lines separating the point from the
    sum), so a grid and golden steps find its minimum.
    """
    phi, gap = np.asarray(phi, np.float64), np.asarray(gap, np.float64)
    if phi.size == 0:
        return np.zeros(0)
    still = pairs.take(slice(None))
    still.v["dx"], still.v["dy"] = np.zeros_like(phi), np.zeros_like(phi)

    def ray(theta):
        lead = (slice(None),) + (None,) * (theta.ndim - 1)
        return -(gap[lead] - still.f(theta)) / np.cos(theta - phi[lead])  # negated: a maximum

    step = math.pi / _TOUCH_GRID
    grid = phi[:, None] + (np.arange(_TOUCH_GRID) + 0.5) * step - math.pi / 2
    values = ray(grid)
    j = np.argmax(values, axis=1)
    at = grid[np.arange(len(phi)), j]
    lo, hi = np.maximum(at - step, phi - math.pi / 2), np.minimum(at + step, phi + math.pi / 2)
    best, _ = _golden(ray, lo, hi, _TOUCH_STEPS)
    return -np.maximum(best, values.max(axis=1))


def _outer(bodies, ellipse: bool):
    """Radius of the smallest centred disc holding each body."""
    return bodies[..., 3] if ellipse else np.hypot(bodies[..., 3], bodies[..., 4])


def _inner(bodies, ellipse: bool):
    """Radius of the largest centred disc inside each body."""
    return bodies[..., 4] if ellipse else np.minimum(bodies[..., 3], bodies[..., 4])


def _box_point_distance(boxes, x=0.0, y=0.0):
    """Distance from a point (the sensor by default) to each box (0 inside), and whether inside."""
    c, s = np.cos(boxes[..., 2]), np.sin(boxes[..., 2])
    px, py = x - boxes[..., 0], y - boxes[..., 1]
    lx, ly = np.abs(c * px + s * py), np.abs(c * py - s * px)
    ox, oy = np.maximum(lx - boxes[..., 3], 0.0), np.maximum(ly - boxes[..., 4], 0.0)
    return np.hypot(ox, oy), (lx <= boxes[..., 3]) & (ly <= boxes[..., 4])


def wall_endpoints(walls):
    """``[x0, y0, x1, y1]`` of walls held as bodies ``[x, y, angle, half_length, 0]``."""
    c, s = np.cos(walls[..., 2]) * walls[..., 3], np.sin(walls[..., 2]) * walls[..., 3]
    return np.stack([walls[..., 0] - c, walls[..., 1] - s, walls[..., 0] + c, walls[..., 1] + s], axis=-1)


def wall_bodies(endpoints):
    """Walls ``[x0, y0, x1, y1]`` as bodies ``[x, y, angle, half_length, 0]`` (NaN rows stay NaN)."""
    e = np.asarray(endpoints, np.float64)
    dx, dy = e[..., 2] - e[..., 0], e[..., 3] - e[..., 1]
    return np.stack(
        [
            (e[..., 0] + e[..., 2]) / 2,
            (e[..., 1] + e[..., 3]) / 2,
            np.arctan2(dy, dx),
            np.hypot(dx, dy) / 2,
            np.zeros_like(dx),
        ],
        axis=-1,
    )


def box_edges(boxes):
    """The four edges ``(..., 4, [x0, y0, x1, y1])`` of boxes ``[x, y, angle, a, b]``."""
    c, s = np.cos(boxes[..., 2]), np.sin(boxes[..., 2])
    ux, uy = c * boxes[..., 3], s * boxes[..., 3]
    vx, vy = -s * boxes[..., 4], c * boxes[..., 4]
    x, y = boxes[..., 0], boxes[..., 1]
    corners = [
        (x + ux + vx, y + uy + vy),
        (x - ux + vx, y - uy + vy),
        (x - ux - vx, y - uy - vy),
        (x + ux - vx, y + uy - vy),
    ]
    edges = [(*corners[i], *corners[(i + 1) % 4]) for i in range(4)]
    return np.stack([np.stack(e, axis=-1) for e in edges], axis=-2)


# --- the sensor's view ---------------------------------------------------------------------------


def _into_fov(lo, hi, geometry: LidarGeometry):
    """Bearings shifted by whole turns so that ``lo`` lies in ``[angle_min, angle_min + 2 pi)``."""
    shift = np.floor(
        (np.where(np.isfinite(lo), lo, geometry.angle_min) - geometry.angle_min) / (2 * np.pi)
    ) * (2 * np.pi)
    return lo - shift, hi - shift


def _beam_runs(lo, width, geometry: LidarGeometry):
    """Beams whose bearing lies in ``[lo, lo + width]`` (modulo a turn), a beam of margin each
    side: ``(item, first, count)`` runs, at most two per item (the interval, and its part past a
    turn, which reappears at the start of the field of view)."""
    amin, inc, nb = geometry.angle_min, geometry.angle_increment, geometry.n_beams
    lo = amin + np.mod(lo - amin, 2 * np.pi)
    first = np.maximum(np.floor((lo - amin) / inc), 0).astype(np.int64)
    last = np.minimum(np.ceil((lo + width - amin) / inc), nb - 1).astype(np.int64)
    last2 = np.minimum(np.ceil((lo + width - 2 * np.pi - amin) / inc), first - 1).astype(np.int64)
    item = np.arange(len(lo))
    items = np.concatenate([item, item])
    firsts = np.concatenate([first, np.zeros_like(first)])
    counts = np.maximum(np.concatenate([last - first + 1, last2 + 1]), 0)
    keep = counts > 0
    return items[keep], firsts[keep], counts[keep]


def _expand(items, firsts, counts):
    """``(item, beam)`` of every beam of every run."""
    item = np.repeat(items, counts)
    starts = np.cumsum(counts) - counts
    return item, np.repeat(firsts, counts) + np.arange(int(counts.sum())) - np.repeat(starts, counts)


def ray_segment_range(angles, segments):
    """Distance from the sensor along each ray to the segment ``[x0, y0, x1, y1]``; NaN on a miss.

    ``t d = p0 + u e`` solved with cross products: ``t = p0 x e / d x e``, ``u = p0 x d / d x e``.
    """
    a = np.asarray(angles, np.float64)
    s = np.asarray(segments, np.float64)
    dx, dy = np.cos(a), np.sin(a)
    x0, y0 = s[..., 0], s[..., 1]
    ex, ey = s[..., 2] - x0, s[..., 3] - y0
    with np.errstate(divide="ignore", invalid="ignore"):
        den = dx * ey - dy * ex
        t = (x0 * ey - y0 * ex) / den
        u = (x0 * dy - y0 * dx) / den
        return np.where((t > 0) & (u >= 0) & (u <= 1), t, np.nan)


def _view_reasons(cand, geometry: LidarGeometry):
    """The single-object generator's rules for each candidate ellipse: 0 where it passes."""
    reason = np.zeros(len(cand), np.int8)
    lo, hi = angular_extent(cand)
    reason[~np.isfinite(lo)] = _EXTENT
    lo, hi = _into_fov(lo, hi, geometry)
    with np.errstate(invalid="ignore"):
        inside = (lo >= geometry.angle_min) & (hi <= geometry.angle_max)
    reason[(reason == 0) & ~inside] = _FOV
    ok = reason == 0
    # Nearer than range_min or farther than range_max only if its bounding disc says it may be.
    d = np.hypot(cand[:, 0], cand[:, 1])
    check = np.flatnonzero(
        ok & ((d - cand[:, 3] < geometry.range_min) | (d + cand[:, 3] > geometry.range_max))
    )
    if check.size:
        first = np.ceil((lo[check] - geometry.angle_min) / geometry.angle_increment).astype(np.int64)
        last = np.floor((hi[check] - geometry.angle_min) / geometry.angle_increment).astype(np.int64)
        item, beam = _expand(np.arange(check.size), first, np.maximum(last - first + 1, 0))
        r = ray_ellipse_range(geometry.angles[beam], cand[check][item])
        bad = np.isfinite(r) & ((r < geometry.range_min) | (r > geometry.range_max))
        reason[check[np.bincount(item, bad, minlength=check.size) > 0]] = _RANGE
    with np.errstate(invalid="ignore"):
        no_beam = np.floor((hi - geometry.angle_min) / geometry.angle_increment) < np.ceil(
            (lo - geometry.angle_min) / geometry.angle_increment
        )
    reason[(reason == 0) & no_beam] = _UNSEEN
    return reason


def _overlaps(placed, count, cand, cand_ellipse: bool):
    """Whether each candidate body meets (or holds, or lies in) one of its scene's ellipses."""
    valid = np.arange(placed.shape[1])[None, :] < count[:, None]
    with np.errstate(invalid="ignore"):
        d = np.hypot(placed[..., 0] - cand[:, None, 0], placed[..., 1] - cand[:, None, 1])
        near = valid & (d - placed[..., 3] - _outer(cand, cand_ellipse)[:, None] <= 0)
    row, slot = np.nonzero(near)
    bad = np.zeros(len(cand), bool)
    if row.size:
        gap = signed_gap(_Pairs(placed[row, slot], cand[row], cand_ellipse), certify_only=True)
        bad[row[gap <= 0]] = True
    return bad


# --- placement -----------------------------------------------------------------------------------


@dataclass
class Layout:
    """The bodies of a batch of scenes (NaN rows beyond each count), and what was rejected."""

    ellipses: np.ndarray  # (N, n_max, 5), placement order
    walls: np.ndarray  # (N, max_walls, 5) bodies [x, y, angle, half_length, 0]
    boxes: np.ndarray  # (N, max_boxes, 5) bodies [x, y, angle, a, b] (half-sides)
    rejected: dict = field(default_factory=dict)


def _counts(rng, n, low, high):
    return rng.integers(low, high + 1, n) if high >= low else np.zeros(n, np.int64)


def _place(want, store, draw, reasons, max_attempts, tally):
    """Fill ``store`` slot by slot, every scene of the batch at once: each wanted body is drawn
    again until it passes or ``max_attempts`` are spent (then that scene has one body fewer)."""
    count = np.zeros(len(want), np.int64)
    for k in range(store.shape[1]):
        pending = np.flatnonzero(want > k)
        for _ in range(max_attempts):
            if pending.size == 0:
                break
            cand = draw(pending, count[pending])
            reason = reasons(cand, pending, count[pending])
            for code, n in zip(*np.unique(reason[reason > 0], return_counts=True)):
                tally[_REASON[int(code)]] += int(n)
            ok = reason == 0
            s = pending[ok]
            store[s, count[s]] = cand[ok]
            count[s] += 1
            pending = pending[~ok]
        tally["given_up"] += int(pending.size)
    return count


def _anchored(rng_u, placed, count, shape, touch, shape_ellipse, cfg: SceneConfig):
    """Move the touching candidates next to an ellipse of their scene, at a random bearing from
    its centre and a gap ``U[gap_min, gap_max]``."""
    t = np.flatnonzero(touch)
    if t.size:
        anchor = placed[t, np.minimum((rng_u[t, 0] * count[t]).astype(np.int64), count[t] - 1)]
        phi = 2 * np.pi * rng_u[t, 1]
        gap = cfg.gap_min + rng_u[t, 2] * (cfg.gap_max - cfg.gap_min)
        s = offset_at_gap(_Pairs(anchor, shape[t], shape_ellipse), phi, gap)
        shape[t, 0] = anchor[:, 0] + s * np.cos(phi)
        shape[t, 1] = anchor[:, 1] + s * np.sin(phi)
    return shape


def place(rng, n: int, geometry: LidarGeometry, dist: EllipseDistribution, cfg: SceneConfig) -> Layout:
    """Draw the bodies of ``n`` scenes: ellipses first, then walls and boxes clear of them."""
    K = cfg.n_max
    ell = np.full((n, K, 5), np.nan)
    rejected = {
        "ellipse": dict.fromkeys(ELLIPSE_REJECTIONS, 0),
        "wall": dict.fromkeys(CLUTTER_REJECTIONS, 0),
        "box": dict.fromkeys(CLUTTER_REJECTIONS, 0),
    }

    def draw_ellipse(pending, count):
        shape = dist.sample(rng, len(pending), geometry)
        u = rng.random((len(pending), 4))
        touch = (u[:, 3] < cfg.p_touch) & (count > 0)
        return _anchored(u, ell[pending], count, shape, touch, True, cfg)

    def check_ellipse(cand, pending, count):
        reason = _view_reasons(cand, geometry)
        ok = np.flatnonzero(reason == 0)
        reason[ok[_overlaps(ell[pending[ok]], count[ok], cand[ok], True)]] = _OVERLAP
        return reason

    want = _counts(rng, n, cfg.n_min, cfg.n_max)
    n_ell = _place(want, ell, draw_ellipse, check_ellipse, cfg.max_attempts, rejected["ellipse"])

    def clutter(size_of):
        def draw(pending, count):
            m = len(pending)
            shape = np.zeros((m, 5))
            shape[:, :2] = dist.sample(rng, m, geometry)[:, :2]
            u = rng.random((m, 6))
            shape[:, 2] = np.pi * u[:, 4]
            shape[:, 3], shape[:, 4] = size_of(u[:, 5], rng.random(m))
            touch = (u[:, 3] < cfg.p_touch) & (n_ell[pending] > 0)
            return _anchored(u, ell[pending], n_ell[pending], shape, touch, False, cfg)

        def check(cand, pending, count):
            reason = np.zeros(len(cand), np.int8)
            d, inside = _box_point_distance(cand)
            reason[(d < geometry.range_min) | inside] = _SENSOR
            reason[(reason == 0) & (np.hypot(cand[:, 0], cand[:, 1]) > geometry.range_max)] = _RANGE
            ok = np.flatnonzero(reason == 0)
            reason[ok[_overlaps(ell[pending[ok]], n_ell[pending[ok]], cand[ok], False)]] = _OVERLAP
            return reason

        return draw, check

    def wall_size(u, _):
        lo, hi = cfg.wall_length
        return (lo + u * (hi - lo)) / 2, np.zeros_like(u)

    def box_size(u, v):
        lo, hi = cfg.box_side
        return (lo + u * (hi - lo)) / 2, (lo + v * (hi - lo)) / 2

    walls = np.full((n, cfg.max_walls, 5), np.nan)
    has_walls = rng.random(n) < cfg.p_wall
    want = np.where(has_walls, _counts(rng, n, 1, cfg.max_walls), 0)
    _place(want, walls, *clutter(wall_size), cfg.max_attempts, rejected["wall"])
    boxes = np.full((n, cfg.max_boxes, 5), np.nan)
    want = _counts(rng, n, 0, cfg.max_boxes)
    _place(want, boxes, *clutter(box_size), cfg.max_attempts, rejected["box"])
    return Layout(ell, walls, boxes, rejected)


# --- labels --------------------------------------------------------------------------------------


@dataclass
class Scenes:
    """A batch of labelled scenes (see ``SceneSet`` for the fields); ``stats`` for the card."""

    ranges: np.ndarray  # (N, n_beams) float64, NaN = miss
    owner: np.ndarray  # (N, n_beams) int8
    objects: np.ndarray  # (N, K, 5) float32
    visible: np.ndarray  # (N, K) int16
    hidden: np.ndarray  # (N, K) float32
    gap: np.ndarray  # (N, K) float32
    n_objects: np.ndarray  # (N,) int8
    walls: np.ndarray  # (N, max_walls, 4) float32 [x0, y0, x1, y1]
    boxes: np.ndarray  # (N, max_boxes, 5) float32 [x, y, angle, a, b]
    stats: dict = field(default_factory=dict)

    def __len__(self):
        return len(self.ranges)


def _cast(geometry: LidarGeometry, ell, n_ell, segments):
    """Noise-free nearest range per beam, the ellipse slot that owns it (-1: a segment or none),
    and per ellipse the beams it would return alone (in the window) and those it wins."""
    N, K = ell.shape[:2]
    nb = geometry.n_beams
    es, ek = np.nonzero(np.arange(K)[None, :] < n_ell[:, None])
    e = ell[es, ek]
    lo, hi = angular_extent(e)
    whole = ~np.isfinite(lo)  # reaches the sensor's half plane: every beam may see it
    item, beam = _expand(
        *_beam_runs(np.where(whole, geometry.angle_min, lo), np.where(whole, 2 * np.pi, hi - lo), geometry)
    )
    r_e = ray_ellipse_range(geometry.angles[beam], e[item])
    hit = np.isfinite(r_e)
    item, key_e, r_e = item[hit], es[item[hit]] * nb + beam[hit], r_e[hit]

    seg_scene, seg_slot = np.nonzero(np.isfinite(segments[..., 0]))
    s = segments[seg_scene, seg_slot]
    b0, b1 = np.arctan2(s[:, 1], s[:, 0]), np.arctan2(s[:, 3], s[:, 2])
    sweep = np.mod(b1 - b0 + np.pi, 2 * np.pi) - np.pi
    sitem, sbeam = _expand(*_beam_runs(np.where(sweep > 0, b0, b1), np.abs(sweep), geometry))
    r_s = ray_segment_range(geometry.angles[sbeam], s[sitem])
    shit = np.isfinite(r_s)
    key_s, r_s = seg_scene[sitem[shit]] * nb + sbeam[shit], r_s[shit]

    best = np.full(N * nb, np.inf)
    np.minimum.at(best, key_s, r_s)
    np.minimum.at(best, key_e, r_e)
    wins = r_e <= best[key_e]
    owner = np.full(N * nb, -1, np.int8)
    owner[key_e[wins]] = ek[item[wins]]
    seen = (r_e >= geometry.range_min) & (r_e <= geometry.range_max)
    alone = np.zeros((N, K), np.int64)
    won = np.zeros((N, K), np.int64)
    alone[es, ek] = np.bincount(item[seen], minlength=len(e))
    won[es, ek] = np.bincount(item[seen & wins], minlength=len(e))
    best[~np.isfinite(best)] = np.nan
    return best.reshape(N, nb), owner.reshape(N, nb), alone, won


def _gaps(ell, n_ell, clutter, touching: float):
    """Least distance from each ellipse to anything else in its scene (inf if alone), and the
    pairs closer than ``touching``. Exact distances only for pairs whose bounding discs say they
    may be the nearest (or may touch)."""
    N, K = ell.shape[:2]
    valid = np.arange(K)[None, :] < n_ell[:, None]
    cvalid = np.isfinite(clutter[..., 0])
    with np.errstate(invalid="ignore"):
        d_ee = np.hypot(ell[:, :, None, 0] - ell[:, None, :, 0], ell[:, :, None, 1] - ell[:, None, :, 1])
        d_ec = np.hypot(
            ell[:, :, None, 0] - clutter[:, None, :, 0], ell[:, :, None, 1] - clutter[:, None, :, 1]
        )
        pair_ee = valid[:, :, None] & valid[:, None, :] & ~np.eye(K, dtype=bool)[None]
        pair_ec = valid[:, :, None] & cvalid[:, None, :]
        lb_ee = np.where(pair_ee, d_ee - ell[:, :, None, 3] - ell[:, None, :, 3], np.inf)
        ub_ee = np.where(pair_ee, d_ee - ell[:, :, None, 4] - ell[:, None, :, 4], np.inf)
        lb_ec = np.where(pair_ec, d_ec - ell[:, :, None, 3] - _outer(clutter, False)[:, None, :], np.inf)
        ub_ec = np.where(pair_ec, d_ec - ell[:, :, None, 4] - _inner(clutter, False)[:, None, :], np.inf)
    bound = np.maximum(
        np.minimum(ub_ee.min(axis=2, initial=np.inf), ub_ec.min(axis=2, initial=np.inf)), touching
    )
    gap = np.where(valid, np.inf, np.nan)
    stats = {}
    # ellipse pairs once each (i < j), for both ends
    upper = np.triu(np.ones((K, K), bool), 1)[None]
    si, i, j = np.nonzero(pair_ee & upper & ((lb_ee <= bound[:, :, None]) | (lb_ee <= bound[:, None, :])))
    g = signed_gap(_Pairs(ell[si, i], ell[si, j], True))
    np.minimum.at(gap, (si, i), g)
    np.minimum.at(gap, (si, j), g)
    stats["touching_ellipse_pairs"] = int((g < touching).sum())
    si, i, j = np.nonzero(pair_ec & (lb_ec <= bound[:, :, None]))
    g = signed_gap(_Pairs(ell[si, i], clutter[si, j], False))
    np.minimum.at(gap, (si, i), g)
    stats["touching_clutter_pairs"] = int((g < touching).sum())
    stats["touching_ellipses"] = int((gap[valid] < touching).sum())
    return gap, stats


def label(
    layout: Layout, geometry: LidarGeometry, rng=None, noise_sd: float = 0.0, touching: float = 0.05
) -> Scenes:
    """Cast every beam of each scene of ``layout`` and label its ellipses."""
    ell, walls, boxes = layout.ellipses, layout.walls, layout.boxes
    N, K = ell.shape[:2]
    n_ell = np.isfinite(ell[..., 0]).sum(axis=1)
    segments = np.concatenate([wall_endpoints(walls), box_edges(boxes).reshape(N, -1, 4)], axis=1)
    nearest, owner, alone, won = _cast(geometry, ell, n_ell, segments)
    ranges = nearest.copy()
    hit = np.isfinite(ranges)
    if noise_sd > 0:
        ranges[hit] += rng.normal(0.0, noise_sd, int(hit.sum()))
    with np.errstate(invalid="ignore"):
        inside = (ranges >= geometry.range_min) & (ranges <= geometry.range_max)
    ranges[~inside] = np.nan
    owner[~inside] = -1
    valid = np.arange(K)[None, :] < n_ell[:, None]
    flat = (np.arange(N)[:, None] * K + owner)[owner >= 0]
    visible = np.bincount(flat, minlength=N * K).reshape(N, K)
    with np.errstate(invalid="ignore", divide="ignore"):
        hidden = np.where(valid, np.where(alone > 0, 1.0 - won / np.maximum(alone, 1), 1.0), np.nan)
    clutter = np.concatenate([walls, boxes], axis=1)
    gap, stats = _gaps(ell, n_ell, clutter, touching)
    stats["objects"] = np.bincount(n_ell, minlength=K + 1).tolist()
    stats["rejected"] = layout.rejected
    return Scenes(
        ranges=ranges,
        owner=owner,
        objects=canonical(ell).astype(np.float32),
        visible=visible.astype(np.int16),
        hidden=hidden.astype(np.float32),
        gap=gap.astype(np.float32),
        n_objects=n_ell.astype(np.int8),
        walls=wall_endpoints(walls).astype(np.float32),
        boxes=boxes.astype(np.float32),
        stats=stats,
    )


def label_scenes(
    geometry: LidarGeometry,
    ellipses,
    walls=None,
    boxes=None,
    *,
    rng=None,
    noise_sd=0.0,
    touching: float = 0.05,
) -> Scenes:
    """Label scenes given as arrays: ellipses ``(N, K, 5)``, walls ``(N, W, [x0, y0, x1, y1])``,
    boxes ``(N, B, [x, y, angle, a, b])`` (NaN rows unused): for hand-made scenes."""
    ell = np.asarray(ellipses, np.float64)
    N = len(ell)
    walls = np.zeros((N, 0, 5)) if walls is None else wall_bodies(walls)
    boxes = np.zeros((N, 0, 5)) if boxes is None else np.asarray(boxes, np.float64)
    return label(Layout(canonical(ell), walls, boxes), geometry, rng, noise_sd, touching)


def synthesize_scenes(
    rng, n: int, geometry: LidarGeometry, dist: EllipseDistribution, cfg: SceneConfig, noise_sd: float
) -> Scenes:
    """``n`` labelled scenes drawn from ``rng`` (deterministic for a seed), ``BATCH`` at a time."""
    parts = []
    for start in range(0, n, BATCH):
        layout = place(rng, min(BATCH, n - start), geometry, dist, cfg)
        parts.append(label(layout, geometry, rng, noise_sd, cfg.touching))
    return _concat(parts, cfg)


def _concat(parts, cfg: SceneConfig) -> Scenes:
    arrays = {
        f.name: np.concatenate([getattr(p, f.name) for p in parts])
        for f in fields(Scenes)
        if f.name != "stats"
    }
    stats = {"objects": np.sum([p.stats["objects"] for p in parts], axis=0).tolist()}
    for key in ("touching_ellipse_pairs", "touching_clutter_pairs", "touching_ellipses"):
        stats[key] = sum(p.stats[key] for p in parts)
    stats["rejected"] = {
        kind: {k: sum(p.stats["rejected"][kind][k] for p in parts) for k in counts}
        for kind, counts in parts[0].stats["rejected"].items()
    }
    return Scenes(**arrays, stats=stats)


# --- storage -------------------------------------------------------------------------------------

# name -> dtype on disk, in file order
STORED = {
    "ranges": "uint16",
    "owner": "int8",
    "objects": "float32",
    "visible": "int16",
    "hidden": "float32",
    "gap": "float32",
    "n_objects": "int8",
    "walls": "float32",
    "boxes": "float32",
}
_LEVEL = 6  # zlib level


def _pack(a: np.ndarray, delta: bool) -> bytes:
    """Bytes split into planes (byte k of every element together), deflated; ``delta``: each
    row's differences along its last axis first (neighbouring beams see the same surface)."""
    a = np.ascontiguousarray(a)
    if delta:
        a = np.diff(a, axis=-1, prepend=np.zeros(a.shape[:-1] + (1,), a.dtype))
    planes = a.reshape(-1).view(np.uint8).reshape(-1, a.dtype.itemsize).T
    return zlib.compress(np.ascontiguousarray(planes).tobytes(), _LEVEL)


def _unpack(blob: bytes, dtype, shape, delta: bool) -> np.ndarray:
    dtype = np.dtype(dtype)
    planes = np.frombuffer(zlib.decompress(blob), np.uint8).reshape(dtype.itemsize, -1)
    a = np.ascontiguousarray(planes.T).view(dtype).reshape(shape)
    return np.cumsum(a, axis=-1, dtype=dtype) if delta else a


def write_scene_shard(path: Path, meta: dict, scenes: Scenes, codec: RangeCodec) -> None:
    """Write one shard atomically: ``meta`` (JSON) and every stored array."""
    arrays = {
        k: (codec.encode(scenes.ranges) if k == "ranges" else getattr(scenes, k)).astype(v)
        for k, v in STORED.items()
    }
    meta = dict(meta, arrays={k: list(a.shape) for k, a in arrays.items()})
    blobs = [json.dumps(meta, sort_keys=True).encode()] + [_pack(a, k == "ranges") for k, a in arrays.items()]

    def write(f):
        for b in blobs:
            np.lib.format.write_array(f, np.frombuffer(b, np.uint8), allow_pickle=False)

    atomic_write_bytes(path, write)


def read_scene_shard(path: Path, arrays: bool = True):
    """``(meta, {name: array})`` of one shard (ranges as uint16 codes); ``arrays=False``: meta only."""
    with open(path, "rb") as f:
        meta = json.loads(np.lib.format.read_array(f, allow_pickle=False).tobytes())
        if not arrays:
            return meta, {}
        out = {}
        for name, dtype in STORED.items():
            blob = np.lib.format.read_array(f, allow_pickle=False).tobytes()
            out[name] = _unpack(blob, dtype, tuple(meta["arrays"][name]), name == "ranges")
    return meta, out


# --- reading ------------------------------------------------------------------------------------


@dataclass
class SceneSet:
    """One split of the scenes dataset in memory.

    ``ranges (N, n_beams)`` float32, NaN a miss; ``owner (N, n_beams)`` int8, the ellipse slot
    whose surface the beam returned from (-1: a wall, a box or a miss); ``objects (N, K, 5)``
    float32 canonical ``[tx, ty, psi, rx, ry]`` in placement order, NaN rows unused;
    ``visible (N, K)`` int16 returns per ellipse; ``hidden (N, K)`` float32, the share of the
    beams that would return from the ellipse alone (noise-free) that something nearer takes;
    ``gap (N, K)`` float32, least distance to anything else (m, inf if alone); ``n_objects (N,)``
    int8. Also ``walls (N, W, [x0, y0, x1, y1])`` and ``boxes (N, B, [x, y, angle, a, b])``
    (half-sides), NaN rows unused, and the dataset ``card``.
    """

    geometry: LidarGeometry
    ranges: np.ndarray
    owner: np.ndarray
    objects: np.ndarray
    visible: np.ndarray
    hidden: np.ndarray
    gap: np.ndarray
    n_objects: np.ndarray
    walls: np.ndarray
    boxes: np.ndarray
    card: dict

    def __len__(self) -> int:
        return len(self.ranges)


def read_scene_card(root) -> dict:
    path = Path(root) / CARD
    if not path.exists():
        raise FileNotFoundError(
            f"no scenes dataset at {root}: {CARD} is missing (the dataset is complete only once its card "
            f"is written). Make it with `dvc repro scenes` or `python -m ellipsemap.stages.scenes`."
        )
    return json.loads(path.read_text())


def read_scenes(root, split: str, limit: int | None = None, verify: bool = False) -> SceneSet:
    """Split ``split`` of the scenes dataset under ``root`` (its first ``limit`` scenes)."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}: choose one of {', '.join(SPLITS)}")
    card = read_scene_card(root)
    geometry = LidarGeometry(**card["sensor"]["geometry"])
    parts, n = [], 0
    for entry in card["splits"][split]["shards"]:
        if limit is not None and n >= limit:
            break
        path = Path(root) / entry["file"]
        if verify and sha256_file(path) != entry["sha256"]:
            raise ValueError(f"{path} does not match its checksum in {CARD}: rebuild with `dvc repro scenes`")
        parts.append(read_scene_shard(path)[1])
        n += entry["n"]
    K, W, B = card["scenes"]["n_max"], card["scenes"]["max_walls"], card["scenes"]["max_boxes"]
    empty = {
        "ranges": (0, geometry.n_beams),
        "owner": (0, geometry.n_beams),
        "objects": (0, K, 5),
        "visible": (0, K),
        "hidden": (0, K),
        "gap": (0, K),
        "n_objects": (0,),
        "walls": (0, W, 4),
        "boxes": (0, B, 5),
    }
    arrays = {
        k: (np.concatenate([p[k] for p in parts]) if parts else np.zeros(empty[k], STORED[k]))[:limit]
        for k in STORED
    }
    lut = RangeCodec(geometry.range_min, geometry.range_max).table(miss=np.nan)
    arrays["ranges"] = lut[arrays["ranges"]]
    return SceneSet(geometry=geometry, card=card, **arrays)
