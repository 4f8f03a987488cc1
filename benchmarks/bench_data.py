"""Benchmark of the synthetic dataset: generation rate, bytes per scan, batch gather rate.

Each figure is printed beside a baseline measured in the same run:
- generation (sharded, parallel, written to disk) vs casting every beam of every candidate
  (the dense ray caster, the naive way to make the same scans, one core);
- bytes on disk per scan vs a dense float32 scan;
- sparse batch gathering (densify random batches) vs fancy-indexing a dense in-memory array.

    python benchmarks/bench_data.py [--n 400000] [--workers 0] [--batch 256]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

from ellipsemap.data.build import DatasetSpec, build
from ellipsemap.data.distribution import EllipseDistribution
from ellipsemap.data.store import SparseSplit
from ellipsemap.sensor import LidarGeometry


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=400_000, help="scans to generate (the paper: 4,000,000)")
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--batch", type=int, default=256)
    args = ap.parse_args()
    g, dist = LidarGeometry(), EllipseDistribution()
    workers = args.workers or os.cpu_count()

    with tempfile.TemporaryDirectory() as tmp:
        spec = DatasetSpec(
            g,
            dist,
            args.n,
            {"train": 0.7, "val": 0.15, "test": 0.15},
            0.01,
            5,
            min(100_000, max(1000, args.n // 40)),
            seed=0,
        )
        t = time.perf_counter()
        card = build(spec, tmp, workers=workers)
        gen_s = time.perf_counter() - t
        rate = args.n / gen_s

        # baseline: the dense caster over all beams of as many candidates (one core)
        rng = np.random.default_rng(0)
        cand = dist.sample(rng, 20_000, g)
        t = time.perf_counter()
        for chunk in np.array_split(cand, 20):
            g.cast_each(chunk)
        dense_rate = len(cand) / (time.perf_counter() - t)
        accept = card["splits"]["train"]["n"] / card["splits"]["train"]["candidates_drawn"]

        per_scan = card["storage"]["bytes"] / args.n
        dense_bytes = g.n_beams * 4

        train = SparseSplit.open(tmp, "train")
        idx = [rng.integers(0, len(train), args.batch) for _ in range(400)]
        out = np.empty((args.batch, g.n_beams), np.float32)
        train.gather(idx[0], fill=0.0, out=out)
        t = time.perf_counter()
        for i in idx:
            train.gather(i, fill=0.0, out=out)
        gather_rate = len(idx) * args.batch / (time.perf_counter() - t)
        n_dense = min(len(train), 200_000)
        dense, _ = train.gather(np.arange(n_dense), fill=0.0)
        didx = [i % n_dense for i in idx]
        t = time.perf_counter()
        for i in didx:
            np.take(dense, i, axis=0, out=out)
        dense_gather = len(idx) * args.batch / (time.perf_counter() - t)

    print(f"machine: {os.cpu_count()} cores; {args.n:,} scans, {workers} workers")
    print(
        f"generate   {rate:12,.0f} scans/s  ({gen_s:.1f} s; 4M in {4e6 / rate:.1f} s)   "
        f"baseline dense caster, 1 core: {dense_rate * accept:,.0f} accepted scans/s "
        f"(4M in {4e6 / (dense_rate * accept):.0f} s)  ratio {rate / (dense_rate * accept):.1f}x"
    )
    print(
        f"storage    {per_scan:12.1f} bytes/scan  (4M: {per_scan * 4e6 / 1e9:.3f} GB)   "
        f"baseline dense float32: {dense_bytes} bytes/scan (4M: {dense_bytes * 4e6 / 1e9:.1f} GB)  "
        f"ratio 1/{dense_bytes / per_scan:.0f}"
    )
    print(
        f"gather     {gather_rate:12,.0f} samples/s (batch {args.batch})   "
        f"baseline dense in-memory take: {dense_gather:,.0f} samples/s  ratio "
        f"{gather_rate / dense_gather:.2f}x"
    )
    print(f"mean hits per scan: {card['splits']['train']['hits']['mean']:.1f}")


if __name__ == "__main__":
    main()
