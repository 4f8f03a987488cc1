"""One map element and the steps of its indirect (error-state) EKF (paper Sect. V).

Nominal state ``x`` (9,) and error state ``dx`` (8,):

    x  = [t (2), v (2), q (2), w, r (2)]        t centre (world), v velocity, q = [cos psi/2,
    dx = [dt (2), dv (2), dtheta, dw, dr (2)]   sin psi/2] orientation, w turn rate, r radii

``x (+) dx`` injects an error into the nominal state (``q (+) dtheta = q (x) Exp(dtheta)``),
``x1 (-) x0`` is the error that takes ``x0`` to ``x1``; the covariance ``P`` (8, 8) is the
error's. The robot pose is an input, not estimated (eq. 7). Every function works on one element
(``x`` (9,), ``P`` (8, 8)) or on a stack of them (``x`` (n, 9), ``P`` (n, 8, 8)); the map uses
the stacked form, :class:`Element` the single one.

The paper's equation groups are cited on the lines that implement them: process eqs. 8-12,
measurement eqs. 13-15, initiation eqs. 16-20. Which line is which number inside a group is
our reading of the paper's order (t, v, q, w, r and t, q, r).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ellipsemap.geometry import (
    canonical,
    quat_boxminus,
    quat_from_angle,
    quat_to_angle,
    rot2,
    wrap_angle,
    wrap_half,
)
from ellipsemap.mapping.config import MappingConfig
from ellipsemap.mapping.frames import as_calibration, planar_pose, rotation

# nominal state x (9)
X_T, X_V, X_Q, X_W, X_R = slice(0, 2), slice(2, 4), slice(4, 6), 6, slice(7, 9)
# error state dx (8)
E_T, E_V, E_TH, E_W, E_R = slice(0, 2), slice(2, 4), 4, 5, slice(6, 8)
# measurement z (5) = [t_S (2), psi_S, r (2)]
Z_T, Z_PSI, Z_R = slice(0, 2), 2, slice(3, 5)
NX, NDX, NZ = 9, 8, 5
_I8 = np.eye(NDX)
_X_VECTOR = np.array([0, 1, 2, 3, 6, 7, 8])  # the entries of x that add like a vector ...
_E_VECTOR = np.array([0, 1, 2, 3, 5, 6, 7])  # ... and their entries in dx


def make_state(t, v, psi, w, r) -> np.ndarray:
    """Nominal state ``x`` (..., 9) from centre, velocity, orientation angle, turn rate, radii."""
    t, v, r = (np.asarray(a, dtype=np.float64) for a in (t, v, r))
    psi, w = np.asarray(psi, dtype=np.float64), np.asarray(w, dtype=np.float64)
    return np.concatenate([t, v, quat_from_angle(psi), w[..., None], r], axis=-1)


# --- error-state algebra ----------------------------------------------------------------------


def _rotate_quat(q, angle):
    """``q (x) Exp(angle)``, written out: ``geometry.quat_mul(q, quat_exp(angle))`` without its
    temporaries (this is on every step's path for every element)."""
    c, s = np.cos(0.5 * angle), np.sin(0.5 * angle)
    out = np.empty(np.broadcast_shapes(np.shape(q), np.shape(angle) + (2,)))
    out[..., 0] = q[..., 0] * c - q[..., 1] * s
    out[..., 1] = q[..., 0] * s + q[..., 1] * c
    return out


def inject(x, dx) -> np.ndarray:
    """Injection ``x (+) dx``: t += dt, v += dv, q = q (x) Exp(dtheta), w += dw, r += dr."""
    x, dx = np.asarray(x, dtype=np.float64), np.asarray(dx, dtype=np.float64)
    out = x + 0.0
    out[..., _X_VECTOR] += dx[..., _E_VECTOR]  # t, v, w, r: plain sums
    q = _rotate_quat(x[..., X_Q], dx[..., E_TH])  # = quat_boxplus(q, dtheta)
    out[..., X_Q] = q / np.sqrt(q[..., :1] ** 2 + q[..., 1:] ** 2)
    return out


def error(x1, x0) -> np.ndarray:
    """The error ``x1 (-) x0`` (..., 8) with ``x0 (+) (x1 (-) x0) = x1``; dtheta in [-pi, pi)."""
    x1, x0 = np.asarray(x1, dtype=np.float64), np.asarray(x0, dtype=np.float64)
    d = np.empty(np.broadcast_shapes(x1.shape, x0.shape)[:-1] + (NDX,))
    d[..., E_T] = x1[..., X_T] - x0[..., X_T]
    d[..., E_V] = x1[..., X_V] - x0[..., X_V]
    d[..., E_TH] = quat_boxminus(x1[..., X_Q], x0[..., X_Q])
    d[..., E_W] = x1[..., X_W] - x0[..., X_W]
    d[..., E_R] = x1[..., X_R] - x0[..., X_R]
    return d


# --- process model (eqs. 8-12) ----------------------------------------------------------------


def fx(x, dt) -> np.ndarray:
    """Constant velocity and turn rate over ``dt`` seconds (eqs. 8-12)."""
    x = np.asarray(x, dtype=np.float64)
    out = x + 0.0
    out[..., X_T] = x[..., X_T] + x[..., X_V] * dt  # eq. 8:  t+ = t + v dt
    #                                                           eq. 9:  v+ = v
    out[..., X_Q] = _rotate_quat(x[..., X_Q], x[..., X_W] * dt)  # eq. 10: q+ = q (x) Exp(w dt)
    #                                                           eq. 11: w+ = w; eq. 12: r+ = r
    return out


def transition_matrix(dt) -> np.ndarray:
    """Error-state transition ``F`` (8, 8): ``dx+ = F dx`` (exact here, the model being linear in dx).

    dt+ = dt + dv dt; dtheta+ = dtheta + dw dt, because on SO(2)
    ``q (x) Exp(dtheta) (x) Exp((w + dw) dt) = q (x) Exp(w dt) (x) Exp(dtheta + dw dt)``.
    """
    F = np.eye(NDX)
    F[E_T, E_V] = dt * np.eye(2)
    F[E_TH, E_W] = dt
    return F


def process_noise(dt, sigma_a, sigma_alpha, sigma_r) -> np.ndarray:
    """Process noise ``Q`` (8, 8) of white acceleration on v and w, and a random walk on r.

    Continuous white noise integrated over ``dt`` (``Q = int F(s) L Qc L^T F(s)^T ds``), so that
    predicting in two steps equals predicting in one: ``sigma_a`` and ``sigma_alpha`` are the
    square roots of the spectral densities (m/s^2 and rad/s^2 per sqrt(Hz)), ``sigma_r`` m/sqrt(s).
    """
    dt = float(dt)
    a, b, c = dt**3 / 3.0, dt**2 / 2.0, dt  # int_0^dt of [s^2, s, 1]
    Q = np.zeros((NDX, NDX))
    for i, j, s2 in ((0, 2, sigma_a**2), (1, 3, sigma_a**2), (E_TH, E_W, sigma_alpha**2)):
        Q[i, i], Q[i, j], Q[j, i], Q[j, j] = s2 * a, s2 * b, s2 * b, s2 * c
    Q[6, 6] = Q[7, 7] = sigma_r**2 * dt
    return Q


def coasted_time(start, stamp, last_seen, after) -> np.ndarray:
    """Seconds of ``[start, stamp]`` after each element, last seen at ``last_seen`` (n,), has gone
    unseen for ``after`` s: the part of a prediction over which its velocity decays."""
    onset = np.maximum(np.asarray(last_seen, dtype=np.float64) + after, start)
    return np.maximum(stamp - onset, 0.0)


def coast_decay(x, coasted, tau) -> np.ndarray:
    """The mean ``x`` (n, 9) of a constant-velocity prediction turned into one whose velocity
    decayed over its last ``coasted`` (n,) seconds with time constant ``tau`` (s): Singer's
    Ornstein-Uhlenbeck velocity, ``v+ = k v`` and the centre moved ``tau (1 - k) v`` instead of
    ``coasted v``, ``k = exp(-coasted / tau)``; the same in one step or several. The mean only:
    the covariance stays the constant-velocity model's, which allows for an object that kept on,
    so an unseen element's gate size and its ``max_position_trace`` deletion are as without it."""
    c = np.asarray(coasted, dtype=np.float64).reshape(-1)
    k = np.exp(-c / float(tau))
    shift = float(tau) * (1.0 - k) - c if np.isfinite(tau) else np.zeros_like(c)
    x = np.array(x, dtype=np.float64)
    x[:, X_T] += shift[:, None] * x[:, X_V]
    x[:, X_V] *= k[:, None]
    return x


def manoeuvre_noise(horizon, sigma_v) -> np.ndarray:
    """Covariance (8, 8) of a sudden change of velocity ``dv ~ N(0, sigma_v^2 I)`` made ``horizon``
    seconds ago, which the white-acceleration model (``sigma_a``) does not expect: the position
    is ``horizon dv`` off, the velocity ``dv``."""
    h, s2 = float(horizon), float(sigma_v) ** 2
    Q = np.zeros((NDX, NDX))
    for i, j in ((0, 2), (1, 3)):
        Q[i, i], Q[i, j], Q[j, i], Q[j, j] = s2 * h * h, s2 * h, s2 * h, s2
    return Q


def predict(x, P, dt, sigma_a, sigma_alpha, sigma_r):
    """Prediction: ``x = f(x, dt)`` (eqs. 8-12), ``P = F P F^T + Q``."""
    F = transition_matrix(dt)
    Q = process_noise(dt, sigma_a, sigma_alpha, sigma_r)
    return fx(x, dt), F @ P @ F.T + Q


# --- measurement model (eqs. 13-15) -----------------------------------------------------------


def _frames(robot_pose, calib):
    pose = planar_pose(robot_pose)
    cal = as_calibration(calib)
    return pose, cal


def hx(x, robot_pose, calib=None) -> np.ndarray:
    """Predicted detection ``z = h(x)`` (..., 5) = ``[t_S, psi_S, r]`` in the sensor frame.

    ``psi_S`` is in [-pi, pi) (the filter's own orientation, not yet reduced modulo pi).
    """
    x = np.asarray(x, dtype=np.float64)
    pose, cal = _frames(robot_pose, calib)
    p_R, R_R, R_SR = pose[:2], rotation(pose[2]), rotation(cal.yaw)
    z = np.empty(x.shape[:-1] + (NZ,))
    # eq. 13: t_S = R(q_S^R)^T (R(q_R)^T (t - p_R) - t_S^R)   (row vectors: R^T a = a R)
    z[..., Z_T] = ((x[..., X_T] - p_R) @ R_R - cal.t_array) @ R_SR
    # eq. 14: q_S = (q_R (x) q_S^R)* (x) q = q (x) Exp(-(psi_R + psi_S^R))   (SO(2) commutes)
    z[..., Z_PSI] = quat_to_angle(_rotate_quat(x[..., X_Q], -(pose[2] + cal.yaw)))
    # eq. 15: the radii are measured directly
    z[..., Z_R] = x[..., X_R]
    return z


def measurement_jacobian(robot_pose, calib=None) -> np.ndarray:
    """``H`` (5, 8) = dh/d(dx): the same for every element, as h is linear in t, dtheta and r."""
    pose, cal = _frames(robot_pose, calib)
    H = np.zeros((NZ, NDX))
    H[Z_T, E_T] = (rotation(pose[2]) @ rotation(cal.yaw)).T  # eq. 13
    H[Z_PSI, E_TH] = 1.0  # eq. 14: psi_S(q (+) dtheta) = psi_S + dtheta
    H[Z_R, E_R] = np.eye(2)  # eq. 15
    return H


def residual_z(z, zhat) -> np.ndarray:
    """Innovation ``y = z - zhat`` with the orientation difference wrapped to [-pi, pi)."""
    y = np.asarray(z, dtype=np.float64) - zhat
    y[..., Z_PSI] = wrap_angle(y[..., Z_PSI])
    return y


DETECTION_FRAMES = ("sensor", "polar")


def detection_covariance(z, sigma, sigma_contour, sigma_psi_max, frame: str = "sensor") -> np.ndarray:
    """Default detection noise ``R`` (..., 5, 5) from the sd ``sigma`` of the five errors.

    ``frame="sensor"``: ``sigma`` is the sd of ``[tx, ty, psi, rx, ry]``, R diagonal.
    ``frame="polar"``: the first two are the sd along the detection's line of sight (range) and
    across it; the centre's block is ``U diag(s_range^2, s_cross^2) U^T``, ``U`` the rotation by
    the bearing ``atan2(ty, tx)``. A scan sees the near side of an object: its centre's error is
    mostly in depth (a model card's ``detection_sigma_polar``), which a diagonal R in the sensor
    frame puts on x for an object ahead and on y for one to the side.
    The orientation of a near circle is not observable (paper Table VIII), so the psi sd grows as
    ``hypot(sigma_psi, sigma_contour / |rx - ry|)``, capped at ``sigma_psi_max``.
    """
    if frame not in DETECTION_FRAMES:
        raise ValueError(f"detection frame {frame!r}: one of {', '.join(DETECTION_FRAMES)}")
    z = np.asarray(z, dtype=np.float64)
    sd = np.broadcast_to(np.asarray(sigma, dtype=np.float64), z.shape).copy()
    with np.errstate(divide="ignore"):
        from_shape = sigma_contour / np.abs(z[..., 3] - z[..., 4])
    sd[..., Z_PSI] = np.minimum(np.hypot(sd[..., Z_PSI], from_shape), sigma_psi_max)
    R = np.zeros(z.shape[:-1] + (NZ, NZ))
    idx = np.arange(NZ)
    R[..., idx, idx] = sd**2
    if frame == "polar":
        U = rot2(np.arctan2(z[..., 1], z[..., 0]))
        R[..., :2, :2] = U @ (R[..., :2, :2] @ np.swapaxes(U, -1, -2))
    return R


def detection_noise(z, cfg) -> np.ndarray:
    """``R`` of detections ``z`` from a :class:`MappingConfig` (its ``detection_*`` settings).

    With ``detection_sigma_range`` the sd is a table, one row per range (m): each detection's
    row is interpolated linearly at the range of its centre (held constant beyond the ends).
    """
    z = np.asarray(z, dtype=np.float64)
    sigma = np.asarray(cfg.detection_sigma, dtype=np.float64)
    if cfg.detection_sigma_range:
        d = np.hypot(z[..., 0], z[..., 1])
        sigma = np.stack([np.interp(d, cfg.detection_sigma_range, sigma[:, k]) for k in range(NZ)], -1)
    return detection_covariance(
        z, sigma, cfg.detection_sigma_contour, cfg.detection_sigma_psi_max, cfg.detection_frame
    )


def update(x, P, z, R, H, zhat, min_radius):
    """EKF update with error-state injection; returns ``x, P, y, S``.

    ``H`` from :func:`measurement_jacobian` and ``zhat = hx(x, robot_pose, calib)``.

    y = z - h(x) (psi wrapped); S = H P H^T + R; K = P H^T S^-1; dx = K y; x = x (+) dx;
    P = (I - K H) P (I - K H)^T + K R K^T (Joseph form). The reset Jacobian of the error state
    after injection is G = I - [dtheta/2]x in 3D; on SO(2) the skew term vanishes and G = I
    exactly, so P is kept as it is. Radii are kept at or above ``min_radius`` (m, the config's
    ``MappingConfig.min_radius``; 0 = no floor; P unchanged);
    rx < ry after an update is left alone: an element's axes are fixed at creation, and only the
    output (:attr:`Element.params`) is put into canonical form.
    """
    y = residual_z(z, zhat)
    x, P, S = _kalman_step(x, P, y, R, H)
    x[..., X_R] = np.maximum(x[..., X_R], min_radius)
    return x, P, y, S


def _kalman_step(x, P, y, R, H):
    """``x (+) K y`` and the Joseph-form ``P`` for innovation ``y`` with rows ``H`` (m, 8) and
    noise ``R`` (..., m, m); returns ``x, P, S``. Shared by :func:`update` and
    :func:`update_position`."""
    x, P = np.asarray(x, dtype=np.float64), np.asarray(P, dtype=np.float64)
    HP = H @ P  # (..., m, 8)
    S = HP @ H.T + R
    K = np.swapaxes(np.linalg.solve(S, HP), -1, -2)  # K = P H^T S^-1  (P, S symmetric)
    x = inject(x, np.einsum("...ij,...j->...i", K, y))
    IKH = _I8 - K @ H
    P = IKH @ P @ np.swapaxes(IKH, -1, -2) + K @ R @ np.swapaxes(K, -1, -2)
    return x, 0.5 * (P + np.swapaxes(P, -1, -2)), S


def update_position(x, P, z, R, H, zhat):
    """EKF update with the centre ``[tx, ty]`` of the detection only; returns ``x, P``.

    For a partial view (an object cut off by a nearer one): its shape is not to be trusted, but
    its centre still says where the object is, so the element's position covariance stays
    bounded while it is half hidden. ``R`` (..., 2, 2) is the centre's noise; the rows of
    eqs. 13-15 for ``t_S`` only (``H[Z_T]``), the same Joseph form as :func:`update`. Psi, w and
    the radii move only through their correlation with the centre.
    """
    y = np.asarray(z)[..., Z_T] - np.asarray(zhat)[..., Z_T]
    x, P, _ = _kalman_step(x, P, y, R, H[Z_T])
    return x, P


# --- initiation (eqs. 16-20) ------------------------------------------------------------------


def initiation_function(z, robot_pose, calib=None) -> np.ndarray:
    """``x = g(z)``: a detection in the sensor frame to a new nominal state, v = w = 0.

    The world orientation is put into [-pi/2, pi/2) (the detector cannot tell psi from psi + pi).
    """
    z = np.asarray(z, dtype=np.float64)
    pose, cal = _frames(robot_pose, calib)
    x = np.zeros(z.shape[:-1] + (NX,))
    # eq. 16: t = p_R + R(q_R) (t_S^R + R(q_S^R) t_S)
    x[..., X_T] = pose[:2] + (cal.t_array + z[..., Z_T] @ rotation(cal.yaw).T) @ rotation(pose[2]).T
    # eq. 17: q = q_R (x) q_S^R (x) q_S, as an angle in [-pi/2, pi/2)
    psi = wrap_half(pose[2] + cal.yaw + z[..., Z_PSI])
    x[..., X_Q] = quat_from_angle(psi)
    # eqs. 18-19: v = 0, w = 0 (already); eq. 20: r = r_S
    x[..., X_R] = z[..., Z_R]
    return x


def initiation_jacobian(robot_pose, calib=None) -> np.ndarray:
    """``J`` (8, 5) = d g / d z on the error state (rows of v and w are zero)."""
    pose, cal = _frames(robot_pose, calib)
    J = np.zeros((NDX, NZ))
    J[E_T, Z_T] = rotation(pose[2]) @ rotation(cal.yaw)
    J[E_TH, Z_PSI] = 1.0
    J[E_R, Z_R] = np.eye(2)
    return J


_SWAP_AXES = np.array([0, 1, 2, 4, 3])


def initiate(z, R, robot_pose, calib, sigma_v, sigma_w, min_radius):
    """New element(s) from unassociated detection(s) ``z`` (..., 5) with noise ``R`` (..., 5, 5).

    A detection with rx < ry is first put into canonical form in the sensor frame (radii swapped,
    psi + pi/2, R permuted alike). ``x = g(z)`` (eqs. 16-20), ``P = J R J^T`` plus ``sigma_v^2``
    on v and ``sigma_w^2`` on w.
    """
    z = np.array(z, dtype=np.float64)
    R = np.broadcast_to(np.asarray(R, dtype=np.float64), z.shape[:-1] + (NZ, NZ)).copy()
    swap = z[..., 4] > z[..., 3]
    if np.any(swap):
        z[swap] = canonical(z[swap])
        R[swap] = R[swap][..., _SWAP_AXES[:, None], _SWAP_AXES]
    x = initiation_function(z, robot_pose, calib)
    x[..., X_R] = np.maximum(x[..., X_R], min_radius)
    J = initiation_jacobian(robot_pose, calib)
    P = J @ R @ J.T
    P[..., [2, 3], [2, 3]] += sigma_v**2
    P[..., E_W, E_W] += sigma_w**2
    return x, P


# --- the output form -------------------------------------------------------------------------


def output_params(x) -> np.ndarray:
    """Canonical ``[tx, ty, psi, rx, ry]`` (..., 5) in the world of states ``x`` (..., 9)."""
    x = np.asarray(x, dtype=np.float64)
    heading = quat_to_angle(x[..., X_Q])[..., None]
    return canonical(np.concatenate([x[..., X_T], heading, x[..., X_R]], axis=-1))


def output_cov_r(x, P) -> np.ndarray:
    """The radii's covariance (..., 2, 2) in the canonical output's order: flipped where the
    filter's ry axis is the longer one (the output swaps the radii there)."""
    c = np.array(np.asarray(P, dtype=np.float64)[..., E_R, E_R])
    swapped = np.asarray(x)[..., 8] > np.asarray(x)[..., 7]
    c[swapped] = c[swapped][..., ::-1, ::-1]
    return c


# --- one element ------------------------------------------------------------------------------


@dataclass(eq=False)
class Element:
    """A map element: nominal state ``x`` (9,), error covariance ``P`` (8, 8), bookkeeping.

    ``t, v, q, w`` read the state. ``psi`` and ``r`` are the canonical output (``rx >= ry``,
    psi in [-pi/2, pi/2)); the filter's own axes are ``axes`` and its orientation ``heading``
    (continuous, in [-pi, pi)), which may differ from them by pi/2 or pi.
    """

    id: int
    x: np.ndarray
    P: np.ndarray
    stamp: float  # time the state refers to
    created: float
    last_update: float  # last measurement update
    last_explained: float = None  # last update or predictable occlusion (drives the timeout)
    last_seen: float = None  # last update or partial view (a coast's velocity decays after it)
    hits: int = 1
    misses: int = 0  # consecutive misses (occluded scans are not misses)
    confirmed: bool = False
    history: int = 1  # hit (1) / miss (0) of the latest scans, bit 0 the latest

    def __post_init__(self):
        self.x = np.asarray(self.x, dtype=np.float64)
        self.P = np.asarray(self.P, dtype=np.float64)
        if self.last_explained is None:
            self.last_explained = self.last_update
        if self.last_seen is None:
            self.last_seen = self.last_update

    # --- the filter steps ---
    @classmethod
    def initiate(cls, id, stamp, z, robot_pose, calib=None, R=None, config=None) -> "Element":
        """A new (tentative) element from one detection in the sensor frame (eqs. 16-20)."""
        cfg = config or MappingConfig()
        if R is None:
            R = detection_noise(z, cfg)
        x, P = initiate(z, R, robot_pose, calib, cfg.init_sigma_v, cfg.init_sigma_w, cfg.min_radius)
        return cls(id=id, x=x, P=P, stamp=stamp, created=stamp, last_update=stamp)

    def predict(self, dt, config=None) -> "Element":
        """In place: ``x = f(x, dt)``, ``P = F P F^T + Q`` (eqs. 8-12), the mean velocity decaying
        once unseen for ``coast_decay_after`` (:func:`coast_decay`), as the map predicts."""
        cfg = config or MappingConfig()
        self.x, self.P = predict(self.x, self.P, dt, cfg.sigma_a, cfg.sigma_alpha, cfg.sigma_r)
        coasted = coasted_time(self.stamp, self.stamp + dt, [self.last_seen], cfg.coast_decay_after)
        self.x = coast_decay(self.x[None], coasted, cfg.coast_decay_time)[0]
        self.stamp += dt
        return self

    def update(self, z, robot_pose, calib=None, R=None, config=None):
        """In place: the EKF update with detection ``z`` (sensor frame, eqs. 13-15); returns ``y, S``.

        ``z`` is used as given: the psi / psi + pi choice is the association's
        (:func:`ellipsemap.mapping.association.associate`).
        """
        cfg = config or MappingConfig()
        if R is None:
            R = detection_noise(z, cfg)
        H = measurement_jacobian(robot_pose, calib)
        zhat = hx(self.x, robot_pose, calib)
        self.x, self.P, y, S = update(self.x, self.P, z, R, H, zhat, cfg.min_radius)
        self.last_update = self.last_seen = self.last_explained = self.stamp
        return y, S

    def copy(self) -> "Element":
        return replace(self, x=self.x.copy(), P=self.P.copy())

    # --- state ---
    t = property(lambda self: self.x[X_T])
    v = property(lambda self: self.x[X_V])
    q = property(lambda self: self.x[X_Q])
    w = property(lambda self: float(self.x[X_W]))
    axes = property(lambda self: self.x[X_R], doc="radii along the element's own axes")
    heading = property(
        lambda self: float(quat_to_angle(self.x[X_Q])), doc="the filter's orientation angle, in [-pi, pi)"
    )

    @property
    def params(self) -> np.ndarray:
        """Canonical ``[tx, ty, psi, rx, ry]`` in the world (rx >= ry, psi in [-pi/2, pi/2))."""
        return output_params(self.x)

    psi = property(lambda self: float(self.params[2]))
    r = property(lambda self: self.params[3:5])

    # --- covariances, in the output's order ---
    cov_t = property(lambda self: self.P[E_T, E_T])
    cov_v = property(lambda self: self.P[E_V, E_V])
    var_psi = property(lambda self: float(self.P[E_TH, E_TH]))
    var_w = property(lambda self: float(self.P[E_W, E_W]))

    cov_r = property(lambda self: output_cov_r(self.x, self.P))
