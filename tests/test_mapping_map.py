"""The semantic map's loop: ids, psi through +-90 deg, turn rate, crossing, deletion, occlusion."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from ellipsemap.geometry import wrap_angle, wrap_half
from ellipsemap.mapping import Calibration, Element, MappingConfig, OcclusionTest, SemanticMap
from ellipsemap.mapping.element import fx, hx, make_state

YAML = Path(__file__).resolve().parents[1] / "conf" / "runtime" / "mapping.yaml"
DT = 0.05
ORIGIN = (0.0, 0.0, 0.0)  # a robot standing at the world origin
ANGLE_MIN, ANGLE_INC, N_BEAMS = np.deg2rad(-135.0), np.deg2rad(0.25), 1081


def detect(x_true, pose, calib, rng, sd):
    """What the detector reports for the true states (n, 9): sensor frame, psi modulo pi, noisy."""
    z = hx(np.atleast_2d(x_true), pose, calib)
    z = z + rng.normal(0.0, sd, z.shape)
    z[:, 2] = wrap_half(z[:, 2])
    return z


def ray_cast_circles(centres, radii):
    """Ranges (N_BEAMS,) of a sensor at the origin seeing circles (sensor frame); NaN: no return."""
    a = ANGLE_MIN + ANGLE_INC * np.arange(N_BEAMS)
    d = np.stack([np.cos(a), np.sin(a)], axis=1)
    ranges = np.full(N_BEAMS, np.inf)
    for c, r in zip(np.atleast_2d(centres), np.atleast_1d(radii)):
        b = d @ c
        disc = b**2 - c @ c + r**2
        hit = (disc >= 0) & (b > 0)
        ranges[hit] = np.minimum(ranges[hit], b[hit] - np.sqrt(disc[hit]))
    return np.where(np.isfinite(ranges), ranges, np.nan)


def test_config_defaults_equal_the_yaml():
    from_yaml = MappingConfig.from_yaml(YAML)
    assert from_yaml == MappingConfig()
    import yaml

    keys = set(yaml.safe_load(YAML.read_text()))
    assert keys == {f.name for f in dataclasses.fields(MappingConfig)}
    with pytest.raises(KeyError):
        MappingConfig.from_dict({"sigma_b": 1.0})
    assert SemanticMap(sigma_a=0.1).config.sigma_a == 0.1


def test_static_ellipse_keeps_one_confirmed_element():
    rng = np.random.default_rng(0)
    cfg = MappingConfig()
    x_true = make_state([3.0, 1.0], [0, 0], 0.5, 0.0, [0.4, 0.2])
    calib = Calibration.from_pose(0.1, 0.0, 0.2)
    m = SemanticMap(cfg)
    for k in range(60):
        pose = (0.02 * k, 0.0, 0.0, 0.01, -0.02, 0.01 * k)  # 6-DoF pose, x, y, yaw used
        r = m.step(
            k * DT, detect(x_true, pose, calib, rng, cfg.detection_sigma), robot_pose=pose, calib=calib
        )
        assert k == 0 or r.updated == [0]
        assert m.elements[0].confirmed == (k + 1 >= cfg.confirm_hits)
    (el,) = m.elements
    assert el.id == 0 and el.hits == 60
    assert np.linalg.norm(el.t - [3.0, 1.0]) < 0.05
    np.testing.assert_allclose(el.r, [0.4, 0.2], atol=0.03)
    assert abs(wrap_half(el.psi - 0.5)) < 0.1


def test_psi_crossing_90_deg_stays_continuous():
    """The detector jumps from +90 to -90 deg; the element's quaternion goes on through 90 deg."""
    rng = np.random.default_rng(1)
    cfg = MappingConfig()
    x_true = make_state([2.5, -0.5], [0, 0], np.pi / 2 - 0.25, 0.25, [0.4, 0.15])
    m = SemanticMap(cfg)
    headings, reported = [], []
    for k in range(80):  # psi goes 76 -> 132 deg
        z = detect(x_true, ORIGIN, None, rng, cfg.detection_sigma)
        reported.append(z[0, 2])
        m.step(k * DT, z, robot_pose=ORIGIN)
        assert len(m) == 1 and m.ids.tolist() == [0]
        headings.append(m.elements[0].heading)
        x_true = fx(x_true, DT)
    reported, headings = np.array(reported), np.array(headings)
    assert reported.max() > 1.4 and reported.min() < -1.4  # the detector did wrap
    assert np.all(np.abs(wrap_angle(np.diff(headings))) < 0.15)
    assert headings[-1] > np.pi / 2 + 0.1  # went on past +90 deg ...
    assert abs(wrap_angle(headings[-1] - (np.pi / 2 - 0.25 + 0.25 * 79 * DT))) < 0.15
    assert -np.pi / 2 <= m.elements[0].psi < np.pi / 2  # ... the output is canonical
    assert m.stats["matched_flipped"] > 0


@pytest.mark.parametrize("sigma_alpha", [MappingConfig().sigma_alpha, 0.05])
def test_rotating_ellipse_gets_its_turn_rate(sigma_alpha):
    rng = np.random.default_rng(2)
    cfg = MappingConfig(sigma_alpha=sigma_alpha)
    x_true = make_state([3.0, 1.0], [0, 0], 0.0, 0.8, [0.4, 0.15])
    m = SemanticMap(cfg)
    for k in range(120):  # 6 s: psi turns through 4.8 rad
        m.step(
            k * DT,
            detect(x_true, (0.5, 0.2, 0.3), None, rng, cfg.detection_sigma),
            robot_pose=(0.5, 0.2, 0.3),
        )
        assert m.ids.tolist() == [0]
        x_true = fx(x_true, DT)
    el = m.elements[0]
    assert abs(el.w - 0.8) < 4 * np.sqrt(el.var_w)
    if sigma_alpha < 0.1:
        assert abs(el.w - 0.8) < 0.05
    assert abs(wrap_half(el.heading - 0.8 * 119 * DT)) < 0.15


def test_moving_ellipse_gets_its_velocity():
    rng = np.random.default_rng(3)
    cfg = MappingConfig(sigma_a=0.05)
    x_true = make_state([1.0, 2.0], [0.6, -0.4], 0.3, 0.0, [0.3, 0.15])
    m = SemanticMap(cfg)
    for k in range(100):
        m.step(k * DT, detect(x_true, ORIGIN, None, rng, cfg.detection_sigma), robot_pose=ORIGIN)
        x_true = fx(x_true, DT)
    (el,) = m.elements
    assert np.linalg.norm(el.v - [0.6, -0.4]) < 0.05


def test_a_circle_keeps_one_element_though_its_orientation_is_noise():
    """A barrel: the detector's psi is anything (paper Table VIII); the psi noise model says so."""
    rng = np.random.default_rng(7)
    cfg = MappingConfig()
    m = SemanticMap(cfg)
    for k in range(60):
        z = np.array([[2.0, 1.0, rng.uniform(-np.pi / 2, np.pi / 2), 0.3, 0.3]])
        z[0, [0, 1, 3, 4]] += rng.normal(0, 0.01, 4)
        z[0, 3:] = np.sort(z[0, 3:])[::-1]
        m.step(k * DT, z, robot_pose=ORIGIN)
    assert m.ids.tolist() == [0]
    assert np.linalg.norm(m.elements[0].t - [2.0, 1.0]) < 0.03


def test_two_crossing_elements_keep_their_ids():
    cfg = MappingConfig()
    for seed in range(3):
        rng = np.random.default_rng(10 + seed)
        # their paths cross; at t = 2 s they pass 0.4 m apart (two solid objects cannot be at the
        # same place): A heading up-right, B down-right; identical shapes
        x_true = np.stack(
            [
                make_state([-2.0, -1.0], [1.0, 0.5], 0.3, 0.0, [0.3, 0.15]),
                make_state([-2.4, 1.0], [1.0, -0.5], 0.3, 0.0, [0.3, 0.15]),
            ]
        )
        pose = (-1.0, -4.0, np.pi / 2)
        m = SemanticMap(cfg)
        for k in range(80):
            m.step(k * DT, detect(x_true, pose, None, rng, cfg.detection_sigma), robot_pose=pose)
            x_true = fx(x_true, DT)
        assert m.ids.tolist() == [0, 1], seed
        els = {e.id: e for e in m.elements}
        assert np.linalg.norm(els[0].t - x_true[0, :2]) < 0.1, seed
        assert np.linalg.norm(els[1].t - x_true[1, :2]) < 0.1, seed
        assert els[0].v[1] > 0.0 > els[1].v[1], seed


def test_deletion_after_the_timeout():
    rng = np.random.default_rng(4)
    cfg = MappingConfig()
    x_true = make_state([3.0, 0.0], [0, 0], 0.2, 0.0, [0.3, 0.15])
    m = SemanticMap(cfg)
    for k in range(20):
        m.step(k * DT, detect(x_true, ORIGIN, None, rng, cfg.detection_sigma), robot_pose=ORIGIN)
    last = 19 * DT
    k = 20
    while len(m):
        r = m.step(k * DT, np.zeros((0, 5)), robot_pose=ORIGIN)
        if len(m):
            assert k * DT - last <= cfg.max_age + 1e-9
        k += 1
    assert r.deleted == [0]
    assert (k - 1) * DT - last > cfg.max_age
    assert (k - 1) * DT - last <= cfg.max_age + DT + 1e-9  # at the first scan past the timeout


def test_tentative_element_goes_after_its_misses_and_ids_are_never_reused():
    cfg = MappingConfig()
    m = SemanticMap(cfg)
    m.step(0.0, [[2.0, 0.0, 0.1, 0.3, 0.1]], robot_pose=ORIGIN)  # a one-off: tentative
    for k in range(1, cfg.max_tentative_misses + 1):
        r = m.step(k * DT, np.zeros((0, 5)), robot_pose=ORIGIN)
    assert r.deleted == [0] and len(m) == 0
    r = m.step(1.0, [[2.0, 0.0, 0.1, 0.3, 0.1], [4.0, 1.0, 0.1, 0.3, 0.1]], robot_pose=ORIGIN)
    assert r.initiated == [1, 2]


def test_occluded_element_is_kept():
    rng = np.random.default_rng(5)
    cfg = MappingConfig()
    target = make_state([4.0, 0.0], [0, 0], 0.3, 0.0, [0.3, 0.15])
    occluder = np.array([2.0, 0.05, 0.0, 0.4, 0.4])  # a circle between sensor and target

    def run(aware):
        m = SemanticMap(cfg)
        for k in range(20):
            m.step(k * DT, detect(target, ORIGIN, None, rng, cfg.detection_sigma), robot_pose=ORIGIN)
        assert m.elements[0].confirmed
        for k in range(20, 60):  # 2 s behind the occluder
            scan = ray_cast_circles([occluder[:2], [4.0, 0.0]], [occluder[3], 0.3])
            test = OcclusionTest(scan, ANGLE_MIN, ANGLE_INC, cfg.occlusion_margin, cfg.occlusion_fraction)
            r = m.step(
                k * DT,
                occluder[None] + rng.normal(0, 0.01, (1, 5)),
                robot_pose=ORIGIN,
                occluded_fn=test.occluded if aware else None,
            )
            if aware and k > 20:
                assert r.occluded == [0]
        for k in range(60, 70):  # visible again
            z = detect(target, ORIGIN, None, rng, cfg.detection_sigma)
            r = m.step(k * DT, z, robot_pose=ORIGIN)
        return m, r

    m, r = run(aware=True)
    assert 0 in r.updated  # the same id again
    assert np.linalg.norm(m.element(0).t - [4.0, 0.0]) < 0.1
    m, r = run(aware=False)
    assert 0 not in m.ids  # deleted while hidden
    assert 0 not in r.updated


def test_occlusion_test_sees_nearer_returns_and_the_field_of_view():
    scan = ray_cast_circles([[2.0, 0.0]], [0.5])
    test = OcclusionTest(scan, ANGLE_MIN, ANGLE_INC, margin=0.1, min_fraction=0.5, range_max=10.0)
    z = np.array(
        [
            [4.0, 0.0, 0, 0.3, 0.1],  # behind the circle: occluded
            [1.0, 2.0, 0, 0.3, 0.1],  # beside it: visible
            [2.0, 0.0, 0, 0.5, 0.5],  # the circle itself: its own returns never block it
            [-3.0, 0.1, 0, 0.3, 0.1],  # behind the sensor (outside 270 deg): not seen
            [12.0, 0.0, 0, 0.3, 0.1],
        ]
    )  # beyond range_max
    assert test.occluded(z).tolist() == [True, False, False, True, True]


def test_predicted_does_not_change_the_filter_and_stale_scans_are_skipped():
    rng = np.random.default_rng(6)
    cfg = MappingConfig()
    x_true = make_state([2.0, 1.0], [0.5, 0.0], 0.2, 0.3, [0.3, 0.15])
    m = SemanticMap(cfg)
    for k in range(10):
        m.step(k * DT, detect(x_true, ORIGIN, None, rng, cfg.detection_sigma), robot_pose=ORIGIN)
        x_true = fx(x_true, DT)
    before = m.elements[0]
    ahead = m.predicted(m.time + 0.7)[0]
    expected = before.copy().predict(0.7, cfg)
    np.testing.assert_allclose(ahead.x, expected.x)
    np.testing.assert_allclose(ahead.P, expected.P)
    assert ahead.stamp == pytest.approx(m.time + 0.7)
    after = m.elements[0]
    np.testing.assert_array_equal(after.x, before.x)
    np.testing.assert_array_equal(after.P, before.P)
    z = detect(x_true, ORIGIN, None, rng, cfg.detection_sigma)
    r = m.step(m.time - 0.01, z, robot_pose=ORIGIN)
    assert m.stats["stale_scans"] == 1 and r.updated == [] and r.initiated == []
    np.testing.assert_array_equal(m.elements[0].x, before.x)
    assert isinstance(m.predicted(m.time)[0], Element)
    assert SemanticMap().predicted(1.0) == []
    with pytest.raises(TypeError):
        SemanticMap().step(0.0, np.zeros((0, 5)))  # the robot pose is required


def test_duplicate_elements_of_one_object_are_merged():
    from ellipsemap.mapping.lifecycle import DuplicateTest

    t = np.array([[0.0, 0.0], [0.05, 0.0], [1.0, 0.0], [1.0, 0.08]])
    gone = DuplicateTest(0.5).to_delete(t, np.array([0.3, 0.3, 0.2, 0.2]), np.array([10, 3, 5, 5]))
    assert gone.tolist() == [False, True, False, True]  # fewer hits goes; a tie: the younger
    assert not DuplicateTest(0.5).to_delete(t[[0, 2]], np.array([0.3, 0.2]), np.array([1, 1])).any()


@pytest.mark.parametrize("sigma", [0.0, 1.0])
def test_partial_views_keep_a_half_hidden_object_with_a_bounded_covariance(sigma):
    """An object seen only cut off (partial views) for 20 s: the centre-only update keeps its id and
    a bounded position covariance, and leaves its shape alone; without it (sigma 0) the coasting
    covariance grows past max_position_trace and the element is deleted."""
    rng = np.random.default_rng(7)
    cfg = MappingConfig(partial_position_sigma=sigma)
    x_true = make_state([4.0, 0.5], [0, 0], 0.3, 0.0, [0.4, 0.2])
    m = SemanticMap(cfg)
    for k in range(20):  # seen whole: confirmed
        m.step(k * DT, detect(x_true, ORIGIN, None, rng, cfg.detection_sigma), robot_pose=ORIGIN)
    assert m.elements[0].confirmed
    before = m.predicted(419 * DT)[0]  # where coasting alone would take it
    deleted_at = None
    for k in range(20, 420):  # then 20 s of partial views only
        z = detect(x_true, ORIGIN, None, rng, cfg.detection_sigma)
        z[0, 2] += 0.6  # a cut-off shape: psi and radii wrong
        z[0, 3:] *= 0.5
        r = m.step(k * DT, z, robot_pose=ORIGIN, partial=[True])
        assert r.initiated == []  # a partial view starts nothing
        if not len(m):
            deleted_at = k * DT
            break
    if sigma == 0.0:
        assert deleted_at is not None and deleted_at < 10.0
        return
    assert deleted_at is None and m.ids.tolist() == [before.id] and m.stats["partial_views"] == 400
    el = m.elements[0]
    assert np.trace(el.P[:2, :2]) < 2 * sigma**2  # bounded, far below max_position_trace
    assert np.linalg.norm(el.t - [4.0, 0.5]) < 0.1
    assert abs(wrap_half(el.psi - before.psi)) < 0.02  # the cut-off shape did not pull psi ...
    np.testing.assert_allclose(el.r, before.r, atol=0.02)  # ... nor the radii


def _confirmed_map(x_true, cfg, rng, scans=20):
    m = SemanticMap(cfg)
    for k in range(scans):
        m.step(k * DT, detect(x_true, ORIGIN, None, rng, cfg.detection_sigma), robot_pose=ORIGIN)
    assert len(m) == 1 and m.elements[0].confirmed
    return m


@pytest.mark.parametrize("clearance", [0.0, 1.0])
def test_a_detection_centred_inside_an_element_starts_no_duplicate(clearance):
    """A bad detection of a tracked object (centre 13 cm off in depth, outside the gate of a 1 cm
    detector) starts no element when it lies inside the element (solid objects do not overlap:
    here inside its 0.15 m minor radius); with the clearance off (0) it starts a duplicate, the
    id-stealing that shows in the sitl scenes. The manoeuvre re-gate is off: it would take such
    a view as the object turning (it does not try views inside an element, so with the clearance on
    it changes nothing here)."""
    rng = np.random.default_rng(3)
    cfg = MappingConfig(
        initiation_clearance=clearance, detection_sigma=(0.01, 0.01, 0.05, 0.02, 0.02), manoeuvre_sigma_v=0.0
    )
    x_true = make_state([7.0, 0.5], [0, 0], 1.4, 0.0, [0.25, 0.15])
    m = _confirmed_map(x_true, cfg, rng)
    z = detect(x_true, ORIGIN, None, rng, np.zeros(5))
    z[0, 0] -= 0.13  # 9 sd of tx: outside the gate
    r = m.step(20 * DT, z, robot_pose=ORIGIN)
    assert r.updated == []  # it did fail the gate
    if clearance == 0.0:
        assert len(r.initiated) == 1 and len(m) == 2
    else:
        assert r.initiated == [] and len(m) == 1 and m.stats["initiations_suppressed"] == 1
    far = detect(make_state([7.0, 1.5], [0, 0], 0.0, 0.0, [0.25, 0.15]), ORIGIN, None, rng, np.zeros(5))
    assert len(m.step(21 * DT, far, robot_pose=ORIGIN).initiated) == 1  # a new object 1 m away does


@pytest.mark.parametrize("reach", [4.0, 1e9])
def test_a_partial_view_out_of_reach_does_not_drag_the_element(reach):
    """A partial view 1.5 m from an element of major radius 0.25 m is another object's, cut off:
    out of reach (4 x 0.25 = 1 m) it leaves the element where it is; without the reach test the
    centre-only update pulls the element towards it, scan after scan."""
    rng = np.random.default_rng(5)
    cfg = MappingConfig(partial_reach=reach, reach_margin=np.inf)  # the partial views' own test alone
    x_true = make_state([6.0, 0.0], [0, 0], 1.4, 0.0, [0.25, 0.15])
    m = _confirmed_map(x_true, cfg, rng)
    m._P[0, :2, :2] = np.eye(2) * 1.0  # a long-coasting element: a wide gate
    other = detect(make_state([6.0, -1.5], [0, 0], 0.3, 0.0, [0.5, 0.2]), ORIGIN, None, rng, np.zeros(5))
    for k in range(20, 30):  # 0.5 s: well inside max_age
        m.step(k * DT, other, robot_pose=ORIGIN, partial=[True])
    moved = np.linalg.norm(m.elements[0].t - [6.0, 0.0])
    if reach == 4.0:
        assert moved < 0.05 and m.stats["partial_views_out_of_reach"] == 10 and m.stats["partial_views"] == 0
    else:
        assert moved > 0.3 and m.stats["partial_views_out_of_reach"] == 0 and m.stats["partial_views"] == 10


def test_reach_and_clearance_with_several_elements_and_detections():
    """Three elements, four detections: a full view (matched), a near partial view (explains its
    element), a far partial view (inside element 1's wide gate but 1.5 m away, out of its reach of
    4 x 0.3 m: matches none, starts none) and a
    bad full view centred inside the third element (outside its gate: starts no duplicate); the
    third element coasts as a miss, and a detection clear of every element still starts one."""
    rng = np.random.default_rng(11)
    cfg = MappingConfig()
    truths = [make_state(c, [0, 0], 0.3, 0.0, [0.3, 0.15]) for c in ([4.0, -2.0], [5.0, 0.0], [6.0, 3.0])]
    m = SemanticMap(cfg)
    for k in range(20):
        m.step(
            k * DT,
            np.concatenate([detect(x, ORIGIN, None, rng, cfg.detection_sigma) for x in truths]),
            robot_pose=ORIGIN,
        )
    ids = m.ids.tolist()
    assert len(ids) == 3 and all(e.confirmed for e in m.elements)
    z = np.concatenate([detect(x, ORIGIN, None, rng, np.zeros(5)) for x in truths])
    z[1, :2] += [0.05, 0.05]  # a partial view near element 1
    m._P[1, :2, :2] = np.eye(2) * 0.25  # element 1 has coasted: a wide gate
    far = detect(make_state([5.6, -1.4], [0, 0], 0.3, 0.0, [0.3, 0.15]), ORIGIN, None, rng, np.zeros(5))
    z[2, 0] -= 0.2  # element 2's object seen badly: 7 sd in depth
    z = np.concatenate([z, far])
    r = m.step(20 * DT, z, robot_pose=ORIGIN, partial=[False, True, False, True])
    assert r.updated == [ids[0]] and r.occluded == [ids[1]] and r.missed == [ids[2]]
    assert r.initiated == [] and len(m) == 3
    assert m.stats["partial_views_out_of_reach"] == 1 and m.stats["initiations_suppressed"] == 1
    new = detect(make_state([3.0, 2.5], [0, 0], 0.0, 0.0, [0.3, 0.15]), ORIGIN, None, rng, np.zeros(5))
    assert len(m.step(21 * DT, new, robot_pose=ORIGIN).initiated) == 1


def test_detection_noise_polar_and_per_range():
    """R in the polar frame: the centre's sd along the line of sight is the first entry whatever the
    bearing; a table per range is interpolated at the detection's range."""
    from ellipsemap.mapping.element import detection_noise

    cfg = MappingConfig(
        detection_sigma=[[0.02, 0.004, 0.3, 0.05, 0.02], [0.04, 0.01, 0.2, 0.03, 0.03]],
        detection_sigma_range=[2.0, 8.0],
        detection_frame="polar",
    )
    b = np.deg2rad([0.0, 30.0, 90.0, -120.0])
    z = np.column_stack([5.0 * np.cos(b), 5.0 * np.sin(b), np.zeros(4), np.full(4, 0.4), np.full(4, 0.2)])
    R = detection_noise(z, cfg)
    los = np.column_stack([np.cos(b), np.sin(b)])
    along = np.einsum("ki,kij,kj->k", los, R[:, :2, :2], los)
    across = np.einsum(
        "ki,kij,kj->k", los @ np.array([[0, 1], [-1, 0]]), R[:, :2, :2], los @ np.array([[0, 1], [-1, 0]])
    )
    np.testing.assert_allclose(np.sqrt(along), 0.03)  # halfway between 2 m and 8 m
    np.testing.assert_allclose(np.sqrt(across), 0.007)
    np.testing.assert_allclose(np.sqrt(R[:, 3, 3]), 0.04)
    near = detection_noise(np.array([[1.0, 0.0, 0.0, 0.4, 0.2]]), cfg)  # below the table: its first row
    np.testing.assert_allclose(np.sqrt(near[0, 0, 0]), 0.02)
    sensor = detection_noise(z, MappingConfig(detection_sigma=[0.02, 0.004, 0.3, 0.05, 0.02]))
    np.testing.assert_allclose(np.sqrt(sensor[:, 0, 0]), 0.02)  # the sensor frame: tx whatever the bearing
    with pytest.raises(ValueError, match="one such row per"):
        MappingConfig(detection_sigma=[[0.02] * 5], detection_sigma_range=[2.0, 8.0])
    with pytest.raises(ValueError, match="detection_frame"):
        MappingConfig(detection_frame="cartesian")


@pytest.mark.parametrize("hidden", [0, 7])
@pytest.mark.parametrize("sigma_v", [1.0, 0.0])
def test_an_object_turning_back_keeps_its_id(sigma_v, hidden, max_gap=1.0):
    """A walker at 0.8 m/s turns back within one scan (the simulator's shuttle). Its constant-
    velocity prediction overshoots and the detections fall outside the gate, and outside the
    element's ellipse, so without the manoeuvre re-gate a new element takes the object; with it
    the element keeps the object and its velocity follows the turn. The same when the walker
    turns hidden (``hidden`` scans without a detection, 0.35 s: the sitl's far walker behind the
    barrel), when the prediction overshoots by ~0.5 m."""
    rng = np.random.default_rng(12)
    sd = np.array([0.01, 0.01, 0.02, 0.01, 0.01])
    R = np.diag(sd**2)
    cfg = MappingConfig(manoeuvre_sigma_v=sigma_v, manoeuvre_max_gap=max_gap)
    m = SemanticMap(cfg)
    pos, v = np.array([4.0, -1.0]), np.array([0.0, 0.8])
    for k in range(80):  # 4 s: 2 s out, then straight back
        if k == 40:
            v = -v
        pos = pos + v * DT
        z = detect(make_state(pos, v, 0.0, 0.0, [0.25, 0.15]), ORIGIN, None, rng, sd)
        m.step((k + 1) * DT, z[:0] if 40 <= k < 40 + hidden else z, R=R, robot_pose=ORIGIN)
        if k == 39:
            first = m.ids.tolist()
            assert len(first) == 1 and m.elements[0].v[1] > 0.7
    near = [e for e in m.elements if e.confirmed and np.linalg.norm(e.t - pos) < 0.1]
    assert len(near) == 1
    if sigma_v > 0:
        assert near[0].id == first[0] and m.stats["manoeuvres"] >= 1
        assert near[0].v[1] < -0.6  # the velocity turned with the object
    else:
        assert near[0].id != first[0] and m.stats["manoeuvres"] == 0


def test_output_is_the_canonical_view_of_every_element_predicted():
    """The stacked output (the runtime's map after every scan) against each element's state read
    by hand: radii swapped and psi turned by pi/2 where the filter's ry axis is the longer."""
    rng = np.random.default_rng(11)
    cfg = MappingConfig()
    t, psi, r = [[2.0, 1.0], [-1.0, 3.0], [4.0, -2.0]], [0.2, 1.4, -1.0], np.tile([0.4, 0.15], (3, 1))
    x_true = make_state(t, np.zeros((3, 2)), psi, np.zeros(3), r)
    m = SemanticMap(cfg)
    for k in range(8):
        m.step(k * DT, detect(x_true, ORIGIN, None, rng, cfg.detection_sigma), robot_pose=ORIGIN)
    assert len(m) == 3
    m._x[1, 7:9] = m._x[1, 7:9][::-1]  # a state the filter reaches by noise: its ry axis the longer
    m._P[:, 7, 7] *= 3.0  # the radii's variances apart, so that their order shows
    stamp = m.time + 0.3
    out = m.output(stamp)
    for i, e in enumerate(m.predicted(stamp)):
        swap = e.x[8] > e.x[7]
        assert swap == (i == 1)
        heading = 2.0 * np.arctan2(e.x[5], e.x[4]) + (np.pi / 2 if swap else 0.0)
        assert out["id"][i] == e.id and out["confirmed"][i] == e.confirmed
        assert out["psi"][i] == pytest.approx(wrap_half(heading))
        np.testing.assert_allclose(out["r"][i], np.sort(e.x[7:9])[::-1])
        np.testing.assert_allclose(out["t"][i], e.x[:2])
        np.testing.assert_allclose(out["v"][i], e.x[2:4])
        cov_r = e.P[6:8, 6:8][::-1, ::-1] if swap else e.P[6:8, 6:8]
        np.testing.assert_allclose(out["cov_r"][i], cov_r)
        np.testing.assert_allclose(out["cov_t"][i], e.P[:2, :2])
        np.testing.assert_allclose(out["cov_v"][i], e.P[2:4, 2:4])
        assert out["var_psi"][i] == e.P[4, 4] and out["var_w"][i] == e.P[5, 5]
        assert out["last_update"][i] == e.last_update
    before = m.elements  # back in time: extrapolated, as predicted() does
    for e, t, cov_t in zip(
        m.predicted(m.time - 0.2), m.output(m.time - 0.2)["t"], m.output(m.time - 0.2)["cov_t"]
    ):
        np.testing.assert_allclose(t, e.x[:2])
        np.testing.assert_allclose(cov_t, e.P[:2, :2])
    x, P = m._x.copy(), m._P.copy()
    for out_now in (m.output(), m.output(m.time), m.output(m.time + 0.1)):  # the caller's arrays
        for key in ("t", "v", "r", "cov_t", "cov_v", "cov_r", "psi", "w"):
            out_now[key][...] = np.nan
    np.testing.assert_array_equal(m._x, x)
    np.testing.assert_array_equal(m._P, P)
    assert [e.id for e in before] == m.output()["id"].tolist()
    now, at_time = m.output(), m.output(m.time)  # at the map's time nothing is predicted
    for e, t, v, cov_v in zip(m.predicted(m.time), at_time["t"], at_time["v"], at_time["cov_v"]):
        np.testing.assert_array_equal(t, e.x[:2])
        np.testing.assert_array_equal(v, e.x[2:4])
        np.testing.assert_array_equal(cov_v, e.P[2:4, 2:4])
    np.testing.assert_array_equal(now["t"], at_time["t"])
    assert len(SemanticMap().output(1.0)["id"]) == 0


@pytest.mark.parametrize("tau", [1.0, np.inf])
def test_a_walker_turning_back_unseen_is_kept_near_by_the_coast_decay(tau):
    """A walker at 0.6 m/s goes behind an obstacle (predictably occluded, no detection), turns
    back unseen after 2 s and comes out where it went in 4 s later: sitl's half-hidden walker.
    With the velocity decaying once it is unseen, the element stops near where it went in: it
    stays within 1 m of the walker all through and takes it again with its id. Coasting at
    constant velocity (tau = inf) it runs on to more than 2 m past the walker (alive all through:
    its wide gate then takes the walker too, here)."""
    rng = np.random.default_rng(14)
    sd = np.array([0.01, 0.01, 0.02, 0.01, 0.01])
    R = np.diag(sd**2)
    m = SemanticMap(MappingConfig(coast_decay_time=tau))
    pos, v = np.array([6.0, -1.0]), np.array([0.0, 0.6])
    hidden = lambda zhat: np.ones(len(zhat), bool)  # noqa: E731
    worst, k = 0.0, 0
    for k in range(200):  # 2 s seen, 4 s hidden (turning at 2 s), 4 s seen
        if k == 80:
            v = -v
        pos = pos + v * DT
        unseen = 40 <= k < 120
        z = detect(make_state(pos, v, 0.0, 0.0, [0.25, 0.15]), ORIGIN, None, rng, sd)
        m.step((k + 1) * DT, z[:0] if unseen else z, R=R, robot_pose=ORIGIN, occluded_fn=hidden)
        if k == 39:
            first = m.ids.tolist()
        if unseen:
            assert len(m) == 1  # kept while hidden, with either coast
            worst = max(worst, np.linalg.norm(m.elements[0].t - pos))
    near = [e for e in m.elements if e.confirmed and np.linalg.norm(e.t - pos) < 0.1]
    assert len(first) == 1 and len(near) == 1
    if np.isfinite(tau):
        assert worst < 1.0 and near[0].id == first[0]
    else:
        assert worst > 2.0


def test_partial_views_count_as_seen_for_the_coast_decay():
    """A walker seen only cut off for 2 s (partial views update its centre loosely) is not unseen:
    its velocity is kept, not decayed as an unseen element's is (to exp(-1.7) of it)."""
    rng = np.random.default_rng(15)
    cfg = MappingConfig()
    pos, v = np.array([5.0, -1.0]), np.array([0.0, 0.6])
    m = SemanticMap(cfg)
    for k in range(80):  # 2 s whole, then 2 s of partial views only
        pos = pos + v * DT
        z = detect(make_state(pos, v, 0.0, 0.0, [0.25, 0.15]), ORIGIN, None, rng, cfg.detection_sigma)
        m.step((k + 1) * DT, z, robot_pose=ORIGIN, partial=[k >= 40])
        if k == 39:
            before = m.elements[0].v[1]
    assert m.stats["partial_views"] == 40 and len(m) == 1
    assert before > 0.4 and m.elements[0].v[1] > 0.8 * before
