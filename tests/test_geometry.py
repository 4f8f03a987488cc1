"""Ellipse conventions, characteristic points, SO(2) quaternions and frames."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ellipsemap import geometry as g

angle = st.floats(-20.0, 20.0, allow_nan=False)
radius = st.floats(0.01, 5.0, allow_nan=False)


def point_set(params):
    return sorted(map(tuple, np.round(g.characteristic_points(params), 9)))


def test_characteristic_points_hand_computed():
    p = g.characteristic_points([1.0, 2.0, math.pi / 2, 0.5, 0.2])
    assert np.allclose(p, [[1.0, 2.5], [1.0, 1.5], [0.8, 2.0], [1.2, 2.0]])


@given(tx=angle, ty=angle, psi=angle, a=radius, b=radius)
def test_canonical_form(tx, ty, psi, a, b):
    c = g.canonical([tx, ty, psi, a, b])
    assert c[3] >= c[4] > 0
    assert -math.pi / 2 <= c[2] < math.pi / 2
    assert point_set(c) == point_set([tx, ty, psi, a, b])  # the same ellipse
    assert np.allclose(g.canonical(c), c)  # idempotent


def test_swapping_radii_turns_psi_by_a_quarter_turn():
    c = g.canonical([0.0, 0.0, 0.1, 0.2, 0.5])
    assert c[3:] == pytest.approx([0.5, 0.2])
    assert c[2] == pytest.approx(0.1 + math.pi / 2 - math.pi)
    assert g.canonical([0, 0, math.pi / 2, 1, 0.5])[2] == pytest.approx(-math.pi / 2)


def test_points_loss_is_eq1_and_symmetric_variant_ignores_pi_turns():
    t = np.array([1.0, 1.0, 0.3, 0.4, 0.2])
    assert g.points_loss(t, t) == 0.0
    shifted = t + [0.1, 0, 0, 0, 0]
    assert g.points_loss(shifted, t) == pytest.approx(0.1)  # every point moves 0.1
    turned = t + [0, 0, math.pi, 0, 0]
    assert g.points_loss(turned, t) == pytest.approx((0.8 + 0.8 + 0.4 + 0.4) / 4)
    assert g.points_loss_symmetric(turned, t) == pytest.approx(0.0, abs=1e-12)


@given(a=angle, b=angle)
def test_quaternion_product_adds_angles(a, b):
    q = g.quat_mul(g.quat_from_angle(a), g.quat_from_angle(b))
    assert g.wrap_angle(g.quat_to_angle(q) - (a + b)) == pytest.approx(0.0, abs=1e-9)
    assert np.linalg.norm(q) == pytest.approx(1.0)


@given(a=angle, d=st.floats(-3.0, 3.0))
def test_boxplus_boxminus_are_inverse(a, d):
    q = g.quat_from_angle(a)
    assert g.quat_boxminus(g.quat_boxplus(q, d), q) == pytest.approx(d, abs=1e-9)
    assert g.quat_log(g.quat_exp(d)) == pytest.approx(d, abs=1e-12)


def test_error_state_composition_to_first_order():
    q = g.quat_from_angle(0.7)
    d = 1e-4
    exact = g.quat_boxplus(q, d)
    first_order = g.quat_mul(q, [1.0, d / 2])  # q_true = q (x) [1, dtheta/2]
    assert np.allclose(exact, first_order, atol=1e-8)


def test_q_and_minus_q_are_the_same_rotation():
    q = g.quat_from_angle(2.5)
    assert g.wrap_angle(g.quat_to_angle(-q) - 2.5) == pytest.approx(0.0, abs=1e-12)


def test_wrap_functions():
    assert g.wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert g.wrap_half(math.pi / 2) == pytest.approx(-math.pi / 2)
    assert g.wrap_half(3.0) == pytest.approx(3.0 - math.pi)


@given(x=angle, y=angle, yaw=angle)
def test_frames_round_trip(x, y, yaw):
    pose = (x, y, yaw)
    e = np.array([[1.0, -2.0, 0.3, 0.5, 0.1]])
    back = g.ellipse_to_child(g.ellipse_to_parent(e, pose), pose)
    assert np.allclose(back, e, atol=1e-9)
    p = np.array([[0.3, 0.4]])
    assert np.allclose(g.inverse_transform_points(g.transform_points(p, pose), pose), p, atol=1e-9)


def test_ellipse_to_parent_hand_computed():
    w = g.ellipse_to_parent([1.0, 0.0, 0.0, 0.5, 0.2], (2.0, 3.0, math.pi / 2))
    assert np.allclose(w, [2.0, 4.0, math.pi / 2, 0.5, 0.2])


def test_rot3_is_zyx_euler():
    r, p, y = 0.1, -0.2, 0.3
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    assert np.allclose(g.rot3(r, p, y), rz @ ry @ rx)
    assert np.allclose(g.rot3(r, p, y) @ g.rot3(r, p, y).T, np.eye(3))
