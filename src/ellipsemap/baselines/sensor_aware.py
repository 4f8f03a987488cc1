"""A geometric ellipse fit that knows the sensor (the strongest classical baseline here).

For a candidate ellipse ``x = [tx, ty, psi, rx, ry]`` the cost is (all terms in units of the
range noise ``sigma``)::

    sum_hits  ((r_i - rho(a_i; x)) / sigma)^2 + (gap(a_i; x) / sigma)^2     measured vs ray-cast
  + sum_free  (free_weight * chord(a_j; x) / sigma)^2                       free beams must miss
  + sum_{rx, ry} ((r - radius_prior_mean) / radius_prior_sd)^2              weak size prior

subject to ``radius_min <= rx, ry <= radius_max`` (the dataset's prior: radii in [0.05, 0.5]).

- ``rho(a; x)`` is the range at which beam ``a`` first meets the candidate: its near side, as
  the sensor sees it (the equations of ``sensor.ray_ellipse_range``; the tests check they
  agree). Where the beam misses the candidate, ``rho`` is the range of the ray's closest
  approach to it and ``gap`` the distance from there to the ellipse; both are continuous at
  tangency, so a candidate that is too small is pulled onto the beams it misses.
- Free beams are the ``free_beams`` beams on each side of the segment that saw nothing (NaN
  in the segment). Their ray must miss the candidate; ``chord`` is half the length of the ray
  inside the candidate (0 when it misses). Assumption: a NaN beam beside the segment is free
  space, not an occluder that segmentation removed (true for the paper's one-ellipse scans).
  NaN beams inside the segment (dropouts) are ignored.
- Search: a grid of shapes (the x axis at ``grid_angles`` steps over 180 deg to the segment's
  bearing, which includes each shape's psi + pi/2 swap, times the ``grid_aspects`` ratios
  ry / rx), each sized so that its silhouette spans the segment's beams and placed behind the
  segment on its bearing, its depth corrected by the mean range residual. The best grid shape
  of each of ``n_starts`` orientation sectors, and the direct fit of the points
  (``direct_start``), start a Levenberg-Marquardt (forward-difference Jacobian, radius bounds
  as an active set, at most ``max_iterations``). All starts, and in ``fit_batch`` all scans of
  a chunk, are solved at once (vectorised); the start with the lowest cost wins.
- Valley restarts: with range noise, the best start often stops too small and too near. Size
  and depth along the bearing trade off along a shallow valley of the cost (the back of the
  object is never seen), in which the starts end short of the minimum, too small and too near,
  where an LM started at the truth finds a lower cost. So the winner is grown by each of
  ``refine_scales`` (radii times the scale, centre pushed back along the bearing by the growth
  of the mean radius, the near side staying put) and solved again; the lowest cost wins.

Its loss on the paper's distribution is in ``reports/detectors.md`` (``benchmarks/bench_baselines.py``
times it). What remains is mostly orientation: near-circles whose psi the scan cannot tell, and
the psi = +-pi/2 wrap of eq. (1); adding the true ellipse as a start barely lowers it, so the
search is close to the global minimum of this cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sensor import LidarGeometry
from . import NoFit
from ._common import Detector, Hits
from .direct import fit_ellipse_direct


def _ray(dx, dy, params):
    """The ray in the ellipse's unit-circle frame, ``o + t e``: ``A t^2 + 2 B t + C = 0``.

    ``params (..., 5)`` broadcast against the beams' unit directions ``dx, dy (..., M)``;
    returns ``A, B, C, D, e, o`` and the radii.
    """
    tx, ty, psi, rx, ry = (params[..., k : k + 1] for k in range(5))
    c, s = np.cos(psi), np.sin(psi)
    ex, ey = (c * dx + s * dy) / rx, (c * dy - s * dx) / ry
    ox, oy = -(c * tx + s * ty) / rx, (s * tx - c * ty) / ry
    a = ex * ex + ey * ey
    b = ox * ex + oy * ey
    cc = ox * ox + oy * oy - 1.0
    return a, b, cc, b * b - a * cc, ex, ey, ox, oy, rx, ry


@dataclass(kw_only=True)
class SensorAwareDetector(Detector):
    """Range-space fit with free-beam and size priors, grid + multi-start LM
    (``conf/detector/sensor_aware.yaml``)."""

    name = "sensor_aware"
    sigma: float = 0.01  # m, range noise sd (the dataset's)
    radius_min: float = 0.05  # the dataset's size prior, as hard bounds
    radius_max: float = 0.5
    radius_prior_mean: float = 0.2  # weak Gaussian prior on each radius (sd 0 disables it)
    radius_prior_sd: float = 0.2
    free_beams: int = 2  # free beams checked on each side of the segment
    free_weight: float = 1.0
    grid_angles: int = 12  # orientations of the grid over 180 deg
    grid_aspects: tuple = (0.1, 0.2, 0.35, 0.5, 0.7, 0.9)  # ry / rx of the grid
    n_starts: int = 4  # orientation sectors, one LM start each
    direct_start: bool = True  # the direct fit of the points as one more start
    refine_scales: tuple = (1.05, 1.1, 1.2, 1.35, 1.5)  # valley restarts from the winner, grown by these
    max_iterations: int = 15
    lm_lambda0: float = 1e-3
    fd_step: float = 1e-7  # relative step of the finite-difference Jacobian
    xtol: float = 1e-4  # a start stops when every step is below this (m, rad)
    ftol: float = 1e-4  # ... or an accepted step lowers its cost by less than this, relative
    batch_beams: int = 1024  # fit_batch solves scans together up to this many (padded) hits

    _eye5 = np.eye(5)

    def __post_init__(self):
        self.grid_aspects = tuple(float(k) for k in self.grid_aspects)
        self.refine_scales = tuple(float(k) for k in self.refine_scales)
        if self.grid_angles % self.n_starts:
            raise ValueError(f"grid_angles={self.grid_angles} must be a multiple of n_starts={self.n_starts}")

    # --- the model ---------------------------------------------------------------------------
    def residuals(self, params, data):
        """Weighted residuals ``(..., R)`` of candidates ``params (..., 5)``.

        ``data`` (from ``pack``): the beams' directions ``cos, sin``, ranges, hit mask and free
        mask ``(..., M + F)`` (hit beams then free beams), broadcast against ``params[..., :1]``.
        Residuals: one per beam (range for a hit beam, penetration for a free beam), one gap per
        beam (0 on free beams) and the 2 prior terms; masked-out entries give 0.
        """
        bx, by, br, hm, fm = data
        nb = bx.shape[-1]
        prior = self.radius_prior_sd > 0
        lead = np.broadcast_shapes(params.shape[:-1], bx.shape[:-1])
        out = np.empty(lead + (2 * nb + 2 * prior,))
        with np.errstate(all="ignore"):
            a, b, c, d, ex, ey, ox, oy, rx, ry = _ray(bx, by, params)
            sq = np.sqrt(np.maximum(d, 0.0))
            hit = (d > 0) & (b < 0) & (c > 0)
            t_star = -b / a  # closest approach of the ray
            r_pred = np.where(hit, c / (sq - b), t_star)  # near root, cancellation-free
            nx, ny = ox + t_star * ex, oy + t_star * ey
            nn = np.hypot(nx, ny)
            # gap: from the closest approach to the ellipse, in metres (0 where the beam hits)
            gap = np.where(hit, 0.0, np.hypot(nx * rx, ny * ry) * np.maximum(1.0 - 1.0 / nn, 0.0))
            chord = np.where(hit, sq / a, 0.0)  # half the chord inside, metres
            out[..., :nb] = hm * (br - r_pred) + fm * chord
            out[..., nb : 2 * nb] = hm * gap
            if prior:
                out[..., 2 * nb :] = (params[..., 3:5] - self.radius_prior_mean) / self.radius_prior_sd
        return np.where(np.isfinite(out), out, 1e6)

    def _residuals_jacobian(self, x, data):
        """Residuals ``(B, R)`` of ``x (B, 5)`` and their forward-difference Jacobian, laid out
        ``(5, B, R)``, from one vectorised evaluation of the 6 parameter sets."""
        h = self.fd_step * np.maximum(np.abs(x), 1.0)
        xs = np.empty((6,) + x.shape)
        xs[:] = x
        xs[1:] += self._eye5[:, None, :] * h
        rs = self.residuals(xs, data)
        return rs[0], (rs[1:] - rs[0]) / h.T[:, :, None]

    # --- data and starts ---------------------------------------------------------------------
    def pack(self, hits_list, geometry: LidarGeometry):
        """Padded data arrays ``(N, 1, M + F)`` and the segments' summaries ``(N,)`` each:
        bearing of the segment's middle, its half angle (half a beam beyond each end), its
        nearest range. The masks carry the weights ``1 / sigma`` and ``free_weight / sigma``."""
        n = len(hits_list)
        nf = 2 * self.free_beams
        nb = max(len(h.index) for h in hits_list) + nf
        ang, rng = np.zeros((n, nb)), np.zeros((n, nb))
        hm, fm = np.zeros((n, nb)), np.zeros((n, nb))
        phi, alpha, near = np.zeros(n), np.zeros(n), np.zeros(n)
        for i, h in enumerate(hits_list):
            k = len(h.index)
            lo, hi = h.index[0], h.index[-1]
            free = np.concatenate(
                [np.arange(lo - self.free_beams, lo), np.arange(hi + 1, hi + 1 + self.free_beams)]
            )
            free = free[(free >= 0) & (free < geometry.n_beams)]
            ang[i], rng[i] = h.angles[0], h.ranges[0]  # padding: a copy, weight 0
            ang[i, :k], rng[i, :k], hm[i, :k] = h.angles, h.ranges, 1.0 / self.sigma
            ang[i, k : k + len(free)] = geometry.angles[free]
            fm[i, k : k + len(free)] = self.free_weight / self.sigma
            phi[i] = 0.5 * (h.angles[0] + h.angles[-1])
            alpha[i] = 0.5 * (h.angles[-1] - h.angles[0] + geometry.angle_increment)
            near[i] = h.ranges.min()
        data = tuple(x[:, None, :] for x in (np.cos(ang), np.sin(ang), rng, hm, fm))
        return data, phi, alpha, near

    def grid(self, phi, alpha, near):
        """Grid shapes ``(N, grid_angles, n_aspects, 5)`` spanning each segment's beams."""
        rel = np.pi * np.arange(self.grid_angles) / self.grid_angles
        k = np.asarray(self.grid_aspects)
        rel_, k_ = rel[:, None], k[None, :]
        s_perp = np.sqrt(np.sin(rel_) ** 2 + (k_ * np.cos(rel_)) ** 2)  # support across the bearing
        s_par = np.sqrt(np.cos(rel_) ** 2 + (k_ * np.sin(rel_)) ** 2)  # support along it
        sa = np.sin(np.clip(alpha, 0.0, np.pi / 2))[:, None, None]
        # tangent from the sensor: support across = sin(alpha) * (near + support along)
        den = s_perp - s_par * sa
        with np.errstate(divide="ignore", invalid="ignore"):
            rx = np.where(den > 1e-6, near[:, None, None] * sa / den, self.radius_max)
        rx = np.clip(rx, self.radius_min, self.radius_max)
        ry = np.clip(k_ * rx, self.radius_min, self.radius_max)
        dist = near[:, None, None] + s_par * rx
        ph = phi[:, None, None]
        shape = rx.shape
        return np.stack(
            [dist * np.cos(ph), dist * np.sin(ph), np.broadcast_to(ph + rel_, shape), rx, ry], axis=-1
        )

    def starts(self, data, phi, alpha, near):
        """The best grid shape per orientation sector: ``(N, n_starts, 5)``."""
        g = self.grid(phi, alpha, near)
        n, na, nk, _ = g.shape
        g = g.reshape(n, na * nk, 5)
        hm = data[3]
        nb = hm.shape[-1]
        u = np.stack([np.cos(phi), np.sin(phi)], axis=-1)[:, None, :]
        for _ in range(2):  # slide along the bearing by the mean range residual of the hits
            r = self.residuals(g, data)[..., :nb]
            shift = np.sum(np.where(hm > 0, r, 0.0), axis=-1) / np.sum(hm, axis=-1)
            g[..., :2] += shift[..., None] * u
        cost = np.sum(self.residuals(g, data) ** 2, axis=-1).reshape(n, self.n_starts, -1)
        best = np.argmin(cost, axis=-1)
        g = g.reshape(n, self.n_starts, -1, 5)
        return np.take_along_axis(g, best[..., None, None], axis=2)[:, :, 0]

    @staticmethod
    def _direct_starts(hits_list, x0):
        """The direct fit of each segment's points as one more start (the first start where it fails)."""
        out = x0[:, :1].copy()
        for i, h in enumerate(hits_list):
            try:
                e = fit_ellipse_direct(h.points)
            except NoFit:
                continue
            if np.all(np.isfinite(e)):
                out[i, 0] = e
        return out

    # --- the solver --------------------------------------------------------------------------
    def solve(self, x0, data):
        """Levenberg-Marquardt from every ``x0 (..., 5)`` at once; ``(x, cost)`` of the same shape.

        The rows are solved together; a row drops out of the arithmetic once it has converged
        (step below ``xtol``, relative cost decrease below ``ftol``, or the damping has blown up).
        """
        lo, hi = self.radius_min, self.radius_max
        x0 = np.asarray(x0, dtype=np.float64)
        lead = np.broadcast_shapes(x0.shape[:-1], data[0].shape[:-1])
        x = np.broadcast_to(x0, lead + (5,)).reshape(-1, 5).copy()
        rows = tuple(np.broadcast_to(d, lead + d.shape[-1:]).reshape(len(x), -1) for d in data)
        x[:, 3:] = np.clip(x[:, 3:], lo, hi)
        r, jm = self._residuals_jacobian(x, rows)
        cost = np.sum(r * r, axis=-1)
        lam = np.full(len(x), self.lm_lambda0)
        act = np.arange(len(x))  # rows still iterating
        eye = np.eye(5)
        for _ in range(self.max_iterations):
            xa, la = x[act], lam[act]
            g = np.einsum("pkr,kr->kp", jm, r)
            h = np.einsum("pkr,qkr->kpq", jm, jm)
            # radius bounds as an active set: a radius at a bound that wants to leave is frozen
            frozen = np.zeros(xa.shape, dtype=bool)
            frozen[:, 3:] = ((xa[:, 3:] <= lo) & (g[:, 3:] > 0)) | ((xa[:, 3:] >= hi) & (g[:, 3:] < 0))
            dg = np.einsum("kpp->kp", h)
            damp = la[:, None] * (dg + 1e-6 * dg.mean(axis=-1, keepdims=True) + 1e-12)
            a = h + damp[:, :, None] * eye
            a = np.where(frozen[:, :, None] | frozen[:, None, :], 0.0, a) + frozen[:, :, None] * eye
            step = -np.linalg.solve(a, np.where(frozen, 0.0, g)[..., None])[..., 0]
            step = np.where(np.isfinite(step), step, 0.0)
            xn = xa + step
            xn[:, 3:] = np.clip(xn[:, 3:], lo, hi)
            rn, jn = self._residuals_jacobian(xn, tuple(d[act] for d in rows))
            cn = np.sum(rn * rn, axis=-1)
            ca = cost[act]
            better = np.isfinite(cn) & (cn < ca)
            done = (better & (ca - cn <= self.ftol * ca)) | (np.max(np.abs(step), axis=-1) < self.xtol)
            x[act] = np.where(better[:, None], xn, xa)
            cost[act] = np.where(better, cn, ca)
            lam[act] = la = np.where(better, np.maximum(la / 3.0, 1e-9), la * 4.0)
            done |= la > 1e10
            keep = ~done
            r = np.where(better[:, None], rn, r)[keep]
            jm = np.where(better[:, None], jn, jm)[:, keep]
            act = act[keep]
            if not len(act):
                break
        return x.reshape(lead + (5,)), cost.reshape(lead)

    def _solve_hits(self, hits_list, geometry) -> np.ndarray:
        data, phi, alpha, near = self.pack(hits_list, geometry)
        x0 = self.starts(data, phi, alpha, near)
        if self.direct_start:
            x0 = np.concatenate([x0, self._direct_starts(hits_list, x0)], axis=1)
        x, cost = self._best(*self.solve(x0, data))
        if self.refine_scales:
            x2, cost2 = self._best(*self.solve(self._valley_starts(x, phi), data))
            x = np.where((cost2 < cost)[:, None], x2, x)
        return x

    @staticmethod
    def _best(x, cost):
        """The lowest-cost start of each scan: ``x (N, 5)``, ``cost (N,)``."""
        best = np.argmin(np.where(np.isfinite(cost), cost, np.inf), axis=-1)
        return (
            np.take_along_axis(x, best[:, None, None], axis=1)[:, 0],
            np.take_along_axis(cost, best[:, None], axis=1)[:, 0],
        )

    def _valley_starts(self, x, phi):
        """``(N, len(refine_scales), 5)``: ``x`` grown along the size / depth valley (docstring)."""
        u = np.stack([np.cos(phi), np.sin(phi)], axis=-1)
        out = np.repeat(x[:, None, :], len(self.refine_scales), axis=1)
        for k, scale in enumerate(self.refine_scales):
            out[:, k, 3:] *= scale
            out[:, k, :2] += ((scale - 1.0) * 0.5 * (x[:, 3] + x[:, 4]))[:, None] * u
        return out

    def _fit(self, hits: Hits, geometry) -> np.ndarray:
        return self._solve_hits([hits], geometry)[0]

    def _fit_many(self, hits_list, geometry) -> list:
        """Scans of similar length solved together, at most ``batch_beams`` padded hits a chunk."""
        order = sorted(range(len(hits_list)), key=lambda i: len(hits_list[i].index))
        out: list = [None] * len(hits_list)
        chunk: list[int] = []
        for pos, i in enumerate(order):
            chunk.append(i)
            nxt = order[pos + 1] if pos + 1 < len(order) else None
            if nxt is None or (len(chunk) + 1) * len(hits_list[nxt].index) > self.batch_beams:
                for j, p in zip(chunk, self._solve_hits([hits_list[j] for j in chunk], geometry)):
                    out[j] = p
                chunk = []
        return out
