"""The system in the loop: scenarios simulated and mapped by the real SituationAwareness, the errors
inside stated bounds, and the id-switch bookkeeping (seconds each, the sensor_aware / direct fits)."""

from __future__ import annotations

import pytest

from ellipsemap.runtime import SituationAwareness
from ellipsemap.sim import load_scenario
from ellipsemap.sim.scenario import scenario_from_dict
from ellipsemap.sim.sitl import run, single_object_row


def sensor_aware():
    return SituationAwareness.with_classical("sensor_aware")


def test_paper_baseline_is_inside_the_papers_summary_bounds():
    """Table VI, psi = 45 deg, one lap (20 s): every MSE below the paper's summary bound
    (7e-4 m^2, 12 deg^2), one id, nothing lost."""
    row = single_object_row(run(load_scenario("table6/psi=45"), sensor_aware, duration=20.0))
    assert row["ids"] == [0] and row["frames_lost"] == 0
    for key in ("rx", "ry", "tx", "ty"):
        assert row["mse"][key] < 7e-4, (key, row["mse"][key])
        assert row["maae"][key] < 0.09, (key, row["maae"][key])
    assert row["mse"]["psi"] < 12.0 and row["maae"]["psi"] < 11.0


def test_orientation_singularity_at_90_deg_is_gone():
    """The paper's psi MaAE at +-90 deg is 89.9 deg; the map keeps the quaternion through the
    detector's +-90 deg wrap: < 15 deg, one id."""
    row = single_object_row(run(load_scenario("table6/psi=90"), sensor_aware, duration=20.0))
    assert row["ids"] == [0]
    assert row["maae"]["psi"] < 15.0


def orbit(period: float, duration: float):
    """One ellipse circling the sensor at 3 m: a quarter of each lap in the 90 deg blind zone."""
    return scenario_from_dict(
        {
            "duration": duration,
            "rate_hz": 20.0,
            "noise_sd": 0.01,
            "robot": {"trajectory": {"type": "static", "position": [0.0, 0.0]}, "yaw_deg": 0.0, "z": 1.0},
            "objects": [{"id": 0, "name": "e", "rx": 0.3, "ratio": 1.5, "psi_deg": 0.0, "trajectory": 1}],
            "trajectories": {
                1: {
                    "type": "circle",
                    "centre": [0.0, 0.0],
                    "radius": 3.0,
                    "period": period,
                    "phase_deg": 0.0,
                    "orientation": "fixed",
                }
            },
        },
        "orbit",
    )


def test_switches_record_how_long_the_object_was_hidden():
    """Behind the sensor for a quarter lap (5 s of a 20 s lap): each lap the element is deleted
    while the object is unseen and a new id takes over; every switch says so."""
    r = run(orbit(20.0, 45.0), lambda: SituationAwareness.with_classical("direct"))
    assert len(r.switches) == 2
    for w in r.switches:
        assert w["old_deleted"] and w["hidden_s"] == pytest.approx(5.0 * 88 / 90, abs=0.5)
        assert w["new"] > w["old"]
    ids = r.traces[0].ids
    assert sorted(set(ids)) == [w["old"] for w in r.switches][:1] + [w["new"] for w in r.switches]


def test_an_object_always_in_view_has_no_switch():
    sc = load_scenario("table9/trajectory=2")
    r = run(sc, sensor_aware, duration=20.0)
    assert r.switches == [] and len(set(r.traces[0].ids)) == 1


def test_campaign_results_do_not_depend_on_the_workers(tmp_path):
    """Two worker processes give the rows and scene summaries of one in-order run, in the jobs'
    order (only the timing differs), and draw the figures they are asked for."""
    from ellipsemap.sim.campaign import DetectorSpec, Job, run_campaign

    spec = DetectorSpec("direct", classical={"min_hits": 5})
    jobs = [
        Job(spec, load_scenario("table6/psi=45"), scene=False, figure=str(tmp_path / "psi45.png")),
        Job(spec, load_scenario("table7/rx=0.1"), scene=False),
        Job(spec, load_scenario("multi"), scene=True, keep_frames=True),
    ]
    kw = dict(duration=3.0)
    finished = []
    serial = run_campaign(jobs, kw, workers=1)
    parallel = run_campaign(jobs, kw, workers=2, on_done=finished.append)
    assert sorted(serial) == sorted(parallel) == [0, 1, 2]
    assert len(finished) == 3 and finished[0].scene  # the long scene is started first
    for i in range(3):
        (a, fa), (b, fb) = serial[i], parallel[i]
        a, b = dict(a), dict(b)
        a.pop("ms_per_scan", None), b.pop("ms_per_scan", None)
        assert a == b, i
        assert len(fa) == len(fb)
    assert len(serial[2][1]) == 60 and serial[0][1] == []
    assert (tmp_path / "psi45.png").stat().st_size > 0
