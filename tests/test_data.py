"""The synthetic dataset: the paper's distribution, rejection rules, storage, determinism."""

import json
import math

import numpy as np
import pytest
from scipy import stats

from ellipsemap.data import SparseSplit, load_split, read_card
from ellipsemap.data.build import DatasetSpec, build
from ellipsemap.data.distribution import EllipseDistribution
from ellipsemap.data.store import MISS, RangeCodec, read_shard
from ellipsemap.data.synthesize import synthesize
from ellipsemap.sensor import LidarGeometry, angular_extent, ray_ellipse_range

G = LidarGeometry()
DIST = EllipseDistribution()


def small_spec(seed=0, n=3000, shard=700):
    return DatasetSpec(
        geometry=G,
        distribution=DIST,
        n_scans=n,
        split={"train": 0.7, "val": 0.15, "test": 0.15},
        noise_sd=0.01,
        min_hits=5,
        shard_size=shard,
        seed=seed,
    )


def test_sampler_is_the_papers_distribution_before_rejection():
    e = DIST.sample(np.random.default_rng(0), 20000, G)
    d2 = e[:, 0] ** 2 + e[:, 1] ** 2
    bearing = np.arctan2(e[:, 1], e[:, 0])
    u = {
        "area": (d2 - G.range_min**2) / (G.range_max**2 - G.range_min**2),
        "bearing": (bearing - G.angle_min) / (G.angle_max - G.angle_min),
        "psi": (e[:, 2] + math.pi / 2) / math.pi,
        "rx": (e[:, 3] - 0.05) / 0.45,
        "ry|rx": (e[:, 4] - 0.05) / (e[:, 3] - 0.05),
    }
    for name, x in u.items():
        assert stats.kstest(x, "uniform").pvalue > 1e-3, name
    radius = EllipseDistribution(centre="radius").sample(np.random.default_rng(1), 20000, G)
    d = np.hypot(radius[:, 0], radius[:, 1])
    assert stats.kstest((d - 0.1) / 9.9, "uniform").pvalue > 1e-3


def test_accepted_scans_follow_the_rejection_rules():
    scans = synthesize(np.random.default_rng(5), 3000, G, DIST, noise_sd=0.01, min_hits=5)
    assert len(scans) == 3000
    assert sum(scans.rejected.values()) + 3000 <= scans.candidates
    lo, hi = angular_extent(scans.params)
    assert np.isfinite(lo).all()
    lo_beam = (lo - G.angle_min) / G.angle_increment
    hi_beam = (hi - G.angle_min) / G.angle_increment
    assert (lo_beam >= 0).all() and (hi_beam <= G.n_beams - 1).all()  # inside the field of view
    assert (scans.first >= np.floor(lo_beam)).all() and (
        scans.first + scans.count - 1 <= np.ceil(hi_beam)
    ).all()
    offsets = np.cumsum(scans.count) - scans.count
    hits = np.add.reduceat(np.isfinite(scans.ranges).astype(int), offsets)
    assert hits.min() >= 5
    finite = scans.ranges[np.isfinite(scans.ranges)]
    assert finite.min() >= G.range_min and finite.max() <= G.range_max
    # every beam of the whole scan outside the run misses the (noise-free) ellipse
    dense = G.cast_each(scans.params[:200])
    for i in range(200):
        seen = np.flatnonzero(np.isfinite(dense[i]))
        assert seen.min() >= scans.first[i] - 1 and seen.max() <= scans.first[i] + scans.count[i]


def test_a_distribution_that_cannot_fit_is_refused():
    narrow = LidarGeometry(n_beams=5, angle_increment=math.radians(0.1))
    with pytest.raises(ValueError, match="no scan of .* candidates passes"):
        synthesize(np.random.default_rng(0), 10, narrow, DIST, 0.01, 5, batch=2000)


def test_codec_round_trip_within_half_a_step():
    codec = RangeCodec(0.1, 10.0)
    r = np.array([0.1, 10.0, 3.14159, np.nan, 5.0])
    back = codec.table()[codec.encode(r)]
    assert np.isnan(back[3]) and codec.encode(r)[3] == MISS
    assert np.nanmax(np.abs(back - r)) <= codec.step / 2 + 1e-6
    assert codec.step < 0.01 / 50  # far below the 1 cm noise


def test_smoke_dataset_is_statistically_the_papers(smoke_dataset):
    card = read_card(smoke_dataset)
    assert {k: v["n"] for k, v in card["splits"].items()} == {"train": 4200, "val": 900, "test": 900}
    data = SparseSplit.open(smoke_dataset, "train")
    ranges, params = data.gather(np.arange(len(data)))
    tx, ty, psi, rx, ry = params.T.astype(np.float64)
    assert ((-math.pi / 2 <= psi) & (psi < math.pi / 2)).all()
    assert ((0.05 <= rx) & (rx <= 0.5)).all() and ((0.05 <= ry) & (ry <= rx + 1e-7)).all()
    assert stats.kstest((psi + math.pi / 2) / math.pi, "uniform").pvalue > 1e-3
    hits = np.isfinite(ranges).sum(1)
    assert hits.min() >= 5 and (data.hits == hits).all()
    assert np.nanmin(ranges) >= G.range_min and np.nanmax(ranges) <= G.range_max
    # noise about the true surface: cast the stored ellipse along every hit beam
    rows, beams = np.nonzero(np.isfinite(ranges))
    true = ray_ellipse_range(G.angles[beams], params[rows].astype(np.float64))
    residual = ranges[rows, beams] - true
    assert np.isfinite(true).all()
    assert abs(residual.mean()) < 3e-4
    assert residual.std() == pytest.approx(0.01, rel=0.03)
    assert stats.normaltest(residual).statistic < 50  # Gaussian, not uniform or clipped


def test_load_split_shapes_and_limit(smoke_dataset):
    ranges, params = load_split(smoke_dataset, "val")
    assert ranges.shape == (900, 1081) and ranges.dtype == np.float32
    assert params.shape == (900, 5) and params.dtype == np.float32
    few, few_params = load_split(smoke_dataset, "val", limit=17)
    assert np.array_equal(few, ranges[:17], equal_nan=True) and np.array_equal(few_params, params[:17])
    with pytest.raises(ValueError, match="unknown split"):
        load_split(smoke_dataset, "training")


def test_gather_fill_and_buffer_reuse(smoke_dataset):
    data = SparseSplit.open(smoke_dataset, "test")
    idx = np.array([5, 0, 899, 5])
    nan_version, p = data.gather(idx)
    buf = np.empty((4, 1081), np.float32)
    zero_version, p0 = data.gather(idx, fill=0.0, out=buf)
    assert zero_version is buf
    assert np.array_equal(np.nan_to_num(nan_version, nan=0.0), zero_version)
    assert np.array_equal(nan_version[0], nan_version[3], equal_nan=True) and np.array_equal(p, p0)


def test_same_seed_same_files_whatever_the_workers(tmp_path):
    one = build(small_spec(), tmp_path / "one", workers=1)
    two = build(small_spec(), tmp_path / "two", workers=2)
    assert one["checksum"] == two["checksum"]
    for s1, s2 in zip(one["splits"]["train"]["shards"], two["splits"]["train"]["shards"]):
        assert (tmp_path / "one" / s1["file"]).read_bytes() == (tmp_path / "two" / s2["file"]).read_bytes()
    other = build(small_spec(seed=1), tmp_path / "other", workers=1)
    assert other["checksum"] != one["checksum"]


def test_interrupted_build_resumes_and_cleans_up(tmp_path):
    root = tmp_path / "ds"
    card = build(small_spec(), root, workers=1)
    shards = [root / s["file"] for split in card["splits"].values() for s in split["shards"]]
    # an interrupted run: no card, one shard missing, one truncated, a temporary file left over
    (root / "card.json").unlink()
    shards[0].unlink()
    shards[1].write_bytes(shards[1].read_bytes()[:100])
    (shards[2].parent / ".val-00000.shard.tmp-123").write_bytes(b"half")
    with pytest.raises(FileNotFoundError, match="card.json is missing"):
        SparseSplit.open(root, "train")
    again = build(small_spec(), root, workers=1)
    assert again["checksum"] == card["checksum"]
    assert not list(root.glob("*/.*tmp*"))
    assert read_shard(shards[1])[0]["n"] == 700


def test_card_describes_the_dataset(smoke_dataset):
    card = json.loads((smoke_dataset / "card.json").read_text())
    for key in ("sensor", "distribution", "seed", "splits", "checksum", "generator_version", "storage"):
        assert key in card
    assert card["sensor"]["geometry"]["n_beams"] == 1081
    assert card["splits"]["train"]["hits"]["min"] >= 5
    assert 0 < card["storage"]["bytes_per_scan"] < 100  # 0.4 GB / 4M scans = 100 bytes


def test_the_evaluation_sees_a_count_of_scans_or_one_per_split(smoke_dataset):
    """evaluate.n_cnn / n_classical: one count for every split, or a count per split; a split left
    out, or a count below 1, is a config error naming the key."""
    from omegaconf import OmegaConf

    from ellipsemap.compose import ConfigError
    from ellipsemap.evaluation.compare import ScanCache
    from ellipsemap.stages.evaluate import _per_split

    splits = ["train", "val", "test"]
    per_split = _per_split(OmegaConf.create({"train": 7, "val": 5, "test": 11}), splits, "evaluate.n_cnn")
    cache = ScanCache(smoke_dataset, splits, {"cnn": per_split, "classical": _per_split(3, splits, "k")})
    assert {s: len(cache("cnn")[s][1]) for s in splits} == {"train": 7, "val": 5, "test": 11}
    assert {s: len(cache("classical")[s][1]) for s in splits} == {"train": 3, "val": 3, "test": 3}
    first, _ = load_split(smoke_dataset, "test", limit=11)
    assert np.array_equal(cache("cnn")["test"][0], first, equal_nan=True)  # the first scans of the split
    with pytest.raises(ConfigError, match="evaluate.n_cnn has no count for split.*val"):
        _per_split({"train": 7, "test": 11}, splits, "evaluate.n_cnn")
    with pytest.raises(ConfigError, match="evaluate.n_cnn=.*whole number >= 1"):
        _per_split({"train": 7, "val": 0, "test": 11}, splits, "evaluate.n_cnn")
