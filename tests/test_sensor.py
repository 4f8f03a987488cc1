"""The LIDAR geometry and the ray caster, checked against an independent brute-force reference."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from ellipsemap.geometry import characteristic_points
from ellipsemap.sensor import LidarGeometry, angular_extent, ray_ellipse_range

G = LidarGeometry()


def implicit(points, ellipse):
    """The ellipse's implicit function at points (..., 2): < 0 inside, 0 on it, > 0 outside."""
    tx, ty, psi, rx, ry = ellipse
    rot = np.array([[math.cos(psi), math.sin(psi)], [-math.sin(psi), math.cos(psi)]])
    local = (points - np.array([tx, ty])) @ rot.T
    return (local[..., 0] / rx) ** 2 + (local[..., 1] / ry) ** 2 - 1.0


def brute_force_ranges(angles, ellipse):
    """First crossing t > 0 of the outline along each ray, by golden-section search for the ray's
    closest approach (a convex function of t) and bisection on the implicit function.
    Returns (ranges, grazing) where grazing marks rays whose closest approach is within 1e-9 of
    the outline (tangent to rounding: either answer is right)."""
    d = np.stack([np.cos(angles), np.sin(angles)], -1)
    f = lambda t: implicit(t[:, None] * d, ellipse)  # noqa: E731
    t_far = np.full(len(angles), math.hypot(ellipse[0], ellipse[1]) + 2 * max(ellipse[3], ellipse[4]) + 1)
    f0 = f(np.zeros(len(angles)))
    lo, hi = np.zeros(len(angles)), t_far.copy()
    g = (math.sqrt(5) - 1) / 2
    for _ in range(200):
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        left = f(a) < f(b)
        hi, lo = np.where(left, b, hi), np.where(left, lo, a)
    t_min = (lo + hi) / 2
    f_min = f(t_min)
    inside = f0 <= 1e-12
    # outside: root in [0, t_min]; inside: root in [0, t_far] where f turns positive
    lo = np.zeros(len(angles))
    hi = np.where(inside, t_far, t_min)
    for _ in range(200):
        mid = (lo + hi) / 2
        fm = f(mid)
        crossed = np.where(inside, fm > 0, fm <= 0)
        hi, lo = np.where(crossed, mid, hi), np.where(crossed, lo, mid)
    root = (lo + hi) / 2
    hit = inside | (f_min <= 0)
    return np.where(hit, root, np.nan), (~inside) & (np.abs(f_min) < 1e-9)


def random_ellipses(rng, n):
    d = rng.uniform(0.2, 12.0, n)
    b = rng.uniform(-math.pi, math.pi, n)
    rx = rng.uniform(0.05, 2.0, n)
    ry = rng.uniform(0.02, 1.0, n) * rx
    return np.stack([d * np.cos(b), d * np.sin(b), rng.uniform(-math.pi, math.pi, n), rx, ry], 1)


def test_default_beam_layout_is_the_utm30lx():
    assert G.n_beams == 1081
    assert math.degrees(G.angles[0]) == pytest.approx(-135.0, abs=1e-12)
    assert math.degrees(G.angles[540]) == pytest.approx(0.0, abs=1e-12)
    assert math.degrees(G.angles[1080]) == pytest.approx(135.0, abs=1e-12)
    assert np.allclose(np.diff(G.angles), math.radians(0.25))
    assert (G.range_min, G.range_max) == (0.1, 10.0)


def test_from_config_and_from_laser_scan():
    cfg = {
        "angle_min_deg": -135.0,
        "angle_increment_deg": 0.25,
        "n_beams": 1081,
        "range_min": 0.1,
        "range_max": 10.0,
    }
    assert LidarGeometry.from_config(cfg).same_as(G)
    msg = SimpleNamespace(
        angle_min=G.angle_min,
        angle_max=G.angle_max,
        angle_increment=G.angle_increment,
        range_min=0.1,
        range_max=10.0,
        ranges=[0.0] * 1081,
    )
    assert LidarGeometry.from_laser_scan(msg).same_as(G)
    fields = dict(
        angle_min=-math.pi / 2,
        angle_max=math.pi / 2,
        angle_increment=math.pi / 180,
        range_min=0.02,
        range_max=5.6,
    )
    assert LidarGeometry.from_laser_scan(**fields).n_beams == 181


def test_inconsistent_laser_scan_is_refused_with_the_numbers():
    msg = SimpleNamespace(
        angle_min=-1.0, angle_max=1.0, angle_increment=0.01, range_min=0.1, range_max=5.0, ranges=[1.0] * 150
    )
    with pytest.raises(ValueError, match=r"inconsistent LaserScan: 150 beams .* angle_max=1\.0"):
        LidarGeometry.from_laser_scan(msg)


@pytest.mark.parametrize(
    "kw, key",
    [
        (dict(n_beams=0), "n_beams"),
        (dict(angle_increment=0.0), "angle_increment"),
        (dict(range_min=5.0, range_max=5.0), "range_max"),
        (dict(range_min=-1.0), "range_min"),
        (dict(n_beams=2000), "more than 360"),
    ],
)
def test_impossible_geometry_names_the_field(kw, key):
    with pytest.raises(ValueError, match=key):
        LidarGeometry(**kw)


def test_caster_matches_brute_force_to_1e9_with_the_same_misses():
    rng = np.random.default_rng(7)
    compared = 0
    for ellipse in random_ellipses(rng, 60):
        fast = ray_ellipse_range(G.angles, ellipse)
        ref, grazing = brute_force_ranges(G.angles, ellipse)
        sure = ~grazing
        assert np.array_equal(np.isnan(fast[sure]), np.isnan(ref[sure])), ellipse
        both = sure & np.isfinite(ref)
        assert np.max(np.abs(fast[both] - ref[both]), initial=0.0) < 1e-9, ellipse
        compared += both.sum()
    assert compared > 2000  # the check saw many hits, not just misses


def test_enclosing_ellipse_is_seen_from_inside():
    room = np.array([0.5, -0.3, 0.4, 6.0, 3.0])
    fast = ray_ellipse_range(G.angles, room)
    ref, _ = brute_force_ranges(G.angles, room)
    assert np.isfinite(fast).all()
    assert np.max(np.abs(fast - ref)) < 1e-9
    circle = G.cast(np.array([[0.0, 0.0, 0.0, 3.0, 3.0]]))
    assert np.allclose(circle, 3.0, atol=1e-12)


def test_ellipse_touching_the_sensor():
    # a unit circle through the origin: rays into it cross the far side at 2 cos(a), others miss
    touching = np.array([1.0, 0.0, 0.3, 1.0, 1.0])
    r = ray_ellipse_range(G.angles, touching)
    into = np.abs(G.angles) < math.pi / 2 - 1e-6
    assert np.allclose(r[into], 2 * np.cos(G.angles[into]), atol=1e-9)
    assert np.all(
        np.isnan(r[np.abs(G.angles) > math.pi / 2 + 1e-6]) | (r[np.abs(G.angles) > math.pi / 2 + 1e-6] < 1e-9)
    )


def test_tangent_ray_hits_at_the_tangent_point():
    # circle of radius 0.3 centred 0.3 m left of the x axis at 5 m: beam 540 (0 deg) grazes (5, 0)
    circle = np.array([5.0, 0.3, 0.0, 0.3, 0.3])
    r = G.cast(circle[None])
    assert r[540] == pytest.approx(5.0, abs=1e-6)
    assert np.isnan(r[539])  # the beam just right of it passes beside
    assert np.isfinite(r[541])
    # and an ellipse whose vertex touches the ray, rotated: tangent at P3
    e = np.array([4.0, 0.0, 0.7, 0.5, 0.2])
    p3 = characteristic_points(e)[2]
    bearing = math.atan2(p3[1], p3[0])
    # the ray to P3 is not tangent in general: it must hit at or before P3
    assert ray_ellipse_range(bearing, e) <= math.hypot(*p3) + 1e-12


def test_range_window_limits_are_inclusive():
    # flat face of a wide ellipse perpendicular to beam 540 at exactly the limits
    for face in (G.range_max, G.range_min):
        e = np.array([face + 0.05, 0.0, 0.0, 0.05, 0.4])
        r = G.cast(e[None])
        assert r[540] == pytest.approx(face, abs=1e-12)
        e[0] += 1e-7 if face == G.range_max else -1e-7
        assert np.isnan(G.cast(e[None])[540])


def test_several_ellipses_occlude_each_other():
    near = np.array([2.0, 0.0, 0.0, 0.3, 0.2])
    far = np.array([4.0, 0.1, 0.5, 0.8, 0.5])
    both = G.cast(np.stack([near, far]))
    each = G.cast_each(np.stack([near, far]))
    assert np.allclose(both, np.fmin(each[0], each[1]), equal_nan=True)
    assert np.all(both[np.isfinite(each[0])] == each[0][np.isfinite(each[0])])  # near one in front
    assert np.isnan(G.cast(np.zeros((0, 5)))).all()


def test_angular_extent_bounds_the_hit_beams():
    rng = np.random.default_rng(3)
    for e in random_ellipses(rng, 200):
        lo, hi = angular_extent(e)
        r = ray_ellipse_range(np.linspace(-math.pi, math.pi, 20001), e)
        a = np.linspace(-math.pi, math.pi, 20001)
        if not np.isfinite(lo):
            assert implicit(np.zeros(2), e) < 0 or np.ptp(a[np.isfinite(r)]) > math.pi / 2
            continue
        rel = (a - (lo + hi) / 2 + math.pi) % (2 * math.pi) - math.pi
        half = (hi - lo) / 2
        assert np.isfinite(r[np.abs(rel) < half - 1e-6]).all()
        assert np.isnan(r[np.abs(rel) > half + 1e-6]).all()


def test_to_points_and_window():
    r = np.full(G.n_beams, np.nan)
    r[540], r[0], r[100] = 2.0, 0.05, np.inf
    w = G.apply_window(r)
    assert w[540] == 2.0 and np.isnan(w[0]) and np.isnan(w[100])
    p = G.to_points(w)
    assert np.allclose(p[540], [2.0, 0.0]) and np.isnan(p[0]).all()
