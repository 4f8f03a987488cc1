"""SituationAwareness end to end: a scripted scene, bad input, configuration."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ellipsemap.geometry import wrap_half
from ellipsemap.runtime import SituationAwareness
from ellipsemap.sensor import LidarGeometry

G = LidarGeometry()
RATE = 20.0


def scene(t):
    """A (rx 0.35, ry 0.175) on a 1 m circle 4 m ahead, psi turning through 90 deg; B crossing in front."""
    w = 2 * math.pi / 20
    a = -math.pi + w * t
    A = [4 + math.cos(a), math.sin(a), math.radians(80 + t), 0.35, 0.175]
    vA = [-w * math.sin(a), w * math.cos(a)]
    B = [1.8, -3 + 0.6 * t, 0.3, 0.25, 0.15]
    return np.array([A, B]), np.array([vA, [0.0, 0.6]])


@pytest.fixture(scope="module")
def scripted_run():
    sa = SituationAwareness.with_classical("sensor_aware")
    rng = np.random.default_rng(0)
    stamps = np.arange(0, 20, 1 / RATE)
    record = []
    for t in stamps:
        truth, _ = scene(t)
        sa.process(t, G.cast(truth) + rng.normal(0, 0.01, G.n_beams), (0.0, 0.0, 0.0))
        record.append(sa.map(t))
    return sa, stamps, record


def track_of(k, stamps, record, after=1.0):
    """Per frame (t >= after) the confirmed element nearest to object k (within 0.3 m)."""
    rows = []
    for t, elements in zip(stamps, record):
        truth, vel = scene(t)
        near = [e for e in elements if e.confirmed and np.hypot(*(e.t - truth[k, :2])) < 0.3]
        if t >= after and near:
            e = min(near, key=lambda e: np.hypot(*(e.t - truth[k, :2])))
            rows.append((t, e, truth[k], vel[k]))
    return rows


@pytest.mark.parametrize("k", [0, 1])
def test_scripted_scene_keeps_one_id_and_recovers_each_object(scripted_run, k):
    sa, stamps, record = scripted_run
    rows = track_of(k, stamps, record)
    assert len(rows) > 0.9 * np.sum(stamps >= 1.0)  # mapped nearly all the time
    assert len({e.id for _, e, _, _ in rows}) == 1  # one id through the run
    pos = [np.hypot(*(e.t - x[:2])) for _, e, x, _ in rows]
    radii = [np.abs(e.r - x[3:]).max() for _, e, x, _ in rows]
    vel = [np.hypot(*(e.v - v)) for _, e, _, v in rows]
    psi = [abs(math.degrees(wrap_half(e.psi - x[2]))) for _, e, x, _ in rows]
    assert np.median(pos) < 0.03 and np.median(radii) < 0.02
    assert np.median(vel) < 0.1
    assert np.median(psi) < 5.0


def test_psi_stays_continuous_through_90_deg(scripted_run):
    _, stamps, record = scripted_run
    rows = track_of(0, stamps, record)
    psi = np.array([e.psi for _, e, _, _ in rows])
    truth = np.array([x[2] for _, _, x, _ in rows])
    assert truth.min() < math.pi / 2 < truth.max()  # the scene does cross 90 deg
    assert np.abs(np.degrees(wrap_half(np.diff(psi)))).max() < 10.0  # modulo pi: no jump
    assert np.ptp(psi) > math.pi / 2  # the canonical output did wrap


def test_stats_count_what_happened(scripted_run):
    sa, stamps, _ = scripted_run
    s = sa.stats()
    assert s["scans_processed"] == len(stamps)
    assert s["detections"] >= 1.9 * len(stamps)
    assert s["elements"] <= 3


def snapshot(sa):
    return [(e.id, tuple(e.t), tuple(e.r), e.psi) for e in sa.map()]


ranges_st = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=20),
    st.just("not a scan"),
    st.none(),
    st.lists(st.sampled_from([np.nan, np.inf, -np.inf, 0.0, -1.0, 3.0, 1e9]), min_size=1081, max_size=1081),
)
pose_st = st.one_of(
    st.none(),
    st.just("pose"),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=7),
)
stamp_st = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.none(), st.just("t"))


@pytest.fixture(scope="module")
def warm_map():
    sa = SituationAwareness.with_classical("direct")
    truth = np.array([[3.0, 0.5, 0.4, 0.4, 0.2], [2.0, -1.5, 0.0, 0.3, 0.3]])
    rng = np.random.default_rng(1)
    for k in range(10):
        sa.process(k * 0.05, G.cast(truth) + rng.normal(0, 0.01, G.n_beams), (0, 0, 0))
    return sa


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(stamp=stamp_st, ranges=ranges_st, pose=pose_st)
def test_bad_input_never_raises_and_a_skipped_scan_leaves_the_map_alone(warm_map, stamp, ranges, pose):
    before, skipped_before = (
        snapshot(warm_map),
        sum(v for k, v in warm_map.stats().items() if k.startswith("skipped")),
    )
    used = warm_map.process(stamp, ranges, pose)
    after = warm_map.stats()
    if not used:
        assert snapshot(warm_map) == before
        assert sum(v for k, v in after.items() if k.startswith("skipped")) == skipped_before + 1
    assert after.get("skipped_internal_error", 0) == 0


def test_each_kind_of_bad_input_is_counted_by_reason():
    sa = SituationAwareness.with_classical("direct")
    good = G.cast(np.array([[3.0, 0.5, 0.4, 0.4, 0.2]]))
    assert sa.process(1.0, good, (0, 0, 0))
    assert not sa.process(1.0, good, (0, 0, 0))  # duplicate
    assert not sa.process(0.5, good, (0, 0, 0))  # older
    assert not sa.process(math.nan, good, (0, 0, 0))
    assert not sa.process(2.0, good[:100], (0, 0, 0))  # wrong length
    assert not sa.process(2.1, good, (0, math.nan, 0))  # NaN pose
    assert not sa.process(2.2, good, None)  # no pose, none buffered
    bad = good.copy()
    bad[:10], bad[10:20], bad[20:30] = np.inf, -1.0, 0.0
    assert sa.process(1.3, bad, (0, 0, 0))  # bad beams are misses, the scan is used
    s = sa.stats()
    for reason in ("duplicate_stamp", "stale_stamp", "bad_stamp", "bad_scan", "bad_pose"):
        assert s[f"skipped_{reason}"] >= 1, reason
    assert s["skipped_bad_pose"] == 2 and s["beams_inf"] == 10 and s["beams_nonpositive"] == 20


def test_poses_may_come_separately_and_are_interpolated():
    sa = SituationAwareness.with_classical("direct")
    sa.add_pose(0.0, (0.0, 0.0, 0.0))
    sa.add_pose(0.1, (1.0, 0.0, 0.2))
    obj_world = np.array([4.0, 1.0, 0.3, 0.4, 0.2])
    from ellipsemap.geometry import ellipse_to_child

    pose = (0.5, 0.0, 0.1)  # the interpolated pose at 0.05
    scan = G.cast(ellipse_to_child(obj_world, pose)[None])
    assert sa.process(0.05, scan)
    (e,) = sa.map()
    assert np.allclose(e.t, obj_world[:2], atol=0.05)


def test_other_lidar_is_resampled_or_refused():
    other = LidarGeometry(
        angle_min=math.radians(-120), angle_increment=math.radians(0.36), n_beams=667, range_max=5.6
    )
    obj = np.array([[2.5, 0.3, 0.2, 0.4, 0.2]])
    scan = other.cast(obj)
    sa = SituationAwareness.with_classical("direct")
    z = sa.detect(scan, geometry=other)
    assert len(z) == 1 and np.hypot(*(z[0, :2] - obj[0, :2])) < 0.1
    strict = SituationAwareness.with_classical("direct", geometry_mismatch="refuse")
    assert not strict.process(0.0, scan, (0, 0, 0), geometry=other)
    assert strict.stats()["skipped_bad_scan"] == 1


def test_overrides_reach_their_section_and_typos_are_refused():
    sa = SituationAwareness.with_classical("direct", min_hits=7, gate_probability=0.99)
    assert sa.front_end.cfg.min_hits == 7 and sa.map_config.gate_probability == 0.99
    with pytest.raises(ValueError, match="is not a runtime setting"):
        SituationAwareness.with_classical("direct", min_hitz=7)
    assert SituationAwareness._config(None, {"log_severity": 1})["detector"]["log_severity"] == 1


def test_every_detector_setting_comes_from_the_yaml(tmp_path):
    """conf/runtime/detector.yaml is the one source of the detector's settings: a runtime config
    without one of them names it and its file before any model is loaded."""
    import yaml

    from ellipsemap.compose import conf_dir
    from ellipsemap.runtime.situation_awareness import DETECTOR_KEYS

    runtime = conf_dir() / "runtime"
    assert set(yaml.safe_load((runtime / "detector.yaml").read_text())) == DETECTOR_KEYS
    for f in runtime.glob("*.yaml"):
        (tmp_path / f.name).write_text(f.read_text())
    detector = yaml.safe_load((runtime / "detector.yaml").read_text())
    del detector["max_batch"]
    (tmp_path / "detector.yaml").write_text(yaml.safe_dump(detector))
    with pytest.raises(ValueError, match=r"detector\.max_batch missing: .*detector\.yaml"):
        SituationAwareness.from_model(tmp_path / "no_model.onnx", config_dir=tmp_path)
