"""The cost of SituationAwareness's lock: ``process()`` + ``map()`` per scan with the lock and
with it replaced by a no-op context, interleaved in blocks in the same run (uncontended, one
thread: what a single-threaded caller pays for thread safety).

    python benchmarks/bench_runtime_lock.py [--scans 2000] [--classical direct]
"""

from __future__ import annotations

import argparse
import contextlib
import threading
import time

import numpy as np

from ellipsemap.runtime import SituationAwareness
from ellipsemap.sensor import LidarGeometry


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scans", type=int, default=2000)
    ap.add_argument("--block", type=int, default=100)
    ap.add_argument("--classical", default="direct")
    args = ap.parse_args(argv)
    g = LidarGeometry()
    rng = np.random.default_rng(0)
    objects = np.array([[3.0, 0.5, 0.3, 0.3, 0.2], [2.0, -1.5, 0.0, 0.25, 0.15], [5.0, 2.0, 1.0, 0.4, 0.2]])
    scans = [g.cast(objects) + rng.normal(0, 0.01, g.n_beams) for _ in range(50)]
    runs = {
        "lock": SituationAwareness.with_classical(args.classical),
        "no lock": SituationAwareness.with_classical(args.classical),
    }
    runs["no lock"]._lock = contextlib.nullcontext()
    spent = {k: 0.0 for k in runs}
    for start in range(0, args.scans, args.block):
        for name, sa in runs.items():
            t0 = time.perf_counter()
            for k in range(start, start + args.block):
                sa.process(k / 20.0, scans[k % len(scans)], (0.0, 0.0, 0.0))
                sa.map(k / 20.0)
            spent[name] += time.perf_counter() - t0
    lock = threading_lock_cost()
    for name, s in spent.items():
        print(f"{name:8s} {1e3 * s / args.scans:8.3f} ms per scan ({args.classical}, process + map)")
    print(
        f"ratio lock / no lock: {spent['lock'] / spent['no lock']:.3f}; one uncontended acquire + release: "
        f"{lock * 1e9:.0f} ns"
    )


def threading_lock_cost(n: int = 200000) -> float:
    lock = threading.RLock()
    t0 = time.perf_counter()
    for _ in range(n):
        with lock:
            pass
    return (time.perf_counter() - t0) / n


if __name__ == "__main__":
    main()
