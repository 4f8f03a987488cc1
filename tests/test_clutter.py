"""The clutter measures of real scans (evaluation/clutter.py), against scans cast by the ray
caster: an ellipse on its own returns is supported and round, one moved off them is not
supported, one on a long straight run is on a wall, two legs side by side are not a wall."""

import numpy as np
import pytest

from ellipsemap.evaluation.clutter import ClutterCriteria, on_wall, outline, scan_points, unsupported
from ellipsemap.sensor import LidarGeometry

G = LidarGeometry()
C = ClutterCriteria()
LEG = [2.0, 0.3, 0.0, 0.07, 0.07]
WALL = [3.0, 0.0, np.pi / 2, 1.5, 0.002]  # a straight face 3 m long, seen broadside


def points(*ellipses, noise=0.0, seed=0):
    r = G.cast(np.asarray(ellipses, float))
    r = r + np.random.default_rng(seed).normal(0, noise, r.shape) if noise else r
    return scan_points(r, G, 10.0)


def test_an_outline_lies_on_its_ellipse():
    z = np.array([[1.0, -2.0, 0.4, 0.5, 0.2]])
    o = outline(z)[0] - z[0, :2]
    c, s = np.cos(-0.4), np.sin(-0.4)
    u, v = c * o[:, 0] - s * o[:, 1], s * o[:, 0] + c * o[:, 1]
    assert np.allclose((u / 0.5) ** 2 + (v / 0.2) ** 2, 1.0)


def test_an_ellipse_on_its_returns_is_supported_and_one_in_empty_space_is_not():
    pts = points(LEG, noise=0.01)
    z = np.array([LEG, [LEG[0] + 1.0, LEG[1], 0.0, 0.2, 0.2], [LEG[0] + 0.2, LEG[1], 0.0, 0.07, 0.07]])
    assert unsupported(z, pts, C).tolist() == [False, True, True]  # 0.2 m behind: 6 cm off its outline
    assert unsupported(z, np.zeros((0, 2)), C).all()


@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_a_thin_ellipse_along_a_wall_is_on_a_wall_and_a_leg_is_not(noise):
    pts = points(WALL, LEG, noise=noise)
    on_the_wall = [3.0, 0.8, np.pi / 2, 0.3, 0.01]
    assert on_wall(np.array([on_the_wall, LEG]), pts, C).tolist() == [True, False]


def test_two_legs_side_by_side_are_no_wall():
    legs = [LEG, [LEG[0], LEG[1] + 0.25, 0.0, 0.07, 0.07]]
    pts = points(*legs, noise=0.01)
    assert not on_wall(np.array(legs), pts, C).any()


def test_a_short_flat_face_is_no_wall():
    box = [2.5, -1.0, np.pi / 2, 0.1, 0.002]  # 20 cm: shorter than wall_span
    assert not on_wall(np.array([box]), points(box), C).any()
