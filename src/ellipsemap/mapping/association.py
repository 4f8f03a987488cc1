"""Data association: Mahalanobis gating and a global nearest-neighbour assignment.

For every predicted element i and detection j: ``y = z_j - h(x_i)`` (psi wrapped),
``S = H P_i H^T + R_j`` and ``d^2 = y^T S^-1 y``; a pair is feasible when ``d^2`` is inside
the chi-square gate of 5 degrees of freedom. The detector cannot tell psi from psi + pi
(Sect. V), so each pair is also scored with the detection turned by pi, and the smaller
``d^2`` is kept together with the detection as turned. With ``axis_swap`` the same ellipse
written with its other axis first, ``[t, psi + pi/2, ry, rx]`` (and turned by pi), is scored too:
an element keeps the axes it was created with, a detector reports ``rx >= ry``.

The assignment is global (``scipy.optimize.linear_sum_assignment``): the most feasible pairs,
and among those the least total cost. The cost is ``d^2 + ln det S`` (``"likelihood"``, the
negative log-likelihood of the pair up to a constant) or ``d^2`` alone (``"mahalanobis"``).
With ``d^2`` alone, an element of large covariance (just initiated) wins a detection from an
established one near it, and the two go on sharing it; ``ln det S`` makes the sharper
prediction win. The cost only matters where elements compete: a pair that is each other's only
candidate is taken as it is.

Pairs are kept sparse (index lists ``ii, jj``): a sweep along x finds the pairs that can be
inside the gate at all, so no (n, K) matrix is formed on the way (:func:`distance_matrix`
forms one for inspection and tests).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

from ellipsemap.geometry import wrap_angle
from ellipsemap.mapping.config import ASSIGNMENT_COSTS as COSTS
from ellipsemap.mapping.element import NZ, Z_PSI, residual_z

_BIG = 1e12
_SWAP = np.array([0, 1, 2, 4, 3])


@lru_cache(maxsize=32)
def gate_threshold(probability: float, dof: int = NZ) -> float:
    """``d^2`` below which a true detection falls with ``probability`` (chi-square, ``dof``)."""
    return float(chi2.ppf(probability, dof))


def hypotheses(z, R, axis_swap=False):
    """The equivalent writings of each detection: ``zs`` (h, K, 5), ``Rs`` (h, K, 5, 5).

    h = 0: as given; 1: turned by pi; with ``axis_swap`` 2, 3: other axis first, and turned by pi.
    """
    z, R = np.asarray(z, dtype=np.float64), np.asarray(R, dtype=np.float64)
    turns = np.array([0.0, np.pi, np.pi / 2, -np.pi / 2] if axis_swap else [0.0, np.pi])
    zs = np.repeat(z[None], len(turns), axis=0)
    zs[..., Z_PSI] = wrap_angle(z[None, :, Z_PSI] + turns[:, None])
    Rs = np.repeat(R[None], len(turns), axis=0)
    if axis_swap:
        zs[2:] = zs[2:][..., _SWAP]
        Rs[2:] = Rs[2:][..., _SWAP[:, None], _SWAP]
    return zs, Rs


def candidate_pairs(zhat, HPHt, z, R, gate):
    """Index pairs ``(ii, jj)`` that may lie inside ``gate``; every pair inside it is among them.

    The bound, the same for every hypothesis (they share the position part):
    ``d^2 >= y_t^T S_tt^-1 y_t >= |y_t|^2 / lambda_max(S_tt) >= |y_t|^2 / (tr A_tt + tr R_tt)``
    with ``A = H P H^T``. A sweep on x (detections sorted, a window per element) finds the
    pairs with ``|y_x|`` small enough, the bound on ``|y_t|`` then keeps those that pass.
    """
    n, K = len(zhat), len(z)
    if not np.isfinite(gate):
        ii, jj = np.divmod(np.arange(n * K), K)
        return ii, jj
    tr_a = HPHt[:, 0, 0] + HPHt[:, 1, 1]
    tr_r = R[:, 0, 0] + R[:, 1, 1]
    order = np.argsort(z[:, 0], kind="stable")
    xs = z[order, 0]
    reach = np.sqrt(gate * (tr_a + tr_r.max()))
    lo = np.searchsorted(xs, zhat[:, 0] - reach, "left")
    counts = np.searchsorted(xs, zhat[:, 0] + reach, "right") - lo
    ii = np.repeat(np.arange(n), counts)
    jj = order[np.arange(ii.size) + np.repeat(lo - np.cumsum(counts) + counts, counts)]
    y = z[jj, :2] - zhat[ii, :2]
    keep = np.einsum("mi,mi->m", y, y) <= gate * (tr_a[ii] + tr_r[jj])
    return ii[keep], jj[keep]


def gated_pairs(zhat, HPHt, zs, Rs, gate):
    """The pairs inside ``gate``: ``ii, jj, d2, hyp`` (the hypothesis with the smallest d^2)."""
    ii, jj = candidate_pairs(zhat, HPHt, zs[0], Rs[0], gate)
    if ii.size == 0:
        return ii, jj, np.zeros(0), np.zeros(0, dtype=np.intp)
    y = residual_z(zs[:, jj], zhat[ii])  # (h, m, 5)
    # turning by pi leaves R alone: one S per pair of hypotheses (h = 2 g + turned), 2 right sides
    S = HPHt[ii] + Rs[::2, jj]  # (g, m, 5, 5)
    Y = y.reshape(-1, 2, *y.shape[1:]).transpose(0, 2, 3, 1)  # (g, m, 5, 2)
    d2_h = np.einsum("gmit,gmit->gtm", Y, np.linalg.solve(S, Y)).reshape(y.shape[:2])
    hyp = np.argmin(d2_h, axis=0)
    d2 = d2_h[hyp, np.arange(ii.size)]
    inside = d2 <= gate
    return ii[inside], jj[inside], d2[inside], hyp[inside]


def distance_matrix(zhat, HPHt, z, R, gate=np.inf, axis_swap=False):
    """``d^2`` (n, K) of every element / detection pair (inf outside ``gate``), and the hypothesis.

    ``zhat`` (n, 5) predicted detections, ``HPHt`` (n, 5, 5) their covariances ``H P H^T``,
    ``z`` (K, 5), ``R`` (K, 5, 5); the smallest ``d^2`` over :func:`hypotheses`.
    """
    zhat, HPHt = np.asarray(zhat, dtype=np.float64), np.asarray(HPHt, dtype=np.float64)
    zs, Rs = hypotheses(z, R, axis_swap)
    d2 = np.full((len(zhat), zs.shape[1]), np.inf)
    hyp = np.zeros(d2.shape, dtype=np.intp)
    if d2.size:
        ii, jj, d, h = gated_pairs(zhat, HPHt, zs, Rs, gate)
        d2[ii, jj], hyp[ii, jj] = d, h
    return d2, hyp


def lone_pairs(ii, jj, n, K):
    """Mask of the pairs that are each other's only candidate (nothing to decide there)."""
    return (np.bincount(ii, minlength=n)[ii] == 1) & (np.bincount(jj, minlength=K)[jj] == 1)


def resolve(ii, jj, cost):
    """Indices of the pairs chosen by ``linear_sum_assignment`` among candidate pairs ``(ii, jj)``.

    Pairs not listed cost ``_BIG``: the most pairs are chosen first, then the least total cost.
    """
    if ii.size == 0:
        return np.zeros(0, dtype=np.intp)
    rows, r = np.unique(ii, return_inverse=True)
    cols, c = np.unique(jj, return_inverse=True)
    sub = np.full((rows.size, cols.size), _BIG)
    pair = np.full(sub.shape, -1, dtype=np.intp)
    sub[r, c] = cost
    pair[r, c] = np.arange(ii.size)
    r1, c1 = linear_sum_assignment(sub)
    chosen = pair[r1, c1]
    return chosen[chosen >= 0]


def assign(d2):
    """Global assignment on a dense gated cost matrix (inf = infeasible): ``rows, cols``."""
    d2 = np.asarray(d2, dtype=np.float64)
    ii, jj = np.nonzero(np.isfinite(d2))
    lone = lone_pairs(ii, jj, *d2.shape)
    busy = np.nonzero(~lone)[0]
    chosen = resolve(ii[busy], jj[busy], d2[ii[busy], jj[busy]])
    sel = np.concatenate([np.nonzero(lone)[0], busy[chosen]])
    sel = sel[np.argsort(ii[sel], kind="stable")]
    return ii[sel], jj[sel]


@dataclass
class Association:
    """What :func:`associate` found. Indices are into the element and detection arrays."""

    elements: np.ndarray  # (m,) matched element indices, increasing
    detections: np.ndarray  # (m,) their detection indices
    z: np.ndarray  # (m, 5) the detections as matched (turned by pi, swapped)
    R: np.ndarray  # (m, 5, 5) their noise, permuted alike
    d2: np.ndarray  # (m,) Mahalanobis distances
    hypothesis: np.ndarray  # (m,) 0 as given, 1 turned by pi, 2-3 axes swapped
    unmatched_detections: np.ndarray  # (k,)
    unmatched_elements: np.ndarray  # (e,)
    out_of_reach: int = 0  # partial-view pairs inside the gate dropped as out of reach
    beyond_reach: int = 0  # pairs inside the gate farther than the object could have gone unseen

    @property
    def flipped(self) -> np.ndarray:
        """Whether each matched detection was used turned by pi (relative to its axis order)."""
        return self.hypothesis % 2 == 1

    @property
    def matches(self) -> list[tuple[int, int]]:
        return list(zip(self.elements.tolist(), self.detections.tolist()))


def associate(zhat, HPHt, z, R, gate_probability, axis_swap, cost, partial=None, reach=None, within=None):
    """Gate, score (with the pi flip) and assign; returns an :class:`Association`.

    ``zhat`` (n, 5) and ``HPHt`` (n, 5, 5) of the predicted elements, ``z`` (K, 5) and ``R``
    (K, 5, 5) of the detections; see the module docstring. ``gate_probability``, ``axis_swap``,
    ``cost``: :class:`~ellipsemap.mapping.MappingConfig`'s (``cost`` its ``assignment_cost``).
    ``partial`` (K,) bool and ``reach``
    (n,) m: a partial detection (a view cut off by a nearer object) is feasible for element i
    only when its centre lies within ``reach[i]`` of the prediction, before the assignment (a
    coasting element's wide gate must not take another object's cut-off view); the pairs so
    dropped are counted in ``Association.out_of_reach``. ``within`` ``(centres (n, 2), radii
    (n,))``, in the detections' frame: any detection is feasible for element i only when its
    centre lies within ``radii[i]`` of ``centres[i]`` (its prediction, and how far its object
    could have strayed since it was last seen), else counted in ``Association.beyond_reach``:
    the gate, grown while the element went unseen, must not hand its id to an object it could
    not be.
    """
    if cost not in COSTS:
        raise ValueError(f"cost must be one of {COSTS}, got {cost!r}")
    zhat = np.asarray(zhat, dtype=np.float64).reshape(-1, NZ)
    HPHt = np.asarray(HPHt, dtype=np.float64).reshape(-1, NZ, NZ)
    z = np.asarray(z, dtype=np.float64).reshape(-1, NZ)
    R = np.asarray(R, dtype=np.float64).reshape(-1, NZ, NZ)
    n, K = len(zhat), len(z)
    zs, Rs = hypotheses(z, R, axis_swap)
    if n and K:
        ii, jj, d2, hyp = gated_pairs(zhat, HPHt, zs, Rs, gate_threshold(gate_probability))
    else:
        ii = jj = hyp = np.zeros(0, dtype=np.intp)
        d2 = np.zeros(0)
    out_of_reach = 0
    if partial is not None and reach is not None and ii.size:
        far = np.asarray(partial, bool)[jj] & (
            np.hypot(*(z[jj, :2] - zhat[ii, :2]).T) > np.asarray(reach)[ii]
        )
        out_of_reach = int(far.sum())
        ii, jj, d2, hyp = ii[~far], jj[~far], d2[~far], hyp[~far]
    beyond_reach = 0
    if within is not None and ii.size:
        centres, radii = (np.asarray(a, dtype=np.float64) for a in within)
        beyond = np.hypot(*(z[jj, :2] - centres[ii]).T) > radii[ii]
        beyond_reach = int(beyond.sum())
        ii, jj, d2, hyp = ii[~beyond], jj[~beyond], d2[~beyond], hyp[~beyond]
    lone = lone_pairs(ii, jj, n, K)
    busy = np.nonzero(~lone)[0]
    c = d2[busy]
    if cost == "likelihood" and busy.size:
        c = c + np.linalg.slogdet(HPHt[ii[busy]] + Rs[hyp[busy], jj[busy]])[1]  # + ln det S
    sel = np.concatenate([np.nonzero(lone)[0], busy[resolve(ii[busy], jj[busy], c)]])
    sel = sel[np.argsort(ii[sel], kind="stable")]
    rows, cols, h = ii[sel], jj[sel], hyp[sel]
    free_z = np.ones(K, dtype=bool)
    free_z[cols] = False
    free_x = np.ones(n, dtype=bool)
    free_x[rows] = False
    return Association(
        elements=rows,
        detections=cols,
        z=zs[h, cols],
        R=Rs[h, cols],
        d2=d2[sel],
        hypothesis=h,
        unmatched_detections=np.nonzero(free_z)[0],
        unmatched_elements=np.nonzero(free_x)[0],
        out_of_reach=out_of_reach,
        beyond_reach=beyond_reach,
    )


@dataclass(frozen=True)
class GlobalNearestNeighbour:
    """The map's associator: a chi-square gate (5 dof) and a global assignment."""

    gate_probability: float
    axis_swap: bool = False
    cost: str = "likelihood"

    def associate(self, zhat, HPHt, z, R, partial=None, reach=None, within=None) -> Association:
        return associate(
            zhat, HPHt, z, R, self.gate_probability, self.axis_swap, self.cost, partial, reach, within
        )
