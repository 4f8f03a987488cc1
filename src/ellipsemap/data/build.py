"""Build the synthetic dataset: plan shards, generate them in parallel, write the card.

Each shard has its own random stream, ``SeedSequence(seed, spawn_key=(split, shard))``, so
the files are bit-identical whatever the number of workers or the order they finish in.
Shards are written atomically; a shard already on disk with the same plan is kept, so an
interrupted run resumes. The card is written last: a dataset without one is incomplete.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ellipsemap import __version__
from ellipsemap.data.distribution import EllipseDistribution
from ellipsemap.data.shards import ShardJob, run_shards, split_sizes
from ellipsemap.data.store import SPLITS, RangeCodec, read_shard, sha256_file, write_shard
from ellipsemap.data.synthesize import REJECTIONS, synthesize
from ellipsemap.sensor import LidarGeometry

GENERATOR_VERSION = 1  # bump when a change alters the files for the same config


@dataclass(frozen=True)
class DatasetSpec:
    geometry: LidarGeometry
    distribution: EllipseDistribution
    n_scans: int
    split: dict
    noise_sd: float
    min_hits: int
    shard_size: int
    seed: int

    def split_sizes(self) -> dict:
        """Scans per split: rounded fractions, the last split taking the remainder."""
        return split_sizes(self.n_scans, self.split)

    def fingerprint(self) -> str:
        blob = json.dumps({"spec": _jsonable(self), "generator": GENERATOR_VERSION}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _jsonable(spec: DatasetSpec) -> dict:
    d = asdict(spec)
    d["geometry"] = spec.geometry.as_dict()
    d["distribution"] = asdict(spec.distribution)
    return d


def generate_shard(spec: DatasetSpec, job: ShardJob, root: str) -> dict:
    """Generate and write one shard (or keep the one already there); returns its summary."""
    path = Path(root) / job.file
    meta = {"fingerprint": spec.fingerprint(), "split": job.split, "index": job.index, "n": job.n}
    if path.exists():
        try:
            if read_shard(path)[0] == meta:
                return _summary(job, path, resumed=True)
        except (ValueError, OSError, EOFError):
            pass  # unreadable: generate it again
    ss = np.random.SeedSequence(spec.seed, spawn_key=(SPLITS.index(job.split), job.index))
    rng = np.random.Generator(np.random.PCG64(ss))
    scans = synthesize(rng, job.n, spec.geometry, spec.distribution, spec.noise_sd, spec.min_hits)
    codec = RangeCodec(spec.geometry.range_min, spec.geometry.range_max)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta.update(candidates=scans.candidates, rejected=scans.rejected)
    write_shard(path, meta, scans.first, scans.count, scans.params, codec.encode(scans.ranges))
    return _summary(job, path, resumed=False)


def _summary(job: ShardJob, path: Path, resumed: bool) -> dict:
    meta, first, count, params, ranges = read_shard(path)
    hits = np.add.reduceat((ranges != 65535).astype(np.int64), np.cumsum(count.astype(np.int64)) - count)
    return {
        "split": job.split,
        "file": job.file,
        "n": int(len(first)),
        "sha256": sha256_file(path),
        "bytes": path.stat().st_size,
        "hits": np.bincount(hits).tolist(),
        "candidates": meta.get("candidates", 0),
        "rejected": meta.get("rejected", {}),
        "resumed": resumed,
    }


def build(spec: DatasetSpec, root, workers: int = 0, progress=None) -> dict:
    """Generate every shard of ``spec`` under ``root`` and write ``root/card.json``."""
    return run_shards(spec, root, generate_shard, make_card, workers, progress)


def make_card(spec: DatasetSpec, shards: list[dict], seconds: float, workers: int) -> dict:
    splits = {}
    for split in SPLITS:
        mine = [s for s in shards if s["split"] == split]
        hist = np.zeros(max([len(s["hits"]) for s in mine] + [1]), dtype=np.int64)
        for s in mine:
            hist[: len(s["hits"])] += s["hits"]
        n = int(hist.sum())
        values = np.arange(len(hist))
        cdf = np.cumsum(hist)
        pct = {f"p{q}": int(np.searchsorted(cdf, q / 100 * n)) for q in (5, 50, 95)} if n else {}
        candidates = sum(s["candidates"] for s in mine)
        splits[split] = {
            "n": n,
            "hits": {
                "mean": float((values * hist).sum() / n) if n else 0.0,
                "min": int(values[hist > 0].min()) if n else 0,
                "max": int(values[hist > 0].max()) if n else 0,
                **pct,
            },
            "candidates_drawn": candidates,
            "rejected": {k: sum(s["rejected"].get(k, 0) for s in mine) for k in REJECTIONS},
            "bytes": sum(s["bytes"] for s in mine),
            "shards": [{"file": s["file"], "n": s["n"], "sha256": s["sha256"]} for s in mine],
        }
    checksum = hashlib.sha256("".join(f"{s['file']}:{s['sha256']}\n" for s in shards).encode()).hexdigest()
    codec = RangeCodec(spec.geometry.range_min, spec.geometry.range_max)
    d = spec.distribution
    return {
        "name": "ellipsemap-synthetic",
        "generator_version": GENERATOR_VERSION,
        "ellipsemap_version": __version__,
        "fingerprint": spec.fingerprint(),
        "checksum": checksum,
        "seed": spec.seed,
        "sensor": {"geometry": spec.geometry.as_dict(), "description": spec.geometry.describe()},
        "distribution": {
            "centre": f"uniform over {'area' if d.centre == 'area' else 'range'} of the field of view, "
            f"range [{spec.geometry.range_min}, {spec.geometry.range_max}] m",
            "psi_rad": [d.psi_min, d.psi_max],
            "rx_m": [d.rx_min, d.rx_max],
            "ry_m": [d.ry_min, "rx"],
            "noise_sd_m": spec.noise_sd,
            "min_hits": spec.min_hits,
            "rejection": "extent >= 180 deg, outside the field of view, seen outside the range "
            "window, or fewer than min_hits returns after noise",
        },
        "storage": {
            "format": "NPY records per shard: meta, first u16, count u16, params f32 (n,5), "
            "ranges u16 (65535 = miss)",
            "range_step_m": codec.step,
            "bytes": sum(s["bytes"] for s in shards),
            "bytes_per_scan": sum(s["bytes"] for s in shards) / max(1, spec.n_scans),
        },
        "n_scans": spec.n_scans,
        "split_fractions": dict(spec.split),
        "splits": splits,
        "build": {"seconds": round(seconds, 3), "workers": workers},
    }


def spec_from_config(cfg) -> DatasetSpec:
    geometry = LidarGeometry.from_config(cfg.sensor)
    return DatasetSpec(
        geometry=geometry,
        distribution=EllipseDistribution.from_config(cfg.data),
        n_scans=int(cfg.data.n_scans),
        split={k: float(cfg.data.split[k]) for k in SPLITS},
        noise_sd=float(cfg.data.noise_sd),
        min_hits=int(cfg.data.min_hits),
        shard_size=int(cfg.data.shard_size),
        seed=int(cfg.seed),
    )
