"""Sparse storage of synthetic scans, and the readers.

A scan keeps only its run of beams from the first to the last return (``first``, ``count``)
and the ranges along it, quantised to uint16 over the range window: a step of
``(range_max - range_min) / 65534`` (0.15 mm for [0.1, 10] m, 1.5 % of the 1 cm noise sd;
the rounding adds an sd of 0.044 mm), code 65535 is a miss. Targets are float32.

A shard file is a plain sequence of NPY records (``meta`` JSON as uint8, ``first`` uint16,
``count`` uint16, ``params`` float32 (n, 5), ``ranges`` uint16), byte-identical for the same
content. It is written under a temporary name and renamed, so a reader never sees half of one.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ellipsemap.sensor import LidarGeometry

MISS = np.uint16(65535)
SPLITS = ("train", "val", "test")
CARD = "card.json"
SHARD_SUFFIX = ".shard"


@dataclass(frozen=True)
class RangeCodec:
    """uint16 quantisation of ranges over ``[range_min, range_max]``; 65535 is a miss."""

    range_min: float
    range_max: float

    @property
    def step(self) -> float:
        return (self.range_max - self.range_min) / 65534.0

    def encode(self, ranges) -> np.ndarray:
        r = np.asarray(ranges, dtype=np.float64)
        code = np.rint((np.clip(r, self.range_min, self.range_max) - self.range_min) / self.step)
        return np.where(np.isfinite(r), code, MISS).astype(np.uint16)

    def table(self, miss=np.nan, dtype=np.float32) -> np.ndarray:
        """Decode lookup table: ``table[code]`` is the range; ``miss`` at 65535."""
        lut = (self.range_min + np.arange(65536) * self.step).astype(dtype)
        lut[MISS] = miss
        return lut


def atomic_write_bytes(path: Path, write) -> None:
    """Call ``write(file)`` on a temporary file beside ``path``, fsync, then rename over it."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_json(path: Path, obj) -> None:
    atomic_write_bytes(path, lambda f: f.write((json.dumps(obj, indent=2) + "\n").encode()))


def write_shard(path: Path, meta: dict, first, count, params, ranges_u16) -> str:
    """Write one shard atomically; returns its sha256."""
    blob = json.dumps(meta, sort_keys=True).encode()
    arrays = [
        np.frombuffer(blob, dtype=np.uint8),
        np.asarray(first, np.uint16),
        np.asarray(count, np.uint16),
        np.asarray(params, np.float32),
        np.asarray(ranges_u16, np.uint16),
    ]

    def write(f):
        for a in arrays:
            np.lib.format.write_array(f, np.ascontiguousarray(a), allow_pickle=False)

    atomic_write_bytes(path, write)
    return sha256_file(path)


def read_shard(path: Path):
    """``(meta, first, count, params, ranges_u16)`` of one shard file."""
    with open(path, "rb") as f:
        records = [np.lib.format.read_array(f, allow_pickle=False) for _ in range(5)]
    meta = json.loads(records[0].tobytes())
    return (meta, *records[1:])


def sha256_file(path: Path, chunk=1 << 22) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def read_card(root) -> dict:
    path = Path(root) / CARD
    if not path.exists():
        raise FileNotFoundError(
            f"no dataset at {root}: {CARD} is missing (the dataset is complete only once its card "
            f"is written). Generate it with `dvc repro generate` or `python -m ellipsemap.stages.generate`."
        )
    return json.loads(path.read_text())


class SparseSplit:
    """One split of the dataset held sparse in memory, densified a batch at a time."""

    def __init__(self, first, count, params, ranges_u16, geometry: LidarGeometry, codec: RangeCodec):
        self.first = np.asarray(first, dtype=np.int64)
        self.count = np.asarray(count, dtype=np.int64)
        self.params = np.asarray(params, dtype=np.float32)
        self.ranges = np.asarray(ranges_u16, dtype=np.uint16)
        self.offset = np.cumsum(self.count) - self.count
        self.geometry, self.codec = geometry, codec
        self._tables = {}

    @classmethod
    def open(cls, root, split: str, limit: int | None = None, verify: bool = False) -> "SparseSplit":
        """Read ``root/<split>/*.shard`` as listed in the dataset card (``limit`` first scans)."""
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}: choose one of {', '.join(SPLITS)}")
        card = read_card(root)
        geometry = LidarGeometry(**card["sensor"]["geometry"])
        codec = RangeCodec(geometry.range_min, geometry.range_max)
        parts, n = [], 0
        for entry in card["splits"][split]["shards"]:
            if limit is not None and n >= limit:
                break
            path = Path(root) / entry["file"]
            if verify and sha256_file(path) != entry["sha256"]:
                raise ValueError(f"{path} does not match its checksum in {CARD}: regenerate the dataset")
            meta, first, count, params, ranges = read_shard(path)
            parts.append((first, count, params, ranges))
            n += len(first)
        if not parts:
            empty = np.zeros(0, np.int64)
            return cls(empty, empty, np.zeros((0, 5), np.float32), np.zeros(0, np.uint16), geometry, codec)
        first = np.concatenate([p[0] for p in parts])
        count = np.concatenate([p[1] for p in parts])
        params = np.concatenate([p[2] for p in parts])
        ranges = np.concatenate([p[3] for p in parts])
        if limit is not None and limit < len(first):
            first, count, params = first[:limit], count[:limit], params[:limit]
            ranges = ranges[: int(count.astype(np.int64).sum())]
        return cls(first, count, params, ranges, geometry, codec)

    def __len__(self) -> int:
        return len(self.first)

    @property
    def hits(self) -> np.ndarray:
        """Number of returns per scan."""
        hit = (self.ranges != MISS).astype(np.int64)
        return np.add.reduceat(hit, self.offset) if len(self) else np.zeros(0, np.int64)

    def gather(self, idx, fill=np.nan, out: np.ndarray | None = None):
        """Dense ``(ranges (B, n_beams) float32, params (B, 5) float32)`` of scans ``idx``.

        Every beam outside a scan's run, and every miss inside it, is ``fill`` (NaN for the
        scan convention, 0 for the CNN input). ``out`` may be a reused ``(B, n_beams)`` buffer.
        """
        idx = np.asarray(idx, dtype=np.int64)
        n_beams = self.geometry.n_beams
        if out is None:
            out = np.empty((len(idx), n_beams), dtype=np.float32)
        out.fill(fill)
        key = float("nan") if np.isnan(fill) else float(fill)
        table = self._tables.get(key)
        if table is None:
            table = self._tables[key] = self.codec.table(miss=fill)
        count = self.count[idx]
        total = int(count.sum())
        row = np.repeat(np.arange(len(idx)), count)
        within = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
        col = np.repeat(self.first[idx], count) + within
        src = np.repeat(self.offset[idx], count) + within
        out[row, col] = table[self.ranges[src]]
        return out, self.params[idx]


def load_split(root, split: str, limit: int | None = None):
    """``(ranges (N, n_beams) float32 with NaN misses, params (N, 5) float32)`` of one split."""
    data = SparseSplit.open(root, split, limit=limit)
    return data.gather(np.arange(len(data)), fill=np.nan)
