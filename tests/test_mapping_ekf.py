"""The error-state EKF of one element: Jacobians, noise, update, convergence, consistency (NEES)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from ellipsemap.geometry import quat_to_angle, wrap_angle, wrap_half
from ellipsemap.mapping import Calibration, Element, MappingConfig
from ellipsemap.mapping.element import (
    E_TH,
    NDX,
    NZ,
    X_Q,
    X_T,
    X_V,
    coast_decay,
    coasted_time,
    error,
    fx,
    hx,
    initiate,
    initiation_function,
    initiation_jacobian,
    inject,
    make_state,
    measurement_jacobian,
    predict,
    process_noise,
    residual_z,
    transition_matrix,
    update,
    update_position,
)

EPS = 1e-6
POSE = (1.3, -0.7, 0.9)  # robot in the world (x, y, yaw)
CALIB = Calibration.from_pose(0.12, -0.05, 0.3)  # sensor in the robot


def state(rng):
    return make_state(
        rng.uniform(-3, 3, 2),
        rng.uniform(-1, 1, 2),
        rng.uniform(-1.2, 1.2),
        rng.uniform(-1, 1),
        rng.uniform(0.1, 0.5, 2),
    )


def numeric_jacobian(fun, x, minus, n_in):
    """Central differences on the error state.

    Column k = (fun(x (+) eps e_k) (-) fun(x (-) eps e_k)) / 2 eps, where ``(-)`` is ``minus``.
    """
    f0 = fun(x)
    cols = []
    for k in range(n_in):
        e = np.zeros(n_in)
        e[k] = EPS
        cols.append(
            (
                minus(fun(inject(x, e) if n_in == NDX else x + e), f0)
                - minus(fun(inject(x, -e) if n_in == NDX else x - e), f0)
            )
            / (2 * EPS)
        )
    return np.stack(cols, axis=-1)


def test_transition_matrix_matches_finite_differences():
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, dt = state(rng), rng.uniform(0.01, 0.5)
        F = numeric_jacobian(lambda x: fx(x, dt), x, error, NDX)
        np.testing.assert_allclose(F, transition_matrix(dt), atol=1e-6)


def test_measurement_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    for calib in (None, CALIB):
        for _ in range(5):
            x = state(rng)
            pose = rng.uniform(-2, 2, 3)
            Hn = numeric_jacobian(lambda x: hx(x, pose, calib), x, residual_z, NDX)
            np.testing.assert_allclose(Hn, measurement_jacobian(pose, calib), atol=1e-6)


def test_initiation_jacobian_matches_finite_differences():
    rng = np.random.default_rng(2)
    for _ in range(5):
        pose = np.array([*rng.uniform(-2, 2, 2), rng.uniform(-0.5, 0.5)])
        z = np.array([*rng.uniform(-4, 4, 2), rng.uniform(-0.8, 0.8), 0.4, 0.2])
        Jn = numeric_jacobian(lambda z: initiation_function(z, pose, CALIB), z, error, NZ)
        np.testing.assert_allclose(Jn, initiation_jacobian(pose, CALIB), atol=1e-6)


def test_measurement_and_initiation_are_inverse():
    rng = np.random.default_rng(3)
    pose = (0.4, 2.0, -2.5)
    z = np.array([2.0, -1.0, 1.4, 0.4, 0.2])
    x = initiation_function(z, pose, CALIB)
    assert -np.pi / 2 <= quat_to_angle(x[X_Q]) < np.pi / 2  # psi put into [-pi/2, pi/2)
    zz = hx(x, pose, CALIB)
    np.testing.assert_allclose(zz[[0, 1, 3, 4]], z[[0, 1, 3, 4]], atol=1e-12)
    assert abs(wrap_half(zz[2] - z[2])) < 1e-12
    # and h(x) with a 6-DoF pose uses x, y, yaw
    x = state(rng)
    np.testing.assert_allclose(hx(x, (0.4, 2.0, 1.0, 0.1, -0.2, -2.5), CALIB), hx(x, pose, CALIB))
    # the initiation Jacobian is the inverse of H on (t, theta, r)
    H, J = measurement_jacobian(pose, CALIB), initiation_jacobian(pose, CALIB)
    np.testing.assert_allclose(H @ J, np.eye(NZ), atol=1e-12)


def test_process_noise_is_consistent_over_split_intervals():
    s = dict(sigma_a=0.7, sigma_alpha=1.3, sigma_r=0.01)
    F2 = transition_matrix(0.03)
    Q12 = F2 @ process_noise(0.05, **s) @ F2.T + process_noise(0.03, **s)
    np.testing.assert_allclose(Q12, process_noise(0.08, **s), atol=1e-15)
    assert np.all(np.linalg.eigvalsh(process_noise(0.05, **s)) > 0)


def test_coast_decay_is_the_ornstein_uhlenbeck_mean():
    """An unseen element's predicted mean against the Singer model's linear ODE, dt' = v,
    v' = -v / tau, integrated by the matrix exponential over the coasted part of the step
    (constant velocity before it); the rest of the state as eqs. 8-12 say; the same mean in one
    step or two; tau = inf is constant velocity."""
    from scipy.linalg import expm

    rng = np.random.default_rng(11)
    tau, dt, coasted = 0.8, 0.5, 0.3
    A = np.zeros((4, 4))
    A[:2, 2:] = np.eye(2)
    A[2:, 2:] = -np.eye(2) / tau
    cv = np.eye(4)
    cv[:2, 2:] = (dt - coasted) * np.eye(2)
    for _ in range(3):
        x = state(rng)
        x1 = coast_decay(fx(x, dt)[None], [coasted], tau)[0]
        tv = expm(A * coasted) @ cv @ np.concatenate([x[X_T], x[X_V]])
        np.testing.assert_allclose(np.concatenate([x1[X_T], x1[X_V]]), tv, atol=1e-12)
        np.testing.assert_array_equal(x1[4:], fx(x, dt)[4:])
        # two steps of 0.25 s, the onset inside the first, give the one step's mean
        onset = dt - coasted
        half = coast_decay(fx(x, dt / 2)[None], coasted_time(0.0, dt / 2, [0.0], onset), tau)[0]
        two = coast_decay(fx(half, dt / 2)[None], coasted_time(dt / 2, dt, [0.0], onset), tau)[0]
        np.testing.assert_allclose(two, x1, atol=1e-12)
        np.testing.assert_array_equal(coast_decay(fx(x, dt)[None], [coasted], np.inf)[0], fx(x, dt))
    assert coasted_time(1.0, 1.5, [0.9, 0.3, 1.4], 0.3).tolist() == pytest.approx([0.3, 0.5, 0.0])


def test_element_predict_decays_the_mean_velocity_of_an_unseen_element_only():
    """Unseen for longer than coast_decay_after, the mean comes to rest; the covariance is still
    the constant-velocity model's (the walker may have kept on), seen or not."""
    cfg = MappingConfig(coast_decay_time=1.0, coast_decay_after=0.3)
    x, P = make_state([2.0, 1.0], [0.6, 0.0], 0.0, 0.0, [0.3, 0.2]), np.eye(NDX) * 0.01
    seen = Element(id=0, x=x, P=P, stamp=0.0, created=0.0, last_update=0.0)
    ahead = seen.copy().predict(0.2, cfg)  # within coast_decay_after: constant velocity
    np.testing.assert_allclose(ahead.x, fx(x, 0.2))
    far = seen.copy().predict(2.3, cfg)
    np.testing.assert_allclose(far.v, [0.6 * np.exp(-2.0), 0.0])
    np.testing.assert_allclose(far.t, [2.0 + 0.6 * (0.3 + 1.0 - np.exp(-2.0)), 1.0])
    np.testing.assert_array_equal(far.P, predict(x, P, 2.3, cfg.sigma_a, cfg.sigma_alpha, cfg.sigma_r)[1])
    steps = seen.copy()
    for _ in range(46):
        steps.predict(0.05, cfg)
    np.testing.assert_allclose(steps.x, far.x, atol=1e-12)
    # a partial view at 0 (last_seen) with the last whole one at -1: no decay yet
    partly = Element(id=0, x=x, P=P, stamp=0.0, created=-1.0, last_update=-1.0, last_seen=0.0)
    np.testing.assert_allclose(partly.copy().predict(0.2, cfg).x, fx(x, 0.2))


def test_update_is_the_kalman_update_and_joseph_keeps_p_symmetric():
    rng = np.random.default_rng(4)
    x = state(rng)
    A = rng.normal(size=(NDX, NDX))
    P = A @ A.T * 0.01 + 0.01 * np.eye(NDX)
    R = np.diag([0.03, 0.03, 0.05, 0.02, 0.02]) ** 2
    H = measurement_jacobian(POSE, CALIB)
    zhat = hx(x, POSE, CALIB)
    z = zhat + rng.normal(0, 0.02, NZ)
    x1, P1, y, S = update(x, P, z, R, H, zhat, min_radius=0.0)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    np.testing.assert_allclose(error(x1, x), K @ y, atol=1e-12)
    np.testing.assert_allclose(P1, (np.eye(NDX) - K @ H) @ P, atol=1e-12)  # Joseph = (I - KH) P here
    np.testing.assert_array_equal(P1, P1.T)
    # the orientation innovation is wrapped: a detection 2 pi away is the same
    z2 = z.copy()
    z2[2] += 2 * np.pi
    np.testing.assert_allclose(update(x, P, z2, R, H, zhat, min_radius=0.0)[2], y, atol=1e-12)


def test_centre_only_update_is_the_full_update_blind_to_the_shape():
    """Reference: the full update with psi and radii variances so large they carry nothing."""
    rng = np.random.default_rng(5)
    x = state(rng)
    A = rng.normal(size=(NDX, NDX))
    P = A @ A.T * 0.01 + 0.01 * np.eye(NDX)
    H = measurement_jacobian(POSE, CALIB)
    zhat = hx(x, POSE, CALIB)
    z = zhat + rng.normal(0, 0.05, NZ)
    R2 = np.diag([0.25, 0.3]) ** 2
    x1, P1 = update_position(x, P, z, R2, H, zhat)
    R = np.zeros((NZ, NZ))
    R[:2, :2], R[2:, 2:] = R2, np.eye(3) * 1e12
    x_ref, P_ref, _, _ = update(x, P, z, R, H, zhat, min_radius=0.0)
    np.testing.assert_allclose(error(x1, x), error(x_ref, x), atol=1e-9)
    np.testing.assert_allclose(P1, P_ref, atol=1e-9)
    assert np.trace(P1[:2, :2]) < np.trace(P[:2, :2])  # it did learn the centre
    # stacked form: the same per element
    xs, Ps = update_position(
        np.stack([x, x]), np.stack([P, P]), np.stack([z, z]), np.stack([R2, R2]), H, np.stack([zhat, zhat])
    )
    np.testing.assert_allclose(xs[1], x1, atol=1e-12)
    np.testing.assert_allclose(Ps[1], P1, atol=1e-12)


def test_update_keeps_radii_positive():
    x = make_state([2, 0], [0, 0], 0.0, 0.0, [0.05, 0.02])
    P = np.eye(NDX) * 0.5
    H = measurement_jacobian((0, 0, 0))
    z = np.array([2, 0, 0, -0.5, -0.5])
    x1, *_ = update(x, P, z, np.eye(NZ) * 1e-4, H, hx(x, (0, 0, 0)), min_radius=0.01)
    assert np.all(x1[7:9] >= 0.01)


def test_initiation_covariance():
    cfg = MappingConfig()
    R = np.diag([0.03, 0.04, 0.05, 0.02, 0.01]) ** 2
    x, P = initiate(
        [3.0, 1.0, 0.4, 0.2, 0.3], R, POSE, CALIB, cfg.init_sigma_v, cfg.init_sigma_w, min_radius=0.0
    )
    # rx < ry came in: canonical in the sensor frame first (radii swapped, psi + pi/2, R alike)
    np.testing.assert_allclose(x[7:9], [0.3, 0.2])
    np.testing.assert_allclose(np.diag(P)[6:8], [0.01**2, 0.02**2])
    np.testing.assert_allclose(np.diag(P)[2:4], cfg.init_sigma_v**2)
    np.testing.assert_allclose(P[5, 5], cfg.init_sigma_w**2)
    np.testing.assert_allclose(np.trace(P[:2, :2]), 0.03**2 + 0.04**2)
    np.testing.assert_allclose(x[2:4], 0.0)
    assert x[6] == 0.0


def simulate_detection(x_true, pose, calib, rng, sd):
    """A detector's output: h(x) plus noise, psi reduced modulo pi, radii in canonical order."""
    z = hx(x_true, pose, calib) + rng.normal(0.0, sd)
    z[2] = wrap_half(z[2])
    return z


@pytest.mark.parametrize("process_noise_scale", [1.0, 0.02])
def test_static_ellipse_converges(process_noise_scale):
    """Error and covariance shrink; to the steady state of the config's process noise, or to ~0."""
    rng = np.random.default_rng(5)
    base = MappingConfig()
    cfg = base.replace(
        sigma_a=base.sigma_a * process_noise_scale,
        sigma_alpha=base.sigma_alpha * process_noise_scale,
        sigma_r=base.sigma_r * process_noise_scale,
    )
    sd = np.array(cfg.detection_sigma)
    x_true = make_state([3.0, 1.0], [0, 0], 0.6, 0.0, [0.4, 0.2])
    errs, variances = [], []
    el = None
    for k in range(200):
        pose = (0.5 * np.cos(0.05 * k), 0.3 * np.sin(0.05 * k), 0.1 * k % 1.0)  # moving robot
        z = simulate_detection(x_true, pose, CALIB, rng, sd)
        if el is None:
            el = Element.initiate(0, 0.0, z, pose, CALIB, config=cfg)
        else:
            el.predict(0.05, cfg)
            el.update(z, pose, CALIB, config=cfg)
        errs.append(np.abs(error(x_true, el.x)))
        variances.append(np.diag(el.P))
    errs, variances = np.array(errs), np.array(variances)
    sd_final = np.sqrt(variances[-1])
    assert np.all(errs[-1] < 4 * sd_final)
    quiet = process_noise_scale < 1.0
    assert np.all(sd_final[[0, 1, 6, 7]] < (0.01 if quiet else 0.025))
    assert sd_final[4] < (0.03 if quiet else 0.1)
    assert np.all(variances[-1] < variances[0])  # every variance shrinks
    mean_abs_noise = sd[0] * np.sqrt(2 / np.pi)  # of one detection's position
    assert np.mean(errs[-50:, :2]) < (0.5 if quiet else 0.85) * mean_abs_noise


@pytest.mark.parametrize("sigma_a", [MappingConfig().sigma_a, 0.05])
def test_constant_velocity_is_estimated(sigma_a):
    rng = np.random.default_rng(6)
    cfg = MappingConfig(sigma_a=sigma_a)
    sd = np.array(cfg.detection_sigma)
    x_true = make_state([2.0, -1.0], [0.8, 0.5], -0.3, 0.0, [0.35, 0.175])
    el = None
    for k in range(120):
        z = simulate_detection(x_true, POSE, None, rng, sd)
        if el is None:
            el = Element.initiate(0, 0.0, z, POSE, config=cfg)
        else:
            el.predict(0.05, cfg)
            el.update(z, POSE, config=cfg)
        x_true = fx(x_true, 0.05)
    sd_v = np.sqrt(np.diag(el.cov_v))
    assert np.all(np.abs(el.v - [0.8, 0.5]) < 4 * sd_v)
    if sigma_a < 0.1:  # a quiet model pins the velocity down
        assert np.linalg.norm(el.v - [0.8, 0.5]) < 0.05
        assert np.all(sd_v < 0.05)


def test_element_view_is_canonical():
    x = make_state([1, 2], [0, 0], 1.2, 0.3, [0.2, 0.4])  # its own axes: rx < ry
    P = np.diag(np.arange(1.0, 9.0))
    el = Element(id=7, x=x, P=P, stamp=0.0, created=0.0, last_update=0.0)
    np.testing.assert_allclose(el.r, [0.4, 0.2])
    assert el.psi == pytest.approx(wrap_half(1.2 + np.pi / 2))
    np.testing.assert_allclose(el.cov_r, np.diag([8.0, 7.0]))
    assert el.heading == pytest.approx(1.2)


def test_nees_of_a_simulated_track_is_in_the_chi_square_band():
    """Many runs of the filter's own model (seeded), stacked: mean NEES per step within 95% band."""
    rng = np.random.default_rng(7)
    cfg = MappingConfig()
    runs, steps, dt = 200, 60, 0.05
    R = np.diag(cfg.detection_sigma) ** 2
    Q = process_noise(dt, cfg.sigma_a, cfg.sigma_alpha, cfg.sigma_r)
    Lq, Lr = np.linalg.cholesky(Q), np.linalg.cholesky(R)
    pose = np.array(POSE)
    # truth drawn from the initiation's prior: v ~ N(0, sigma_v^2), w ~ N(0, sigma_w^2)
    x_true = make_state(
        rng.uniform(-3, 3, (runs, 2)),
        rng.normal(0, cfg.init_sigma_v, (runs, 2)),
        rng.uniform(-1.0, 1.0, runs),
        rng.normal(0, cfg.init_sigma_w, runs),
        np.tile([0.4, 0.2], (runs, 1)),
    )

    def measure(x):
        z = hx(x, pose, CALIB) + rng.normal(size=(runs, NZ)) @ Lr.T
        z[:, 2] = wrap_angle(z[:, 2])
        return z

    x, P = initiate(measure(x_true), R, pose, CALIB, cfg.init_sigma_v, cfg.init_sigma_w, min_radius=0.0)
    H = measurement_jacobian(pose, CALIB)
    nees = []
    for _ in range(steps):
        x_true = inject(fx(x_true, dt), rng.normal(size=(runs, NDX)) @ Lq.T)
        x, P = predict(x, P, dt, cfg.sigma_a, cfg.sigma_alpha, cfg.sigma_r)
        x, P, _, _ = update(x, P, measure(x_true), R, H, hx(x, pose, CALIB), min_radius=0.0)
        e = error(x_true, x)
        e[:, E_TH] = wrap_half(e[:, E_TH])
        nees.append(np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0]).mean())
    nees = np.array(nees)
    lo, hi = chi2.ppf([0.025, 0.975], NDX * runs) / runs
    inside = (nees >= lo) & (nees <= hi)
    assert inside.mean() >= 0.85, (lo, hi, nees)
    assert lo < nees.mean() < hi


def test_written_out_quaternion_steps_equal_the_geometry_module():
    from ellipsemap.geometry import quat_boxplus, quat_conj, quat_exp, quat_from_angle, quat_mul

    rng = np.random.default_rng(8)
    x = np.stack([state(rng) for _ in range(6)])
    dx = rng.normal(0, 0.3, (6, NDX))
    np.testing.assert_allclose(inject(x, dx)[:, X_Q], quat_boxplus(x[:, X_Q], dx[:, E_TH]), atol=1e-15)
    np.testing.assert_allclose(fx(x, 0.1)[:, X_Q], quat_mul(x[:, X_Q], quat_exp(x[:, 6] * 0.1)), atol=1e-15)
    q_RS = quat_mul(quat_from_angle(POSE[2]), np.asarray(CALIB.q))  # eq. 14 as products
    psi_S = quat_to_angle(quat_mul(quat_conj(q_RS), x[:, X_Q]))
    np.testing.assert_allclose(wrap_angle(hx(x, POSE, CALIB)[:, 2] - psi_S), 0.0, atol=1e-12)
