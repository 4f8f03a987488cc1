"""Association: Mahalanobis gating, the pi flip, the axis swap, the global assignment."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from ellipsemap.geometry import wrap_angle
from ellipsemap.mapping.association import (
    assign,
    associate,
    distance_matrix,
    gate_threshold,
    hypotheses,
)
from ellipsemap.mapping.element import residual_z

R0 = np.diag([0.03, 0.03, 0.05, 0.02, 0.02]) ** 2


def predicted(zhat, sd=0.05):
    """Predicted detections and an isotropic H P H^T for each."""
    zhat = np.asarray(zhat, dtype=np.float64)
    return zhat, np.tile(np.eye(5) * sd**2, (len(zhat), 1, 1))


def brute_force_d2(zhat, HPHt, z, R, axis_swap):
    zs, Rs = hypotheses(z, R, axis_swap)
    d2 = np.full((len(zhat), len(z)), np.inf)
    for i in range(len(zhat)):
        for j in range(len(z)):
            for h in range(len(zs)):
                y = residual_z(zs[h, j], zhat[i])
                d2[i, j] = min(d2[i, j], y @ np.linalg.solve(HPHt[i] + Rs[h, j], y))
    return d2


@pytest.mark.parametrize("axis_swap", [False, True])
def test_distance_matrix_is_the_mahalanobis_distance(axis_swap):
    rng = np.random.default_rng(0)
    zhat = np.column_stack(
        [
            rng.uniform(-2, 2, (6, 2)),
            rng.uniform(-np.pi, np.pi, 6),
            rng.uniform(0.2, 0.4, 6),
            rng.uniform(0.05, 0.2, 6),
        ]
    )
    z = zhat[[0, 2, 4, 5]] + rng.normal(0, 0.05, (4, 5))
    z[:, 2] = wrap_angle(z[:, 2] + np.pi * rng.integers(0, 2, 4))  # some turned by pi
    A = rng.normal(size=(6, 5, 5)) * 0.05
    HPHt = A @ np.swapaxes(A, 1, 2) + np.eye(5) * 1e-3
    R = np.tile(R0, (4, 1, 1))
    d2, _ = distance_matrix(zhat, HPHt, z, R, axis_swap=axis_swap)
    np.testing.assert_allclose(d2, brute_force_d2(zhat, HPHt, z, R, axis_swap), rtol=1e-10)
    # the gate only removes pairs outside it (the position shortcut is exact)
    gate = gate_threshold(0.99)
    gated, _ = distance_matrix(zhat, HPHt, z, R, gate, axis_swap)
    np.testing.assert_array_equal(np.isfinite(gated), d2 <= gate)
    np.testing.assert_allclose(gated[d2 <= gate], d2[d2 <= gate])


def test_the_sweep_finds_every_pair_inside_the_gate():
    """Many elements and detections, covariances of every size: gated = brute force within the gate."""
    rng = np.random.default_rng(1)
    n, K = 60, 50
    zhat = np.column_stack(
        [
            rng.uniform(-3, 3, (n, 2)),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(0.2, 0.4, n),
            rng.uniform(0.05, 0.2, n),
        ]
    )
    z = np.column_stack(
        [
            rng.uniform(-3, 3, (K, 2)),
            rng.uniform(-np.pi / 2, np.pi / 2, K),
            rng.uniform(0.2, 0.4, K),
            rng.uniform(0.05, 0.2, K),
        ]
    )
    A = rng.normal(size=(n, 5, 5)) * rng.uniform(0.01, 0.5, (n, 1, 1))
    HPHt = A @ np.swapaxes(A, 1, 2) + np.eye(5) * 1e-4
    B = rng.normal(size=(K, 5, 5)) * rng.uniform(0.01, 0.2, (K, 1, 1))
    R = B @ np.swapaxes(B, 1, 2) + np.eye(5) * 1e-4
    full = brute_force_d2(zhat, HPHt, z, R, True)
    gate = gate_threshold(0.999)
    assert 0 < (full <= gate).sum() < n * K / 2
    gated, _ = distance_matrix(zhat, HPHt, z, R, gate, axis_swap=True)
    np.testing.assert_array_equal(np.isfinite(gated), full <= gate)
    np.testing.assert_allclose(gated[full <= gate], full[full <= gate], rtol=1e-10)


def test_gate_is_the_chi_square_quantile_of_5_dof():
    assert gate_threshold(0.99) == pytest.approx(chi2.ppf(0.99, 5))
    zhat, HPHt = predicted([[1.0, 0.0, 0.3, 0.3, 0.15]])
    S = HPHt[0] + R0
    for k in (0.9, 1.1):  # just inside, just outside
        z = zhat.copy()
        z[0, 0] += k * np.sqrt(gate_threshold(0.99) * S[0, 0])
        a = associate(zhat, HPHt, z, R0[None], 0.99, axis_swap=False, cost="likelihood")
        assert (len(a.elements) == 1) == (k < 1)


def test_pi_flip_is_taken_and_the_turned_detection_returned():
    zhat, HPHt = predicted([[2.0, 1.0, 1.5, 0.3, 0.15]])  # element at 86 deg
    z = np.array([[2.01, 0.99, 1.5 - np.pi + 0.02, 0.31, 0.15]])  # detector says -84 deg
    a = associate(zhat, HPHt, z, R0[None], 0.999, axis_swap=False, cost="likelihood")
    assert a.matches == [(0, 0)]
    assert a.flipped.tolist() == [True]
    assert a.z[0, 2] == pytest.approx(1.52)  # turned back by pi
    assert a.d2[0] < 1.0
    # without the flip it would be far outside the gate
    y = residual_z(z[0], zhat[0])
    assert y @ np.linalg.solve(HPHt[0] + R0, y) > 100


def test_axis_swap_matches_an_element_whose_axes_crossed():
    zhat, HPHt = predicted([[2.0, 1.0, 0.4, 0.20, 0.22]])  # its own rx < ry now
    z = np.array([[2.0, 1.0, 0.4 + np.pi / 2, 0.22, 0.20]])  # detector: rx >= ry
    assert not associate(zhat, HPHt, z, R0[None], 0.999, axis_swap=False, cost="likelihood").matches
    a = associate(zhat, HPHt, z, R0[None], 0.999, axis_swap=True, cost="likelihood")
    assert a.matches == [(0, 0)] and a.hypothesis[0] in (2, 3)
    np.testing.assert_allclose(a.z[0, 3:], [0.20, 0.22])
    assert wrap_angle(a.z[0, 2] - 0.4) == pytest.approx(0.0, abs=1e-12)


def test_assignment_is_global_not_greedy():
    # greedy would give element 0 detection 0 (d2 = 1) and leave element 1 without any
    d2 = np.array([[1.0, 2.0], [1.5, np.inf]])
    rows, cols = assign(d2)
    assert list(zip(rows, cols)) == [(0, 1), (1, 0)]
    # lone pairs and a cluster together
    d2 = np.array(
        [
            [0.5, np.inf, np.inf, np.inf],
            [np.inf, 1.0, 3.0, np.inf],
            [np.inf, 2.0, 1.0, np.inf],
            [np.inf, np.inf, np.inf, np.inf],
        ]
    )
    rows, cols = assign(d2)
    assert list(zip(rows, cols)) == [(0, 0), (1, 1), (2, 2)]


def test_unmatched_detections_and_elements():
    zhat, HPHt = predicted([[1, 0, 0, 0.3, 0.1], [5, 5, 0, 0.3, 0.1], [0, 3, 1, 0.2, 0.1]])
    z = np.array([[0, 3.01, 1.0, 0.2, 0.1], [-4, 0, 0, 0.3, 0.1], [1.02, 0, 0, 0.3, 0.1]])
    a = associate(zhat, HPHt, z, np.tile(R0, (3, 1, 1)), 0.999, axis_swap=False, cost="likelihood")
    assert sorted(a.matches) == [(0, 2), (2, 0)]
    assert a.unmatched_detections.tolist() == [1]
    assert a.unmatched_elements.tolist() == [1]


def test_empty_inputs():
    zhat, HPHt = predicted(np.zeros((0, 5)))
    a = associate(
        zhat, HPHt, np.ones((2, 5)), np.tile(R0, (2, 1, 1)), 0.99, axis_swap=False, cost="likelihood"
    )
    assert a.matches == [] and a.unmatched_detections.tolist() == [0, 1]
    zhat, HPHt = predicted([[1, 0, 0, 0.3, 0.1]])
    a = associate(zhat, HPHt, np.zeros((0, 5)), np.zeros((0, 5, 5)), 0.99, axis_swap=False, cost="likelihood")
    assert a.matches == [] and a.unmatched_elements.tolist() == [0]


def test_likelihood_cost_lets_the_sharper_element_win():
    """A just-initiated element (wide S) next to an established one (narrow S), one detection."""
    zhat = np.array([[2.0, 1.0, 0.3, 0.3, 0.15], [2.0, 1.0, 0.3, 0.3, 0.15]])
    HPHt = np.stack([np.eye(5) * 0.01**2, np.eye(5) * 0.2**2])
    z = np.array([[2.04, 1.0, 0.3, 0.3, 0.15]])
    d2, _ = distance_matrix(zhat, HPHt, z, R0[None])
    assert d2[1, 0] < d2[0, 0]  # d^2 alone prefers the wide one
    assert associate(zhat, HPHt, z, R0[None], 0.999, axis_swap=False, cost="mahalanobis").matches == [(1, 0)]
    assert associate(zhat, HPHt, z, R0[None], 0.999, axis_swap=False, cost="likelihood").matches == [(0, 0)]
    with pytest.raises(ValueError):
        associate(zhat, HPHt, z, R0[None], 0.999, axis_swap=False, cost="nearest")
