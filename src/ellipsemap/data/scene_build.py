"""Build the scenes dataset: plan shards, synthesise them in parallel, write the card.

As for the single-object dataset (``data.build``): each shard has its own random stream,
``SeedSequence(seed, spawn_key=(split, shard, STREAM))``, so the files are bit-identical
whatever the number of workers; shards are written atomically, one already on disk with the
same plan is kept (an interrupted run resumes), and the card is written last.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ellipsemap import __version__
from ellipsemap.compose import ConfigError, _number, _require
from ellipsemap.data.distribution import EllipseDistribution
from ellipsemap.data.scenes import (
    BATCH,
    CLUTTER_REJECTIONS,
    ELLIPSE_REJECTIONS,
    SceneConfig,
    read_scene_shard,
    synthesize_scenes,
    write_scene_shard,
)
from ellipsemap.data.shards import ShardJob, run_shards, split_sizes
from ellipsemap.data.store import SPLITS, RangeCodec, sha256_file
from ellipsemap.sensor import LidarGeometry

GENERATOR_VERSION = 1  # bump when a change alters the files for the same config
STREAM = 1  # third word of each shard's spawn key: the single-object dataset's keys have two


@dataclass(frozen=True)
class SceneSpec:
    geometry: LidarGeometry
    distribution: EllipseDistribution
    scenes: SceneConfig
    n_scenes: int
    split: dict
    noise_sd: float
    shard_size: int
    seed: int

    def split_sizes(self) -> dict:
        """Scenes per split: rounded fractions, the last split taking the remainder."""
        return split_sizes(self.n_scenes, self.split)

    def fingerprint(self) -> str:
        blob = json.dumps(
            {"spec": _jsonable(self), "generator": GENERATOR_VERSION, "batch": BATCH}, sort_keys=True
        )
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _jsonable(spec: SceneSpec) -> dict:
    d = asdict(spec)
    d["geometry"] = spec.geometry.as_dict()
    d["distribution"] = asdict(spec.distribution)
    d["scenes"] = asdict(spec.scenes)
    return d


def generate_shard(spec: SceneSpec, job: ShardJob, root: str) -> dict:
    """Synthesise and write one shard (or keep the one already there); returns its summary."""
    path = Path(root) / job.file
    meta = {"fingerprint": spec.fingerprint(), "split": job.split, "index": job.index, "n": job.n}
    if path.exists():
        try:
            old = read_scene_shard(path, arrays=False)[0]
            if {k: old.get(k) for k in meta} == meta:
                return _summary(job, path, old, seconds=None)
        except (ValueError, OSError, EOFError, KeyError):
            pass  # unreadable: generate it again
    ss = np.random.SeedSequence(spec.seed, spawn_key=(SPLITS.index(job.split), job.index, STREAM))
    rng = np.random.Generator(np.random.PCG64(ss))
    start = time.process_time()  # CPU time: the rate of one core, however many workers share it
    scenes = synthesize_scenes(rng, job.n, spec.geometry, spec.distribution, spec.scenes, spec.noise_sd)
    seconds = time.process_time() - start
    meta.update(scenes.stats)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_scene_shard(path, meta, scenes, RangeCodec(spec.geometry.range_min, spec.geometry.range_max))
    return _summary(job, path, read_scene_shard(path, arrays=False)[0], seconds)


def _summary(job: ShardJob, path: Path, meta: dict, seconds) -> dict:
    return {
        "split": job.split,
        "file": job.file,
        "n": job.n,
        "sha256": sha256_file(path),
        "bytes": path.stat().st_size,
        "cpu_seconds": seconds,
        "resumed": seconds is None,
        **{
            k: meta[k]
            for k in (
                "objects",
                "touching_ellipse_pairs",
                "touching_clutter_pairs",
                "touching_ellipses",
                "rejected",
            )
        },
    }


def build(spec: SceneSpec, root, workers: int = 0, progress=None) -> dict:
    """Synthesise every shard of ``spec`` under ``root`` and write ``root/card.json``."""
    return run_shards(spec, root, generate_shard, make_card, workers, progress)


def _sum_rejected(shards) -> dict:
    kinds = {"ellipse": ELLIPSE_REJECTIONS, "wall": CLUTTER_REJECTIONS, "box": CLUTTER_REJECTIONS}
    return {
        kind: {k: sum(s["rejected"][kind][k] for s in shards) for k in keys} for kind, keys in kinds.items()
    }


def make_card(spec: SceneSpec, shards: list[dict], seconds: float, workers: int) -> dict:
    splits = {}
    for split in SPLITS:
        mine = [s for s in shards if s["split"] == split]
        hist = np.sum([s["objects"] for s in mine], axis=0) if mine else np.zeros(spec.scenes.n_max + 1)
        n = sum(s["n"] for s in mine)
        splits[split] = {
            "n": n,
            "objects_per_scene": [int(v) for v in hist],
            "objects": int((np.arange(len(hist)) * hist).sum()),
            "touching_ellipse_pairs": sum(s["touching_ellipse_pairs"] for s in mine),
            "touching_clutter_pairs": sum(s["touching_clutter_pairs"] for s in mine),
            "touching_ellipses": sum(s["touching_ellipses"] for s in mine),
            "rejected": _sum_rejected(mine),
            "bytes": sum(s["bytes"] for s in mine),
            "shards": [{"file": s["file"], "n": s["n"], "sha256": s["sha256"]} for s in mine],
        }
    checksum = hashlib.sha256("".join(f"{s['file']}:{s['sha256']}\n" for s in shards).encode()).hexdigest()
    made = [s for s in shards if not s["resumed"]]
    cpu_seconds = sum(s["cpu_seconds"] for s in made)
    total_bytes = sum(s["bytes"] for s in shards)
    objects = sum(v["objects"] for v in splits.values())
    codec = RangeCodec(spec.geometry.range_min, spec.geometry.range_max)
    return {
        "name": "ellipsemap-scenes",
        "generator_version": GENERATOR_VERSION,
        "ellipsemap_version": __version__,
        "fingerprint": spec.fingerprint(),
        "checksum": checksum,
        "seed": spec.seed,
        "sensor": {"geometry": spec.geometry.as_dict(), "description": spec.geometry.describe()},
        "distribution": {**asdict(spec.distribution), "noise_sd_m": spec.noise_sd},
        "scenes": asdict(spec.scenes),
        "labels": {
            "objects": "(K, 5) float32 canonical [tx, ty, psi, rx, ry], placement order, NaN rows unused",
            "owner": "(n_beams,) int8 ellipse slot of the returning surface, -1 wall, box or miss",
            "visible": "(K,) int16 returns owned",
            "hidden": "(K,) float32 share of the ellipse's "
            "noise-free returns when alone that something nearer takes",
            "gap": "(K,) float32 least distance to any other body (m), inf if alone",
        },
        "storage": {
            "format": "NPY records per shard: meta JSON, then per array (ranges, owner, objects, "
            "visible, hidden, gap, n_objects, walls, boxes) its bytes in planes, zlib; "
            "ranges as RangeCodec uint16 codes (65535 = miss) delta-coded along the beams",
            "range_step_m": codec.step,
            "bytes": total_bytes,
            "bytes_per_scene": total_bytes / max(1, spec.n_scenes),
        },
        "n_scenes": spec.n_scenes,
        "split_fractions": dict(spec.split),
        "objects": objects,
        "touching_ellipses_share": sum(v["touching_ellipses"] for v in splits.values()) / max(1, objects),
        "splits": splits,
        "build": {
            "seconds": round(seconds, 3),
            "workers": workers,
            "shards_resumed": len(shards) - len(made),
            "synthesis_cpu_seconds": round(cpu_seconds, 3),
            "scenes_per_cpu_second": round(sum(s["n"] for s in made) / cpu_seconds, 1)
            if cpu_seconds > 0
            else None,
        },
    }


def validate_scenes(cfg) -> None:
    """Impossible ``scenes`` values as a ``ConfigError`` naming the key, the value and what is allowed."""
    s = "scenes"
    if s not in cfg:
        raise ConfigError("scenes is missing: add `- scenes: default` to the defaults of conf/config.yaml")
    n = _number(cfg, f"{s}.n_scenes", integer=True)
    _require(n > 0, f"scenes.n_scenes={n} must be > 0")
    shard = _number(cfg, f"{s}.shard_size", integer=True)
    _require(shard > 0, f"scenes.shard_size={shard} must be > 0")
    split = cfg[s].get("split")
    _require(
        split is not None and set(split) == set(SPLITS),
        f"scenes.split must have exactly the keys train, val, test (got {list(split or {})})",
    )
    fr = {k: _number(cfg, f"{s}.split.{k}") for k in SPLITS}
    _require(all(v >= 0 for v in fr.values()), f"scenes.split fractions must be >= 0 (got {fr})")
    _require(
        abs(sum(fr.values()) - 1.0) < 1e-9,
        f"scenes.split fractions must sum to 1 (got {fr}, sum {sum(fr.values()):g})",
    )
    lo, hi = _number(cfg, f"{s}.n_min", integer=True), _number(cfg, f"{s}.n_max", integer=True)
    _require(
        0 <= lo <= hi <= 127, f"scenes.n_min={lo}, scenes.n_max={hi} must satisfy 0 <= n_min <= n_max <= 127"
    )
    for key in ("p_touch", "p_wall"):
        p = _number(cfg, f"{s}.{key}")
        _require(0 <= p <= 1, f"scenes.{key}={p} must be a probability in [0, 1]")
    g0, g1 = _number(cfg, f"{s}.gap_min"), _number(cfg, f"{s}.gap_max")
    _require(
        0 < g0 <= g1, f"scenes.gap_min={g0}, scenes.gap_max={g1} must satisfy 0 < gap_min <= gap_max (m)"
    )
    for key in ("max_walls", "max_boxes"):
        k = _number(cfg, f"{s}.{key}", integer=True)
        _require(0 <= k <= 64, f"scenes.{key}={k} must be an integer in [0, 64]")
    _require(
        cfg[s].max_walls >= 1 or cfg[s].p_wall == 0,
        f"scenes.max_walls={cfg[s].max_walls} must be >= 1 when scenes.p_wall={cfg[s].p_wall} > 0",
    )
    for key in ("wall_length", "box_side"):
        pair = cfg[s].get(key)
        numbers = (
            pair is not None
            and not isinstance(pair, str)
            and len(pair) == 2
            and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pair
            )
        )
        _require(numbers, f"scenes.{key}={pair!r} must be [min, max], two finite numbers (m)")
        _require(
            0 < pair[0] <= pair[1], f"scenes.{key}=[{pair[0]}, {pair[1]}] must satisfy 0 < min <= max (m)"
        )
    tries = _number(cfg, f"{s}.max_attempts", integer=True)
    _require(tries >= 1, f"scenes.max_attempts={tries} must be >= 1")
    t = _number(cfg, f"{s}.touching")
    _require(t > 0, f"scenes.touching={t} must be > 0 (m)")


def spec_from_config(cfg) -> SceneSpec:
    validate_scenes(cfg)
    s = cfg.scenes
    return SceneSpec(
        geometry=LidarGeometry.from_config(cfg.sensor),
        distribution=EllipseDistribution.from_config(cfg.data),
        scenes=SceneConfig.from_config(s),
        n_scenes=int(s.n_scenes),
        split={k: float(s.split[k]) for k in SPLITS},
        noise_sd=float(cfg.data.noise_sd),
        shard_size=int(s.shard_size),
        seed=int(cfg.seed),
    )
