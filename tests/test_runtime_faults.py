"""What robots throw at the runtime: bad clocks, long gaps, dead sensors, overflow, threads,
wrong kinds, cards that do not vouch for their model, half-hidden objects. Each test fails on a
runtime that adopts a glitched stamp, associates before it deletes, trusts a card without a
hash, erases the map on a dead sensor, lets overflow through, races, or never maps an object
that stays partly hidden."""

import itertools
import json
import math
import sys
import threading

import numpy as np
import pytest
import yaml
from helpers.onnx_models import circles_model, tiny_model

from ellipsemap.runtime import SituationAwareness
from ellipsemap.runtime.detector import Detector, GeometryMismatch
from ellipsemap.sensor import LidarGeometry

G = LidarGeometry()
RATE = 20.0
A = [3.0, 0.5, 0.3, 0.3, 0.2]  # one static object


def scan(ellipses=(A,), rng=None):
    r = G.cast(np.asarray(ellipses, float).reshape(-1, 5))
    return r + (rng.normal(0, 0.01, G.n_beams) if rng is not None else 0.0)


def mapped(n=40, t0=0.0, **overrides):
    """A runtime that has confirmed A after ``n`` scans from ``t0``; returns (sa, next stamp)."""
    sa = SituationAwareness.with_classical("direct", **overrides)
    rng = np.random.default_rng(0)
    for k in range(n):
        assert sa.process(t0 + k / RATE, scan(rng=rng), (0.0, 0.0, 0.0))
    assert any(e.confirmed for e in sa.map())
    return sa, t0 + n / RATE


def skips(sa):
    return {k: v for k, v in sa.stats().items() if k.startswith("skipped_")}


# --- 1. the clock -------------------------------------------------------------------------------


@pytest.mark.parametrize("glitch", [1.7e18, 2.0 + 1000.0])
def test_a_glitched_stamp_is_refused_not_adopted(glitch):
    sa, t = mapped()
    assert not sa.process(glitch, scan(), (0, 0, 0))
    processed = sum(sa.process(t + k / RATE, scan(), (0, 0, 0)) for k in range(200))
    assert processed == 200  # the old runtime: 0 of 200
    s = sa.stats()
    assert s.get("skipped_bad_stamp", 0) + s.get("skipped_clock_glitch", 0) == 1
    assert s.get("skipped_stale_stamp", 0) == 0 and s.get("clock_resets", 0) == 0


def test_a_looped_bag_resets_the_map_and_goes_on():
    sa, t = mapped()
    old_ids = {e.id for e in sa.map()}
    before = sa.stats()["scans_processed"]
    results = [sa.process(k / RATE, scan(), (0, 0, 0)) for k in range(40)]  # time back to 0
    assert results[:4] == [False] * 4 and all(results[4:])  # held until the line is confirmed ...
    assert sa.stats()["scans_processed"] - before == 40  # ... then processed: none lost
    assert sa.stats()["clock_resets"] == 1 and "skipped_clock_glitch" not in sa.stats()
    ids = {e.id for e in sa.map() if e.confirmed}
    assert ids and not ids & old_ids  # mapped again, ids never reused


def test_time_back_can_be_refused_instead():
    sa, t = mapped(clock_backward="refuse")
    assert not any(sa.process(k / RATE, scan(), (0, 0, 0)) for k in range(10))
    assert sa.stats()["skipped_stale_stamp"] == 10 and "clock_resets" not in sa.stats()


def test_an_out_of_order_scan_is_stale_not_a_reset():
    sa, t = mapped()
    assert not sa.process(t - 0.5, scan(), (0, 0, 0))
    assert sa.stats()["skipped_stale_stamp"] == 1 and "clock_resets" not in sa.stats()


def test_a_real_forward_jump_is_adopted_after_confirm_scans():
    sa, t = mapped(clock_confirm_scans=5)
    jump = t + 3600.0
    before = sa.stats()["scans_processed"]
    results = [sa.process(jump + k / RATE, scan(), (0, 0, 0)) for k in range(10)]
    assert results[:4] == [False] * 4 and all(results[4:])  # four held, then the new time line
    assert sa.stats()["scans_processed"] - before == 10  # the held four processed on confirmation
    assert "skipped_clock_glitch" not in sa.stats() and sa.stats()["clock_resets"] == 1


# --- 2. deletion before association -------------------------------------------------------------


def test_after_a_long_gap_an_old_id_is_not_handed_to_another_object():
    sa, t = mapped(n=40)
    old = {e.id for e in sa.map() if e.confirmed}
    other = [3.2, 7.0, 1.0, 0.45, 0.1]  # another shape, 6.5 m away
    # a 20 s gap: its first scans are held until the clock confirms the gap, then processed
    results = [sa.process(t + 20.0 + k / RATE, scan([other]), (0, 0, 0)) for k in range(5)]
    assert results[-1] and "clock_resets" not in sa.stats()  # within clock_max_forward_jump
    assert not {e.id for e in sa.map()} & old
    assert sa.stats()["map_expired"] >= 1 and sa.stats()["clock_gaps"] == 1


# --- 3, 4. the model card -----------------------------------------------------------------------


def test_a_good_card_loads(tmp_path):
    path, _ = tiny_model(tmp_path)
    det = Detector.from_onnx(path)
    assert det.detect(np.full((2, G.n_beams), np.nan)).shape == (2, 5)


@pytest.mark.parametrize("sha", [None, "", "absent"])
def test_a_card_without_the_sha256_is_refused(tmp_path, sha):
    path, card = tiny_model(tmp_path)
    if sha == "absent":
        del card["sha256"]
    else:
        card["sha256"] = sha
    path.with_suffix(".json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match="no sha256") as info:
        Detector.from_onnx(path)
    assert str(path) in str(info.value)


def test_a_card_of_another_geometry_is_refused(tmp_path):
    path, card = tiny_model(tmp_path)
    card["sensor"] = {**card["sensor"], "n_beams": 720}
    path.with_suffix(".json").write_text(json.dumps(card))
    with pytest.raises(GeometryMismatch, match="720 beams") as info:
        Detector.from_onnx(path)
    assert str(path) in str(info.value)


def world_scan(objects, yaw, rng):
    """A scan of world ellipses ``objects`` from the origin, the robot turned to ``yaw``."""
    c, s_ = math.cos(yaw), math.sin(yaw)
    z = [[c * o[0] + s_ * o[1], -s_ * o[0] + c * o[1], o[2] - yaw, o[3], o[4]] for o in objects]
    return G.cast(np.asarray(z, float).reshape(-1, 5)) + rng.normal(0, 0.01, G.n_beams)


def out_of_view_then(unseen, other, yaw=math.pi, **overrides):
    """A mapped, then ``unseen`` s out of view (the robot turned away), then ``other`` (world)
    seen for 5 scans with the robot turned to ``yaw``: the ids on ``other``, A's confirmed ids
    before, the runtime."""
    sa = SituationAwareness.with_classical("direct", **overrides)
    rng = np.random.default_rng(0)
    t = 0.0
    for _ in range(40):
        sa.process(t, world_scan([A], 0.0, rng), (0, 0, 0.0))
        t += 1 / RATE
    before = {e.id for e in sa.map() if e.confirmed}
    for _ in range(int(unseen * RATE)):
        sa.process(t, np.full(G.n_beams, np.nan), (0, 0, math.pi))  # A behind the sensor
        t += 1 / RATE
    for _ in range(5):
        sa.process(t, world_scan([other], yaw, rng), (0, 0, yaw))
        t += 1 / RATE
    on_other = {e.id for e in sa.map() if np.hypot(*(e.t - np.asarray(other[:2]))) < 0.5}
    return on_other, before, sa


@pytest.mark.parametrize(
    "unseen, away, overrides", [(3.0, 7.0, {}), (3.5, 8.0, {}), (3.5, 6.0, {"reach_speed": 1.0})]
)
def test_an_element_long_out_of_view_gives_its_id_to_no_far_object(unseen, away, overrides):
    """Its gate grows while it is unseen (the old runtime handed A's id to another object of its
    size 7 m away after 3 s): it takes only what its object could have reached."""
    other = [A[0] - away, A[1], A[2], A[3], A[4]]
    on_other, before, sa = out_of_view_then(unseen, other, **overrides)
    assert on_other and not on_other & before
    assert sa.stats()["map_beyond_reach"] >= 1


def test_an_element_out_of_view_keeps_its_id_when_seen_again_where_it_was():
    on_a, before, sa = out_of_view_then(3.5, A, yaw=0.0)  # the robot turns back to A
    assert on_a == before and before


# --- 5. a dead sensor ---------------------------------------------------------------------------


@pytest.mark.parametrize("dead", [0.0, -1.0, 1e308, -math.inf])
def test_a_dead_sensor_leaves_the_map_as_it_was(dead):
    sa, t = mapped()
    before = [(e.id, e.confirmed) for e in sa.map()]
    for k in range(40):  # 2 s: the old runtime emptied the map in 21 scans
        assert not sa.process(t + k / RATE, np.full(G.n_beams, dead), (0, 0, 0))
    assert [(e.id, e.confirmed) for e in sa.map()] == before
    assert skips(sa) == {"skipped_no_valid_beams": 40}


@pytest.mark.parametrize("near", [0.02, 5e-324])
@pytest.mark.parametrize("path", ["per_segment", "one_pass"])
def test_a_covered_sensor_leaves_the_map_as_it_was(near, path, tmp_path):
    """Every beam nearer than perception.range_min: a covered or dirty window, not a view of
    nothing (the old runtime read it as all misses and deleted every element in 1 s)."""
    if path == "one_pass":
        sa = SituationAwareness.from_model(circles_model(tmp_path, radius=0.3))
        rng = np.random.default_rng(0)
        circle = [3.0, 0.5, 0.0, 0.3, 0.3]
        for k in range(40):
            sa.process(k / RATE, scan([circle], rng), (0.0, 0.0, 0.0))
        t = 40 / RATE
    else:
        sa, t = mapped()
    before = [(e.id, e.confirmed) for e in sa.map()]
    assert any(c for _, c in before)
    for k in range(60):  # 3 s
        assert not sa.process(t + k / RATE, np.full(G.n_beams, near), (0, 0, 0))
    assert [(e.id, e.confirmed) for e in sa.map()] == before
    assert skips(sa) == {"skipped_sensor_covered": 60}


def test_a_covered_sensor_of_another_geometry_is_refused_too():
    """Judged on the scan as it came: resampled onto the model's beams, the beams its sensor does
    not cover would be NaN, a miss, and the covered scan would pass as a view of nothing."""
    sa, t = mapped()
    half = LidarGeometry(angle_min=-math.pi / 2, angle_increment=math.radians(0.3516), n_beams=512)
    for k in range(20):
        assert not sa.process(t + k / RATE, np.full(half.n_beams, 0.05), (0, 0, 0), geometry=half)
    assert skips(sa) == {"skipped_sensor_covered": 20}


def test_a_partly_covered_sensor_hides_what_lies_behind_the_cover():
    """Half the window covered: the object behind the covered beams is hidden, not missed."""
    sa, t = mapped(n=40)
    ids = {e.id for e in sa.map() if e.confirmed}
    covered = scan()
    beams = np.arange(G.n_beams)
    bearing = np.arctan2(A[1], A[0])
    behind = np.abs(G.angle_min + beams * G.angle_increment - bearing) < 0.3
    covered[behind] = 0.03  # a smudge over the object's bearings
    for k in range(40):  # 2 s, past max_age
        assert sa.process(t + k / RATE, covered, (0, 0, 0))
    assert {e.id for e in sa.map() if e.confirmed} == ids
    assert sa.stats()["map_occluded"] >= 40


def test_a_scan_of_misses_is_a_view_of_nothing():
    sa, t = mapped()
    for k in range(40):
        assert sa.process(t + k / RATE, np.full(G.n_beams, np.nan), (0, 0, 0))
    assert not sa.map()  # nothing there for 2 s: deleted
    assert not skips(sa)


# --- 6, 10. overflow, kinds, shapes ---------------------------------------------------------------


@pytest.mark.parametrize(
    "stamp, reason",
    [
        (10**400, "bad_stamp"),
        (1e103, "bad_stamp"),
        (1.7e18, "bad_stamp"),
        (True, "bad_stamp"),
        (np.datetime64("2026-01-01"), "bad_stamp"),
        (1 + 2j, "bad_stamp"),
    ],
)
def test_stamps_beyond_reason_are_bad_stamps(stamp, reason):
    sa, _ = mapped(n=5)
    assert not sa.process(stamp, scan(), (0, 0, 0))
    assert skips(sa) == {f"skipped_{reason}": 1}


@pytest.mark.parametrize(
    "pose",
    [
        (10**400, 0, 0),
        (1e300, 0.0, 0.0),
        np.zeros((2, 3)),
        (0, 0, True),
        np.array([1 + 0j, 0, 0]),
        ("0", "0", "0"),
    ],
)
def test_poses_beyond_reason_are_bad_poses(pose):
    sa, t = mapped(n=5)
    assert not sa.process(t, scan(), pose)
    assert skips(sa) == {"skipped_bad_pose": 1}


@pytest.mark.parametrize(
    "ranges",
    [
        [10**400] * G.n_beams,
        np.full(G.n_beams, np.datetime64("2026-01-01")),
        np.full(G.n_beams, 3.0 + 0j),
        np.ones(G.n_beams, bool),
        np.full((2, G.n_beams), 3.0),
        ["3.0"] * G.n_beams,
    ],
)
def test_scans_of_the_wrong_kind_are_bad_scans(ranges):
    sa, t = mapped(n=5)
    assert not sa.process(t, ranges, (0, 0, 0))
    assert skips(sa) == {"skipped_bad_scan": 1}


def test_a_python_int_scan_in_range_is_fine():
    sa, t = mapped(n=5)
    assert sa.process(t, [int(v) if np.isfinite(v) else math.nan for v in scan()], (0, 0, 0))


@pytest.mark.parametrize("stamp", [math.nan, math.inf, -math.inf, 1e103, 10**400])
def test_map_refuses_a_stamp_it_cannot_predict_to(stamp):
    sa, t = mapped()
    with pytest.raises(ValueError, match="stamp"):
        sa.map(stamp)
    assert all(np.isfinite(e.t).all() and np.isfinite(e.cov_t).all() for e in sa.map(t + 1e6))


# --- 7. threads ---------------------------------------------------------------------------------


def test_two_threads_calling_process_and_map_leave_a_consistent_map():
    sa = SituationAwareness.with_classical("direct")
    rng = np.random.default_rng(0)
    # objects that jump about: elements are started and deleted all the time (the racy part)
    scans = [
        scan(
            np.column_stack(
                [
                    rng.uniform(1.5, 6, 4),
                    rng.uniform(-4, 4, 4),
                    rng.uniform(-1.5, 1.5, 4),
                    np.full(4, 0.3),
                    np.full(4, 0.2),
                ]
            ),
            rng,
        )
        for _ in range(8)
    ]
    errors = []
    clock = itertools.count()  # one sensor's stamps, taken by whichever callback runs

    def worker():
        try:
            for k in range(150):
                t = next(clock) / RATE
                sa.process(t, scans[k % 8], (0.0, 0.0, 0.0))
                sa.map(t + 0.01)
                sa.stats()
        except Exception as err:  # map() / stats() must not raise either
            errors.append(err)

    threads = [threading.Thread(target=worker) for _ in range(2)]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads often: a race shows within the run
    try:
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    finally:
        sys.setswitchinterval(interval)
    assert not errors
    m = sa.semantic_map
    lengths = {name: len(getattr(m, name)) for name in m._BOOK}
    assert len(set(lengths.values())) == 1, lengths
    assert sa.stats().get("skipped_internal_error", 0) == 0
    assert sa.stats()["scans_processed"] > 250  # a few may arrive out of order
    assert sa.process(sa.last_stamp + 0.05, scans[0], (0, 0, 0))  # and it goes on afterwards


# --- 9. the resampler cache -----------------------------------------------------------------------


def test_the_resampler_cache_stays_bounded():
    sa = SituationAwareness.with_classical("direct", resampler_cache=4)
    base = LidarGeometry(
        angle_min=math.radians(-120), angle_increment=math.radians(0.36), n_beams=667, range_max=5.6
    )
    rng = np.random.default_rng(0)
    for k in range(300):  # a driver whose angle_min jitters in its last bits
        g = LidarGeometry(
            angle_min=base.angle_min + rng.normal(0, 1e-12),
            angle_increment=base.angle_increment,
            n_beams=base.n_beams,
            range_max=base.range_max,
        )
        sa.process(k / RATE, np.full(g.n_beams, 3.0), (0, 0, 0), geometry=g)
    assert len(sa._resamplers) == 1
    for k in range(20):  # truly different geometries: the least recent go
        g = LidarGeometry(
            angle_min=base.angle_min + 0.01 * k,
            angle_increment=base.angle_increment,
            n_beams=base.n_beams,
            range_max=base.range_max,
        )
        sa.process(20 + k / RATE, np.full(g.n_beams, 3.0), (0, 0, 0), geometry=g)
    assert len(sa._resamplers) == 4
    assert sa.stats()["scans_processed"] == 320


# --- 11. a static object that stays partly hidden -------------------------------------------------


def half_hidden_run(seconds=6.0, **overrides):
    from ellipsemap.sim.scenario import load_scenario
    from ellipsemap.sim.simulate import Simulation

    sim = Simulation(load_scenario("half_hidden"), seed=0)
    sa = SituationAwareness.with_classical("sensor_aware", **overrides)
    frames = list(sim.frames(seconds))
    for f in frames:
        sa.process(f.stamp, f.ranges, f.robot_pose)
    return sa, {o.name: o for o in frames[-1].objects()}


@pytest.fixture(scope="module")
def half_hidden():
    return half_hidden_run()


@pytest.mark.parametrize("name", ["person_behind_barrel", "box_behind_pillar", "person_behind_crate"])
def test_an_object_that_stays_partly_hidden_is_mapped(half_hidden, name):
    sa, objects = half_hidden
    obj = objects[name]
    near = [e for e in sa.map() if e.confirmed and np.hypot(*(e.t - obj.t)) < 0.3]
    assert len(near) == 1, f"{name}: {[(e.id, e.t.round(2).tolist()) for e in sa.map()]}"
    assert sa.stats()["map_partial_initiations"] >= 3


def test_without_recurring_partial_views_it_is_not():
    sa, objects = half_hidden_run(seconds=3.0, partial_initiation_scans=0)
    obj = objects["person_behind_crate"]
    assert not [e for e in sa.map() if e.confirmed and np.hypot(*(e.t - obj.t)) < 0.3]


# --- 8. replay says so when nothing in the file was usable ----------------------------------------


def test_replay_exits_non_zero_when_no_scan_was_used(tmp_path, capsys):
    pytest.importorskip("rosbags")
    from ellipsemap.runtime.replay import carmen_geometry, replay_main, synth

    frames = synth.scans(
        [(0.1 * k, 0.0, 0.0) for k in range(10)], [[2.5, 0.5, 0.2, 0.3, 0.2]], geometry=carmen_geometry(180)
    )
    good = synth.write_carmen_log(tmp_path / "good.log", frames)
    assert replay_main([str(good), "--classical", "direct"]) == 0
    lines = []
    for line in good.read_text().splitlines():  # every FLASER pose (x y theta) infinite
        tok = line.split()
        if tok and tok[0] == "FLASER":
            n = int(tok[1])
            tok[2 + n : 5 + n] = ["inf", "inf", "inf"]
        lines.append(" ".join(tok))
    bad = tmp_path / "bad.log"
    bad.write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    assert replay_main([str(bad), "--classical", "direct"]) == 2
    err = capsys.readouterr().err
    assert "no scan of the 10 read could be used" in err and str(bad) in " ".join(err.split())


def test_replay_refuses_a_model_whose_card_is_of_another_geometry(tmp_path, capsys):
    pytest.importorskip("rosbags")
    from ellipsemap.runtime.replay import carmen_geometry, replay_main, synth

    path, card = tiny_model(tmp_path)
    card["sensor"] = {**card["sensor"], "n_beams": 720}
    path.with_suffix(".json").write_text(json.dumps(card))
    frames = synth.scans(
        [(0.1 * k, 0.0, 0.0) for k in range(5)], [[2.5, 0.5, 0.2, 0.3, 0.2]], geometry=carmen_geometry(180)
    )
    log = synth.write_carmen_log(tmp_path / "good.log", frames)
    assert replay_main([str(log), "--model", str(path)]) == 2
    assert "720 beams" in capsys.readouterr().err


def test_the_input_config_defaults_equal_the_yaml():
    from ellipsemap.compose import conf_dir
    from ellipsemap.runtime.config import InputConfig

    assert InputConfig.from_dict(
        yaml.safe_load((conf_dir() / "runtime" / "input.yaml").read_text())
    ) == InputConfig(calibration={k: 0.0 for k in ("x", "y", "z", "roll_deg", "pitch_deg", "yaw_deg")})
    with pytest.raises(ValueError, match="clock_backward"):
        SituationAwareness.with_classical("direct", clock_backward="ignore")
    with pytest.raises(KeyError, match="unknown input config keys"):
        InputConfig.from_dict({"max_stamp": 1.0})


def test_a_missing_runtime_config_is_an_error_naming_the_fix(tmp_path):
    """The code holds no runtime defaults: without the YAML the runtime says where it looked
    and how to point it at a config, instead of running on values nobody chose."""
    from ellipsemap.runtime.config import load_runtime_config

    with pytest.raises(FileNotFoundError, match="ELLIPSEMAP_CONF"):
        load_runtime_config(tmp_path / "absent")


@pytest.mark.parametrize(
    "override, named",
    [
        ({"sigma_a": "0.3"}, r"mapping\.sigma_a='0\.3' must be a number"),
        ({"sigma_a": "1e-3"}, r"'1e-3' is text; give the number itself"),
        ({"sigma_a": True}, r"mapping\.sigma_a=True must be a number"),
        ({"min_hits": True}, r"perception\.min_hits=True must be a whole number"),
        ({"providers": "CPUExecutionProvider"}, r"detector\.providers='CPUExecutionProvider' must be a list"),
        ({"confirm_hits": 2.5}, r"mapping\.confirm_hits=2\.5 must be a whole number"),
        ({"axis_swap": "yes"}, r"mapping\.axis_swap='yes' must be true or false"),
        ({"assignment_cost": "nearest"}, r"assignment_cost='nearest' must be one of"),
        ({"range_max": "10"}, r"perception\.range_max='10' must be a number"),
        ({"min_hits": 4.5}, r"perception\.min_hits=4\.5 must be a whole number"),
        ({"lambda_join_deg": "off"}, r"perception\.lambda_join_deg='off' must be a number or null"),
        ({"pose_max_age": "0.2"}, r"input\.pose_max_age='0\.2' must be a number"),
        ({"clock_confirm_scans": 3.7}, r"input\.clock_confirm_scans=3\.7 must be a whole number"),
        ({"threads": "2"}, r"detector\.threads='2' must be a whole number"),
        ({"max_batch": 0}, r"max_batch=0 >= 1"),
        ({"log_severity": 7}, r"detector\.log_severity=7 must lie in 0\.\.4"),
        ({"noise": "cards"}, r"detector\.noise='cards' must be card, card_polar, mapping"),
    ],
)
def test_a_setting_of_the_wrong_kind_is_refused_at_load_with_its_name(tmp_path, override, named):
    """A setting the runtime would choke on at every scan (a string where a number belongs, a
    fraction where a count does) stops it at load, naming the setting; the right kinds load."""
    path, _ = tiny_model(tmp_path)
    with pytest.raises(ValueError, match=named):
        SituationAwareness.from_model(path, **override)
    sa = SituationAwareness.from_model(path, sigma_a=1, min_hits=4.0, lambda_join_deg=None, threads=1)
    assert sa.map_config.sigma_a == 1.0 and isinstance(sa.map_config.sigma_a, float)
    assert sa.front_end.cfg.min_hits == 4 and isinstance(sa.front_end.cfg.min_hits, int)
    assert sa.process(0.0, scan(), (0.0, 0.0, 0.0)) and sa.stats()["scans_processed"] == 1
    assert SituationAwareness.from_model(path, providers=None).detector is not None  # none: the CPU


def test_the_map_output_keeps_the_tentative_elements_unless_asked_for_the_confirmed():
    """``map()`` lists every element with its status; ``confirmed_only`` drops the one just seen
    once (tentative), at the map's time and predicted ahead alike."""
    sa, t = mapped()
    B = [-2.0, 2.5, 0.0, 0.4, 0.25]
    assert sa.process(t, scan((A, B)), (0.0, 0.0, 0.0))
    for stamp in (None, t, t + 0.5):
        everything, confirmed = sa.map(stamp), sa.map(stamp, confirmed_only=True)
        assert len(everything) == 2 and [e.status for e in everything].count("tentative") == 1
        assert (
            len(confirmed) == 1 and confirmed[0].confirmed and confirmed[0].t == pytest.approx(A[:2], abs=0.1)
        )
