"""The front end: range limiter, horizontal projection, segmentation."""

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from ellipsemap.geometry import rot3
from ellipsemap.perception import (
    AdaptiveBreakpointSegmenter,
    ArenaFilter,
    FrontEnd,
    FrontEndConfig,
    HorizontalProjection,
    RangeLimiter,
)
from ellipsemap.sensor import LidarGeometry, ray_ellipse_range

G = LidarGeometry()
REPO = Path(__file__).resolve().parents[1]


def test_range_limiter_turns_bad_ranges_into_misses():
    r = np.array([np.nan, np.inf, -np.inf, 0.0, -1.0, 0.05, 0.1, 5.0, 10.0, 10.01, 29.0])
    out = RangeLimiter(0.1, 10.0)(r)
    assert np.array_equal(np.isfinite(out), [0, 0, 0, 0, 0, 0, 1, 1, 1, 0, 0])


def test_level_projection_is_the_identity():
    scan = G.cast(np.array([[2.0, 0.5, 0.3, 0.4, 0.2]]))
    proj = HorizontalProjection(G)(scan, 0.0, 0.0)
    assert np.allclose(proj.ranges, scan, atol=1e-12, equal_nan=True) and proj.moved == 0


def test_projection_by_hand():
    roll, pitch = math.radians(5), math.radians(-4)
    scan = np.full(G.n_beams, np.nan)
    scan[900], scan[540] = 2.0, 3.0  # beam 900 at +90 deg, beam 540 at 0 deg
    level = HorizontalProjection(G)(scan, roll, 0.0).ranges
    assert level[900] == pytest.approx(2.0 * math.cos(roll))  # rolled: the beam at 90 deg dips
    assert level[540] == pytest.approx(3.0)  # the beam along the roll axis does not
    level = HorizontalProjection(G)(scan, 0.0, pitch).ranges
    assert level[540] == pytest.approx(3.0 * math.cos(pitch))


def test_projection_of_a_tilted_scan_of_a_vertical_cylinder_recovers_the_level_cut():
    cyl = np.array([3.0, 0.4, 0.7, 0.45, 0.2])  # an elliptical cylinder, axis vertical
    roll, pitch = math.radians(6), math.radians(4)
    tilt = rot3(roll, pitch, 0.0)
    d = np.stack([np.cos(G.angles), np.sin(G.angles), np.zeros(G.n_beams)], 1) @ tilt.T
    horiz = np.hypot(d[:, 0], d[:, 1])
    bearing = np.arctan2(d[:, 1], d[:, 0])
    tilted = ray_ellipse_range(bearing, cyl) / horiz  # 3D range along each tilted beam
    proj = HorizontalProjection(G)(tilted, roll, pitch)
    hit = np.isfinite(tilted)
    beam = np.rint((bearing[hit] - G.angle_min) / G.angle_increment).astype(int)
    assert np.allclose(proj.ranges[beam], ray_ellipse_range(bearing[hit], cyl), atol=1e-9)
    assert np.abs(bearing[hit] - G.angles[beam]).max() <= G.angle_increment / 2


def test_nearer_return_wins_a_shared_beam():
    p = np.full((G.n_beams, 3), np.nan)
    p[10] = [np.cos(G.angles[10]) * 4.0, np.sin(G.angles[10]) * 4.0, 0.0]
    p[11] = [np.cos(G.angles[10]) * 2.0, np.sin(G.angles[10]) * 2.0, 0.0]
    level, moved = HorizontalProjection(G).rebin(p, np.zeros(3))
    assert level[10] == pytest.approx(2.0) and np.isnan(level[11]) and moved == 1


def test_arena_filter_drops_walls_and_floor():
    pts = np.array([[1.0, 0.0, 1.0], [5.0, 0.0, 1.0], [1.0, 0.0, -0.1], [np.nan, 0, 0]])
    keep = ArenaFilter(x=(-4.0, 4.0), z=(0.0, 3.0)).keep(pts)
    assert keep.tolist() == [True, False, False, False]
    wall = np.array([[4.5, 0.0, 0.0, 0.02, 3.0]])  # a thin long wall at x = 4.5 m
    obj = np.array([[2.0, 1.0, 0.0, 0.3, 0.2]])
    scan = G.cast(np.concatenate([wall, obj]))
    fe = FrontEnd(G, FrontEndConfig(arena_x=(-4.0, 4.0), max_extent=10.0))
    res = fe(scan, (0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    assert len(res.segmentation.segments) == 1 and res.dropped["arena"] > 100


def scan_of(*ellipses, noise=0.0, seed=0):
    s = G.cast(np.array(ellipses))
    return s + np.random.default_rng(seed).normal(0, noise, s.shape) if noise else s


def test_segmentation_separates_objects_and_keeps_full_length_scans():
    a, b, c = [2.0, -1.0, 0.3, 0.4, 0.2], [3.0, 1.0, 0.0, 0.3, 0.3], [5.0, 0.0, 1.0, 0.5, 0.1]
    scan = scan_of(a, b, c, noise=0.01)
    seg = AdaptiveBreakpointSegmenter(G)(scan)
    assert len(seg.segments) == 3 and seg.scans.shape == (3, G.n_beams)
    for k, e in enumerate(sorted([a, b, c], key=lambda e: math.atan2(e[1], e[0]))):
        alone = np.isfinite(G.cast(np.array([e])))
        assert np.array_equal(np.isfinite(seg.scans[k]), alone)


NEAR_LEG, FAR_LEG = [3.0, 0.0, 0.0, 0.15, 0.15], [3.06, 0.31, 0.0, 0.15, 0.15]
GRAZING = [2.0, -1.0, 0.3, 0.4, 0.2]


def kept_beams(segmenter, scan):
    return np.isfinite(segmenter(scan).scans).any(0)


def test_a_tighter_breakpoint_angle_splits_objects_a_few_cm_apart_and_cuts_a_grazing_edge():
    """The trade of perception.lambda_deg without rejoining (docs/design.md): two 0.15 m circles
    side by side, 1 cm apart, the far one 6 cm deeper (two legs, one a step behind), are one
    cluster at 10 deg and two at 17.5; an ellipse keeps all its returns at 10 deg, and at 17.5
    loses the outermost one, seen at grazing incidence."""
    loose = AdaptiveBreakpointSegmenter(G, lambda_deg=10.0, lambda_join_deg=None)
    tight = AdaptiveBreakpointSegmenter(G, lambda_deg=17.5, lambda_join_deg=None)
    legs = scan_of(NEAR_LEG, FAR_LEG)
    assert len(loose(legs).segments) == 1 and len(tight(legs).segments) == 2
    hits = np.isfinite(G.cast(np.array([GRAZING])))
    scan = scan_of(GRAZING, noise=0.01)
    assert np.array_equal(kept_beams(loose, scan), hits) and kept_beams(tight, scan).sum() < hits.sum()


def test_a_fragment_cut_off_by_the_tight_angle_rejoins_across_the_join_angle():
    """Hysteresis: the default (20 deg, fragments rejoin across 8) splits the two legs and keeps
    the grazing edge; the legs, each far more than min_hits returns, never rejoin."""
    seg = AdaptiveBreakpointSegmenter(G)
    assert (seg.lambda_deg, seg.lambda_join_deg) == (20.0, 8.0)
    assert len(seg(scan_of(NEAR_LEG, FAR_LEG)).segments) == 2
    scan = scan_of(GRAZING, noise=0.01)
    assert not kept_beams(AdaptiveBreakpointSegmenter(G, lambda_deg=20.0, lambda_join_deg=None), scan).all(
        where=np.isfinite(scan)
    )
    assert np.array_equal(kept_beams(seg, scan), np.isfinite(scan))
    assert len(seg(scan).segments) == 1


def test_a_fragment_rejoins_only_across_a_gap_the_join_angle_passes():
    """Three returns one miss past an object's edge: 0.1 m deeper, the tight angle cuts them off
    and the join angle brings them back; 0.3 m deeper they are clutter at either angle (refused);
    a barrier beam (a near reading) in the miss keeps them apart whatever their depth."""
    obj = [2.0, 0.0, 0.0, 0.3, 0.3]
    edge = np.flatnonzero(np.isfinite(scan_of(obj)))[-1]

    def with_fragment(deeper):
        scan = scan_of(obj)
        scan[edge + 2 : edge + 5] = scan[edge] + deeper
        return scan

    tight = AdaptiveBreakpointSegmenter(G, lambda_deg=20.0, lambda_join_deg=None)
    joined = AdaptiveBreakpointSegmenter(G, lambda_deg=20.0, lambda_join_deg=8.0)
    assert tight(with_fragment(0.1)).segments[0].last == edge
    assert joined(with_fragment(0.1)).segments[0].last == edge + 4
    clutter = joined(with_fragment(0.3))
    assert clutter.segments[0].last == edge and clutter.refused["few_hits"] == 1
    barrier = np.zeros(G.n_beams, bool)
    barrier[edge + 1] = True
    assert joined(with_fragment(0.1), barrier).segments[0].last == edge


@pytest.mark.parametrize("lam, join", [(0.0, None), (90.0, None), (10.0, 12.0), (10.0, 0.0)])
def test_impossible_breakpoint_angles_are_refused_naming_the_setting(lam, join):
    with pytest.raises(ValueError, match="lambda"):
        AdaptiveBreakpointSegmenter(G, lambda_deg=lam, lambda_join_deg=join)


def test_adjacent_objects_at_different_depths_are_split():
    near, far = [2.0, 0.0, 0.0, 0.2, 0.2], [3.0, 0.45, 0.0, 0.3, 0.3]
    seg = AdaptiveBreakpointSegmenter(G)(scan_of(near, far))
    assert len(seg.segments) == 2


def test_a_missing_beam_inside_an_object_does_not_split_it():
    scan = scan_of([2.0, 0.0, 0.0, 0.3, 0.2])
    hits = np.flatnonzero(np.isfinite(scan))
    scan[hits[len(hits) // 2]] = np.nan
    assert len(AdaptiveBreakpointSegmenter(G)(scan).segments) == 1


@pytest.mark.parametrize("reading", [0.01, 0.0, -np.inf])
def test_a_reading_nearer_than_the_window_splits_a_cluster_that_a_miss_would_not(reading):
    """Two legs 0.12 m apart in depth with two beams between: as misses they are bridged (one
    cluster); as a Hokuyo's error codes (or REP 117's -inf) they are an edge (two clusters)."""
    scan = np.full(G.n_beams, np.inf)
    scan[500:508], scan[510:518] = 3.09, 2.97
    missing, coded = scan.copy(), scan.copy()
    missing[508:510], coded[508:510] = np.nan, reading
    front = FrontEnd(G, FrontEndConfig())
    assert len(front(missing, np.zeros(6)).segmentation.segments) == 1
    assert [(s.first, s.last) for s in front(coded, np.zeros(6)).segmentation.segments] == [
        (500, 507),
        (510, 517),
    ]
    bridged = FrontEnd(G, FrontEndConfig(near_breaks=False))
    assert len(bridged(coded, np.zeros(6)).segmentation.segments) == 1
    # a sensor mounted upside down mirrors its beams in the level scan: the barriers move with them
    flipped = FrontEnd(G, FrontEndConfig(), rot3(math.pi, 0.0, 0.0), np.zeros(3))
    mirror = G.n_beams - 1 - np.arange(G.n_beams)
    for scan, n in ((missing, 1), (coded, 2)):
        segments = flipped(scan[mirror], np.zeros(6)).segmentation.segments
        assert len(segments) == n


def test_resampling_keeps_a_too_close_reading_as_minus_inf():
    from ellipsemap.runtime.resample import Resampler

    source = LidarGeometry(
        n_beams=768, angle_increment=math.radians(360 / 1024), range_min=0.03, range_max=11.0
    )
    r = np.full(768, 2.0)
    r[100], r[200], r[300] = 0.01, np.nan, 12.0
    out = Resampler(source, G)(r)
    k = np.rint(
        (source.angle_min + np.array([100, 200, 300]) * source.angle_increment - G.angle_min)
        / G.angle_increment
    )
    near, miss, far = out[k.astype(int)]
    assert near == -np.inf and np.isnan(miss) and np.isnan(far)


def test_refusals_are_counted():
    wall = [4.0, 0.0, 0.0, 0.02, 2.5]
    tiny = [4.85, -8.4, 0.0, 0.05, 0.05]  # 2-3 beams at 9.7 m, -60 deg
    edge = [-1.5, 1.6, 0.0, 0.4, 0.3]  # at the +135 deg edge
    seg = AdaptiveBreakpointSegmenter(G)(scan_of(wall, tiny, edge))
    assert seg.refused["oversize"] == 1 and seg.refused["few_hits"] == 1 and seg.refused["fov_edge"] == 1
    assert len(seg.segments) == 0
    many = [[6.0 * math.cos(b), 6.0 * math.sin(b), 0.0, 0.15, 0.15] for b in np.linspace(-2, 2, 12)]
    seg = AdaptiveBreakpointSegmenter(G, max_segments=5)(scan_of(*many))
    assert len(seg.segments) == 5 and seg.refused["too_many"] == 7


def test_config_file_matches_the_defaults():
    cfg = yaml.safe_load((REPO / "conf/runtime/perception.yaml").read_text())
    assert FrontEndConfig.from_dict(cfg) == FrontEndConfig()
    with pytest.raises(ValueError, match="unknown perception setting"):
        FrontEndConfig.from_dict({"lamda_deg": 3})


def test_projection_with_a_turned_and_tilted_mount_gives_the_sensors_level_frame():
    from ellipsemap.geometry import ellipse_to_child

    mount_yaw, roll, pitch = 0.3, math.radians(-3), math.radians(5)
    R_SR = rot3(0.0, 0.0, mount_yaw)
    cyl_h = np.array([3.0, 1.4, 0.2, 0.4, 0.25])  # in the robot's level frame H
    tilt = rot3(roll, pitch, 0.0)
    d = np.stack([np.cos(G.angles), np.sin(G.angles), np.zeros(G.n_beams)], 1) @ (tilt @ R_SR).T
    horiz = np.hypot(d[:, 0], d[:, 1])
    bearing_h = np.arctan2(d[:, 1], d[:, 0])
    tilted = ray_ellipse_range(bearing_h, cyl_h) / horiz
    proj = HorizontalProjection(G, calib_rotation=R_SR)
    level = proj(tilted, roll, pitch).ranges
    assert proj.sensor_in_h(roll, pitch) == (0.0, 0.0, pytest.approx(mount_yaw))
    cyl_l = ellipse_to_child(cyl_h, (0.0, 0.0, mount_yaw))
    hit = np.isfinite(level)
    assert hit.sum() > 20
    # each level return lies on the cylinder's outline seen from L (within half a beam of bearing)
    pts = G.to_points(level)[hit]
    c, s = math.cos(cyl_l[2]), math.sin(cyl_l[2])
    local = (pts - cyl_l[:2]) @ np.array([[c, -s], [s, c]])
    assert np.abs((local[:, 0] / cyl_l[3]) ** 2 + (local[:, 1] / cyl_l[4]) ** 2 - 1).max() < 0.05
    flat = proj(G.cast(cyl_l[None]), 0.0, 0.0).ranges  # a level turned mount: identity
    assert np.allclose(flat, G.cast(cyl_l[None]), atol=1e-9, equal_nan=True)


def test_a_cluster_beside_a_nearer_one_is_flagged_occluded():
    near, far = [2.0, 0.0, 0.0, 0.2, 0.2], [4.0, 0.5, 0.0, 0.4, 0.3]  # near hides the far one's right part
    seg = AdaptiveBreakpointSegmenter(G)(scan_of(near, far))
    by_range = sorted(seg.segments, key=lambda s: s.range)
    assert [s.occluded for s in by_range] == [False, True]
    alone = AdaptiveBreakpointSegmenter(G)(scan_of(far))
    assert not alone.segments[0].occluded


def test_a_far_away_nearer_cluster_does_not_flag_occlusion():
    seg = AdaptiveBreakpointSegmenter(G)(scan_of([1.8, -3.0, 0.3, 0.25, 0.15], [3.0, 0.0, 0.7, 0.35, 0.17]))
    assert [s.occluded for s in seg.segments] == [False, False]
