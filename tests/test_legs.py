"""The real-data leg benchmark: the labelled recordings, the matching, the legs' life, the stage."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import REPO, run_stage
from helpers.onnx_models import tiny_model

from ellipsemap.evaluation.labelled import LabelledScan, read_labelled
from ellipsemap.evaluation.legs import LegCriteria, link_legs, match, miss_causes, off_surface, score
from ellipsemap.runtime.frames import ScanFrame
from ellipsemap.sensor import LidarGeometry

pytest.importorskip("rosbags")

BAG = REPO / "data/real/labelled/legs_positive_1_extracted.bag"
TOPICS = ("/training_scan", "/leg_cluster_positions")
CRITERIA = LegCriteria(max_offset=0.12, radius_min=0.02, radius_max=0.15)


@pytest.fixture(scope="module")
def recording():
    return read_labelled(BAG, *TOPICS)


def _on_surface(scans) -> float:
    """Share of labels with a return of their scan within 3 cm (the README: about 1 cm)."""
    near = []
    for s in scans:
        g = s.frame.geometry
        pts = g.to_points(np.where(s.frame.ranges >= g.range_min, s.frame.ranges, np.nan))
        for leg in s.legs:
            near.append(np.nanmin(np.linalg.norm(pts - leg, axis=1)) <= 0.03)
    return float(np.mean(near))


def test_the_labelled_recording_reads_with_every_label_on_its_own_scan(recording):
    assert len(recording) == 197 and sum(len(s.legs) for s in recording) == 324
    assert recording[0].frame.geometry.n_beams == 768
    assert np.all(np.diff([s.frame.stamp for s in recording]) > 0)
    # a label goes with the scan after it: paired so, most marks lie on their scan's returns;
    # paired one scan off either way, the walking legs' marks do not
    later = [LabelledScan(a.frame, b.legs) for a, b in zip(recording[:-1], recording[1:])]
    earlier = [LabelledScan(b.frame, a.legs) for a, b in zip(recording[:-1], recording[1:])]
    assert _on_surface(recording) >= 0.85
    assert _on_surface(later) < 0.5 and _on_surface(earlier) < 0.5


def test_a_missing_topic_is_an_error_naming_the_topics_there():
    with pytest.raises(ValueError, match="/training_scan"):
        read_labelled(BAG, "/scan", TOPICS[1])


def test_match_is_one_to_one_and_needs_a_leg_sized_ellipse_near_the_label():
    legs = np.array([[2.0, 0.0], [2.0, 0.2]])
    near_both = np.array([[2.05, 0.1, 0.0, 0.07, 0.05]])
    assert sorted(match(legs, near_both, CRITERIA)) == [-1, 0]
    pair = np.array([[2.05, 0.19, 0.0, 0.07, 0.05], [2.05, 0.01, 0.0, 0.07, 0.05]])
    assert list(match(legs, pair, CRITERIA)) == [1, 0]  # each label its nearest: least total distance
    too_big = np.array([[2.05, 0.0, 0.0, 0.3, 0.1]])  # two legs seen as one
    too_far = np.array([[2.2, 0.0, 0.0, 0.07, 0.05]])
    assert list(match(legs[:1], too_big, CRITERIA)) == [-1]
    assert list(match(legs[:1], too_far, CRITERIA)) == [-1]
    assert list(match(legs[:0], pair, CRITERIA)) == [] and list(match(legs, pair[:0], CRITERIA)) == [-1, -1]


def test_each_missed_label_gets_the_first_cause_that_holds():
    legs = np.array([[2.0, 0.0], [2.0, 0.3], [2.0, 0.6], [2.0, 0.9], [2.0, 1.05], [5.0, 5.0]])
    points = np.array([[2.0, 0.0], [2.0, 0.3], [2.0, 0.6], [2.0, 0.9], [2.0, 1.09]])  # none near the last
    z = np.array(
        [
            [2.05, 0.0, 0.0, 0.07, 0.05],  # finds label 0
            [2.05, 0.6, 0.0, 0.3, 0.1],  # near label 2, too big
            [2.05, 0.95, 0.0, 0.07, 0.05],  # between labels 3 and 4: label 3 gets it, 4 is left without
        ]
    )
    found = match(legs, z, CRITERIA)
    assert list(found) == [0, -1, -1, 2, -1, -1]
    assert miss_causes(legs, z, found, points, CRITERIA) == [
        "no_detection",
        "not_leg_sized",
        "taken",
        "unseen",
    ]
    assert list(off_surface(legs, points, CRITERIA)) == [False] * 4 + [True, True]  # 4 cm and metres off


def _scan(stamp, legs):
    g = LidarGeometry()
    return LabelledScan(ScanFrame(stamp, np.full(g.n_beams, np.inf), g, None), np.array(legs, float))


def test_link_legs_follows_walking_legs_through_a_gap_and_starts_anew_after_a_jump_or_a_pause():
    scans = [_scan(0.1 * k, [[1 + 0.1 * k, 0.0], [1.0, 1.0 - 0.1 * k]]) for k in range(5)]
    scans.append(_scan(0.5, [[1.5, 0.0], [1.0, 0.2]]))  # the second leg jumps 0.4 m (> gate)
    scans.append(_scan(5.0, [[1.5, 0.0], [1.0, 0.2]]))  # a pause of 4.5 s
    ids = link_legs(scans, gate=0.3, max_gap=1.0)
    assert all(list(i) == [0, 1] for i in ids[:5])
    assert list(ids[5]) == [0, 2]
    assert set(ids[6]).isdisjoint({0, 1, 2})
    # a leg left unlabelled for a scan keeps its number when it comes back within the gate
    hidden = [
        _scan(0.0, [[1.0, 0.0], [2.0, 0.0]]),
        _scan(0.13, [[1.0, 0.0]]),
        _scan(0.27, [[1.0, 0.0], [2.1, 0.0]]),
    ]
    assert [list(i) for i in link_legs(hidden, gate=0.3, max_gap=1.0)] == [[0, 1], [0], [0, 1]]


def test_score_counts_what_the_runtime_detected_and_one_id_per_followed_leg(recording):
    from ellipsemap.runtime import SituationAwareness

    scans = recording[:30]
    leg_ids = link_legs(scans, 0.3, 1.0)
    s = score(SituationAwareness.with_classical("direct"), scans, CRITERIA, leg_ids)
    # an independent count: the same detector on each scan alone, no map
    reference = SituationAwareness.with_classical("direct")
    found = sum(
        int((match(x.legs, reference.detect(x.frame.ranges, geometry=x.frame.geometry), CRITERIA) >= 0).sum())
        for x in scans
    )
    assert s.found == found and s.labels == sum(len(x.legs) for x in scans) and s.scans == 30
    assert s.recall > 0.6  # the direct fit finds most legs
    assert len(s.ids_per_leg) == len({int(i) for ids in leg_ids for i in ids})
    summary = s.summary(min_leg_scans=5)
    assert summary["legs"] >= 1 and 1.0 <= summary["ids_per_leg_mean"] <= 3.0
    assert 0.0 < summary["depth_median"] < 0.12  # centres behind the marks on the legs' surface


def test_scans_held_after_a_gap_in_the_recording_are_scored_once_the_map_takes_them(recording):
    """The recording jumps several seconds between its labelled stretches: the scan clock holds
    the first scans after each jump until the new stretch is confirmed, and the score still counts
    every scan's detections (an independent count: each scan alone, no map)."""
    from ellipsemap.runtime import SituationAwareness

    sa = SituationAwareness.with_classical("direct")
    s = score(sa, recording, CRITERIA, link_legs(recording, 0.3, 1.0))
    assert sa.stats()["clock_gaps"] >= 1 and "clock_held" not in sa.stats()
    reference = SituationAwareness.with_classical("direct")
    found = sum(
        int((match(x.legs, reference.detect(x.frame.ranges, geometry=x.frame.geometry), CRITERIA) >= 0).sum())
        for x in recording
    )
    assert s.scans == len(recording) and s.found == found


def test_min_hits_4_lets_the_far_legs_of_the_coarser_lidar_through():
    """The recordings' LIDAR has 0.35 deg beams: some labelled far legs of the third recording are
    clusters of 4 of the model's beams once resampled, refused at the front end's 5 and kept at
    legs.resampled_runtime's 4."""
    from ellipsemap.runtime import SituationAwareness

    scans = read_labelled(REPO / "data/real/labelled/legs_positive_3_extracted.bag", *TOPICS)

    def legs_in_segments_of(min_hits):
        sa = SituationAwareness.with_classical("direct", min_hits=min_hits)
        assert sa.front_end.segmenter.min_hits == min_hits
        sizes = []
        for x in scans:
            front = sa.front_end(sa._scan(x.frame.ranges, x.frame.geometry), (0, 0, 0, 0, 0, 0))
            pts = sa.geometry.to_points(front.level)
            for seg in front.segmentation.segments:
                p = pts[seg.first : seg.last + 1]
                p = p[np.isfinite(p).all(axis=1)]
                near = (
                    np.linalg.norm(x.legs[:, None] - p[None], axis=2).min(axis=1) < 0.03
                    if len(x.legs)
                    else []
                )
                sizes += [seg.hits] * int(np.sum(near))
        return sizes

    five, four = legs_in_segments_of(5), legs_in_segments_of(4)
    assert min(five) >= 5 and four.count(4) >= 3  # labels on 4-beam clusters: refused before
    assert len(four) >= len(five) + four.count(4)


def test_the_legs_stage_writes_its_report_for_every_detector(tmp_path):
    model, _ = tiny_model(tmp_path)
    out = tmp_path / "out"
    run_stage(
        "ellipsemap.stages.legs",
        "profile=smoke",
        "legs.nets=[]",
        "legs.classical=[direct,sensor_aware]",
        f"legs.models={{tiny: {model}}}",
        "legs.max_scans=6",
        f"paths.metrics={out}",
        f"paths.reports={out}",
        f"paths.figures={out}",
    )
    results = json.loads((out / "legs.json").read_text())
    assert set(results) == {"tiny", "direct", "sensor_aware", "_meta"}
    for name in ("tiny", "direct", "sensor_aware"):
        assert set(results[name]["recordings"]) == {"legs_positive_1_extracted", "legs_positive_3_extracted"}
        assert results[name]["all"]["scans"] == 12
    assert results["tiny"]["all"]["found"] == 0  # a constant ellipse 3 m ahead finds no leg
    assert results["direct"]["all"]["found"] > 0
    table = (out / "legs.md").read_text()
    assert "| direct |" in table and "| tiny |" in table and "leg recall" in table
    # conf/legs' settings for the resampled detectors reach the report
    assert results["_meta"]["resampled_runtime_overrides"] == {"min_hits": 4} and "min_hits=4" in table
    assert (out / "legs.png").stat().st_size > 10_000


def test_the_resampled_settings_go_to_the_detectors_of_other_beams_only(tmp_path):
    """legs.resampled_runtime: a model of the UTM-30LX's beams and a classical fit configured for
    them get it on the recordings' 0.35 deg scans; a model of the recordings' own beams does not,
    until it is given scans of other beams."""
    from omegaconf import OmegaConf

    from ellipsemap.compose import compose_params
    from ellipsemap.stages.legs import detectors

    utm, _ = tiny_model(tmp_path, name="utm")
    own = read_labelled(BAG, *TOPICS)[0].frame.geometry
    native, card = tiny_model(tmp_path, n_beams=own.n_beams, name="native")
    card_path = native.with_suffix(".json")
    card = json.loads(card_path.read_text())
    card["sensor"] = own.as_dict()
    card_path.write_text(json.dumps(card))
    cfg = OmegaConf.create(
        compose_params(
            ["legs.nets=[]", "legs.classical=[direct]", f"legs.models={{utm: {utm}, native: {native}}}"]
        )
    )
    built = detectors(cfg)
    min_hits = {name: build(own).front_end.segmenter.min_hits for name, build in built.items()}
    assert min_hits == {"utm": 4, "direct": 4, "native": 5}
    # on a recording of the UTM-30LX's own beams, it is the 768-beam net whose scans are resampled
    utm_geometry = LidarGeometry()
    assert {name: build(utm_geometry).front_end.segmenter.min_hits for name, build in built.items()} == {
        "utm": 5,
        "direct": 5,
        "native": 4,
    }


def test_the_legs_stage_names_a_missing_model(tmp_path):
    proc = run_stage(
        "ellipsemap.stages.legs",
        "profile=smoke",
        f"paths.exports={tmp_path}",
        "legs.max_scans=2",
        check=False,
    )
    assert proc.returncode == 2 and "dvc repro export" in proc.stdout + proc.stderr


@pytest.mark.parametrize(
    "override, named",
    [
        ("legs.radius_min=0.2", "radius_min"),
        ("legs.recordings=[data/real/labelled/none.bag]", "none.bag"),
        ("+legs.scan_limit.ransca=3", "ransca"),
    ],
)
def test_an_impossible_legs_setting_is_a_clear_error(override, named):
    proc = run_stage("ellipsemap.stages.legs", "profile=smoke", "legs.nets=[]", override, check=False)
    assert proc.returncode == 2 and named in proc.stdout + proc.stderr, proc.stdout + proc.stderr
