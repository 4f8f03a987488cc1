"""Multi-object scenes: placement rules, labels against brute force, storage, determinism, config."""

import math

import numpy as np
import pytest
from conftest import REPO, run_stage
from hydra import compose, initialize_config_dir
from scipy.spatial import cKDTree

from ellipsemap.compose import ConfigError
from ellipsemap.data.distribution import EllipseDistribution
from ellipsemap.data.scene_build import SceneSpec, build, spec_from_config
from ellipsemap.data.scenes import (
    SceneConfig,
    SceneSet,
    _Pairs,
    label,
    label_scenes,
    offset_at_gap,
    place,
    read_scenes,
    synthesize_scenes,
)
from ellipsemap.sensor import LidarGeometry, ray_ellipse_range

G = LidarGeometry()
DIST = EllipseDistribution()
CFG = SceneConfig()


@pytest.fixture(scope="module")
def layout():
    """Noise-free scenes at the default config, with their float64 bodies."""
    lay = place(np.random.default_rng(3), 60, G, DIST, CFG)
    return lay, label(lay, G)


def outline(e, m=4000):
    """Dense points on an ellipse's outline."""
    t = np.linspace(0, 2 * np.pi, m, endpoint=False)
    x, y = e[3] * np.cos(t), e[4] * np.sin(t)
    c, s = math.cos(e[2]), math.sin(e[2])
    return np.stack([e[0] + c * x - s * y, e[1] + s * x + c * y], axis=1)


def inside_ellipse(points, e):
    c, s = math.cos(e[2]), math.sin(e[2])
    dx, dy = points[:, 0] - e[0], points[:, 1] - e[1]
    return ((c * dx + s * dy) / e[3]) ** 2 + ((c * dy - s * dx) / e[4]) ** 2 <= 1


def corners(box):
    """Box [x, y, angle, a, b] corners in order round it, with a rotation matrix."""
    x, y, angle, a, b = box
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    local = np.array([[a, b], [-a, b], [-a, -b], [a, -b]])
    return local @ rot.T + [x, y]


def segments_of(lay, k):
    """Every wall and box edge of scene k as [x0, y0, x1, y1], from the bodies."""
    out = []
    for x, y, angle, half, _ in lay.walls[k][np.isfinite(lay.walls[k, :, 0])]:
        d = half * np.array([math.cos(angle), math.sin(angle)])
        out.append([x - d[0], y - d[1], x + d[0], y + d[1]])
    for box in lay.boxes[k][np.isfinite(lay.boxes[k, :, 0])]:
        p = corners(box)
        out += [[*p[i], *p[(i + 1) % 4]] for i in range(4)]
    return out


def dense_segment(seg, m=1000):
    u = np.linspace(0, 1, m)[:, None]
    return np.array(seg[:2]) + u * (np.array(seg[2:]) - np.array(seg[:2]))


def point_segment_distance(points, seg):
    """Exact distance from each point to a segment: the projection clipped to its ends."""
    p0, p1 = np.array(seg[:2]), np.array(seg[2:])
    e = p1 - p0
    u = np.clip((points - p0) @ e / (e @ e), 0, 1)
    return np.hypot(*(points - p0 - u[:, None] * e).T)


def ellipses_of(lay, k):
    return lay.ellipses[k][np.isfinite(lay.ellipses[k, :, 0])]


def test_every_beam_returns_the_nearest_surface_as_a_brute_force_cast_says(layout):
    lay, scenes = layout
    angles = G.angles
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    for k in range(12):
        best = np.full(G.n_beams, np.inf)
        owner = np.full(G.n_beams, -1)
        for i, e in enumerate(ellipses_of(lay, k)):
            r = ray_ellipse_range(angles, e)
            nearer = np.isfinite(r) & (r < best)
            best[nearer], owner[nearer] = r[nearer], i
        for seg in segments_of(lay, k):
            p0, p1 = np.array(seg[:2]), np.array(seg[2:])
            # t d - u (p1 - p0) = p0, one 2x2 system per beam
            m = np.stack([d, np.broadcast_to(p0 - p1, d.shape)], axis=2)
            ok = np.abs(np.linalg.det(m)) > 1e-12
            tu = np.full((G.n_beams, 2), np.nan)
            tu[ok] = np.linalg.solve(m[ok], np.broadcast_to(p0, (ok.sum(), 2))[..., None])[..., 0]
            hit = ok & (tu[:, 0] > 0) & (tu[:, 1] >= 0) & (tu[:, 1] <= 1)
            nearer = hit & (tu[:, 0] < best)
            best[nearer], owner[nearer] = tu[nearer, 0], -1
        window = (best >= G.range_min) & (best <= G.range_max)
        np.testing.assert_allclose(scenes.ranges[k][window], best[window], rtol=0, atol=1e-9)
        assert np.isnan(scenes.ranges[k][~window]).all()
        assert (scenes.owner[k] == np.where(window, owner, -1)).all()
        assert (
            scenes.visible[k][: len(ellipses_of(lay, k))]
            == np.bincount(owner[window & (owner >= 0)], minlength=len(ellipses_of(lay, k)))
        ).all()
    assert (scenes.owner >= 0).any() and (scenes.ranges[scenes.owner < 0] > 0).any()  # both kinds seen


def test_ellipses_are_apart_in_view_and_clear_of_walls_and_boxes(layout):
    lay, _ = layout
    for k in range(len(lay.ellipses)):
        ells = ellipses_of(lay, k)
        rings = [outline(e, 1000) for e in ells]
        for i, e in enumerate(ells):
            bearing = np.arctan2(rings[i][:, 1], rings[i][:, 0])
            assert bearing.min() >= G.angle_min and bearing.max() <= G.angle_max
            dist = np.hypot(rings[i][:, 0], rings[i][:, 1])
            assert dist.min() >= G.range_min and dist.min() <= G.range_max
            for j in range(len(ells)):
                if j != i:
                    assert not inside_ellipse(rings[j], e).any(), (k, i, j)
                    assert not inside_ellipse(ells[j : j + 1, :2], e).any()
            for seg in segments_of(lay, k):
                assert not inside_ellipse(dense_segment(seg, 1000), e).any(), (k, i, seg)
        for box in lay.boxes[k][np.isfinite(lay.boxes[k, :, 0])]:
            p = corners(box)  # the sensor outside: a corner-to-corner cross product keeps its sign
            edge, to_sensor = np.roll(p, -1, axis=0) - p, -p
            cross = edge[:, 0] * to_sensor[:, 1] - edge[:, 1] * to_sensor[:, 0]
            assert not (all(c > 0 for c in cross) or all(c < 0 for c in cross))
            for e in ells:
                assert not inside_ellipse(p, e).any() and not inside_ellipse(np.array([box[:2]]), e).any()


def test_gap_labels_match_a_dense_polygon_distance_and_touching_pairs_exist(layout):
    lay, scenes = layout
    errors = []
    for k in range(30):
        ells = ellipses_of(lay, k)
        rings = [outline(e, 2000) for e in ells]
        trees = [cKDTree(r) for r in rings]
        segments = segments_of(lay, k)
        for i in range(len(ells)):
            near = [trees[j].query(rings[i])[0].min() for j in range(len(ells)) if j != i]
            near += [point_segment_distance(rings[i], s).min() for s in segments]
            if not near:
                assert scenes.gap[k, i] == np.inf
                continue
            errors.append(scenes.gap[k, i] - min(near))
    assert len(errors) > 100 and np.abs(errors).max() < 0.003
    placed = np.isfinite(scenes.objects[..., 0])
    assert np.isnan(scenes.gap[~placed]).all()
    touching = (scenes.gap[placed] < 0.05).mean()
    # without touching placements, neighbours that close are rare
    apart = label(place(np.random.default_rng(3), 60, G, DIST, SceneConfig(p_touch=0.0)), G)
    alone = (apart.gap[np.isfinite(apart.objects[..., 0])] < 0.05).mean()
    assert touching > 0.2 and touching > 4 * alone


def test_a_touching_placement_sits_at_the_gap_asked_for():
    circle = np.array([[0.0, 0.0, 0.0, 1.0, 1.0]])
    small = np.array([[0.0, 0.0, 0.3, 0.5, 0.5]])
    s = offset_at_gap(_Pairs(circle, small, True), np.array([0.7]), np.array([0.02]))
    assert s[0] == pytest.approx(1.52, abs=1e-6)
    box = np.array([[0.0, 0.0, 0.0, 0.4, 0.1]])  # half-sides 0.4 along x, 0.1 along y
    assert offset_at_gap(_Pairs(circle, box, False), np.array([0.0]), np.array([0.05]))[0] == pytest.approx(
        1.45, abs=1e-6
    )
    assert offset_at_gap(_Pairs(circle, box, False), np.array([np.pi / 2]), np.array([0.05]))[
        0
    ] == pytest.approx(1.15, abs=1e-6)


def test_hidden_is_zero_in_the_open_and_positive_behind_another():
    nan = [np.nan] * 5
    scenes = label_scenes(
        G,
        [[[3.0, 0.0, 0.0, 0.3, 0.3], [5.0, 0.0, 0.0, 0.8, 0.8], [0.0, 4.0, 0.0, 0.4, 0.2], nan]],
        walls=[[[2.0, -6.0, 6.0, -6.0]]],
    )
    hidden, visible = scenes.hidden[0], scenes.visible[0]
    assert hidden[0] == 0 and hidden[2] == 0 and visible[0] > 0
    assert 0 < hidden[1] < 1 and visible[1] > 0
    alone = np.isfinite(G.cast_each([[5.0, 0.0, 0.0, 0.8, 0.8]])[0]).sum()
    assert hidden[1] == pytest.approx(1 - visible[1] / alone)
    assert np.isnan(hidden[3]) and np.isnan(scenes.gap[0, 3])
    assert scenes.gap[0, 0] == pytest.approx(2.0 - 0.3 - 0.8, abs=1e-6)


def small_spec(n=300, shard=100, seed=0):
    return SceneSpec(
        geometry=G,
        distribution=DIST,
        scenes=CFG,
        n_scenes=n,
        split={"train": 0.8, "val": 0.1, "test": 0.1},
        noise_sd=0.01,
        shard_size=shard,
        seed=seed,
    )


def test_same_seed_same_files_for_any_worker_count_and_an_interrupted_build_resumes(tmp_path):
    spec = small_spec()
    one = build(spec, tmp_path / "one", workers=1)
    two = build(spec, tmp_path / "two", workers=2)
    assert one["checksum"] == two["checksum"]
    files = sorted(p.relative_to(tmp_path / "one") for p in (tmp_path / "one").glob("*/*.shard"))
    assert len(files) == 5
    for f in files:
        assert (tmp_path / "one" / f).read_bytes() == (tmp_path / "two" / f).read_bytes()
    (tmp_path / "one" / files[1]).unlink()
    again = build(spec, tmp_path / "one", workers=1)
    assert again["checksum"] == one["checksum"] and again["build"]["shards_resumed"] == 4
    assert build(small_spec(seed=1), tmp_path / "three", workers=1)["checksum"] != one["checksum"]


def test_read_scenes_gives_the_labels_the_generator_made(tmp_path):
    card = build(small_spec(), tmp_path, workers=1)
    s = read_scenes(tmp_path, "train")
    assert isinstance(s, SceneSet) and len(s) == 240 and s.geometry.same_as(G)
    assert s.ranges.shape == (240, G.n_beams) and s.ranges.dtype == np.float32
    assert s.owner.dtype == np.int8 and s.objects.shape == (240, 12, 5) and s.objects.dtype == np.float32
    assert s.visible.dtype == np.int16 and s.hidden.dtype == np.float32 and s.gap.dtype == np.float32
    assert s.n_objects.dtype == np.int8 and (np.isfinite(s.objects[..., 0]).sum(1) == s.n_objects).all()
    # the same scenes as synthesised from the first shard's stream
    ss = np.random.SeedSequence(0, spawn_key=(0, 0, 1))
    made = synthesize_scenes(np.random.Generator(np.random.PCG64(ss)), 100, G, DIST, CFG, 0.01)
    np.testing.assert_allclose(s.ranges[:100], made.ranges, atol=card["storage"]["range_step_m"], rtol=0)
    assert (np.isnan(s.ranges[:100]) == np.isnan(made.ranges)).all() and (s.owner[:100] == made.owner).all()
    for k in ("objects", "visible", "hidden", "gap", "n_objects"):
        np.testing.assert_array_equal(getattr(s, k)[:100], getattr(made, k))
    assert (s.visible == np.stack([(s.owner == k).sum(1) for k in range(12)], 1)).all()
    rx, ry, psi = s.objects[..., 3], s.objects[..., 4], s.objects[..., 2]
    placed = np.isfinite(rx)
    assert (rx[placed] >= ry[placed]).all() and (np.abs(psi[placed]) <= np.pi / 2).all()
    assert len(read_scenes(tmp_path, "val", limit=7)) == 7
    assert card["storage"]["bytes_per_scene"] < 1500


def test_a_missing_dataset_names_the_command_that_makes_it(tmp_path):
    with pytest.raises(FileNotFoundError, match="dvc repro scenes"):
        read_scenes(tmp_path / "nowhere", "train")


def composed(*overrides):
    with initialize_config_dir(str(REPO / "conf"), version_base=None):
        return compose(config_name="config", overrides=list(overrides))


@pytest.mark.parametrize(
    "override, key",
    [
        ("scenes.p_touch=1.5", "scenes.p_touch=1.5"),
        ("scenes.n_max=200", "scenes.n_max=200"),
        ("scenes.gap_min=0", "scenes.gap_min=0"),
        ("scenes.wall_length=[3,1]", "scenes.wall_length"),
        ("scenes.max_attempts=0", "scenes.max_attempts=0"),
        ("scenes.split.train=0.5", "scenes.split fractions must sum to 1"),
    ],
)
def test_an_impossible_scene_config_names_its_key(override, key):
    with pytest.raises(ConfigError, match=key.replace("[", r"\[")):
        spec_from_config(composed(override))


def test_the_stage_writes_a_readable_dataset(tmp_path):
    root = tmp_path / "scenes"
    proc = run_stage(
        "ellipsemap.stages.scenes",
        "profile=smoke",
        f"paths.scenes={root}",
        "workers=1",
        "scenes.n_scenes=200",
    )
    assert "scenes per CPU second of a worker" in proc.stdout + proc.stderr
    assert len(read_scenes(root, "test")) == 20
    bad = run_stage(
        "ellipsemap.stages.scenes", "profile=smoke", f"paths.scenes={root}", "scenes.p_wall=2", check=False
    )
    assert bad.returncode == 2 and "scenes.p_wall=2" in bad.stdout + bad.stderr
