"""Benchmark the classical ellipse detectors on random scans of the paper's distribution.

Prints, per detector: mean eq. (1) loss (m), mean symmetric loss (eq. 1 up to psi / psi + pi),
median eq. (1) loss, no-fits, and milliseconds per scan through ``fit_batch`` (the evaluate
stage's path) and through ``fit`` (one scan at a time, on the first ``--n-single`` scans).
Configs come from ``conf/detector/<name>.yaml`` (the code's defaults where a file is missing).

    .venv/bin/python benchmarks/bench_baselines.py --n 1000
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one core, repeatable
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from ellipsemap.baselines import DETECTORS, build_detector, load_detector_config  # noqa: E402
from ellipsemap.baselines.synthetic import paper_scans  # noqa: E402
from ellipsemap.geometry import points_loss, points_loss_symmetric  # noqa: E402
from ellipsemap.sensor import LidarGeometry  # noqa: E402

PAPER = {"least_squares": 0.34349, "ransac": 0.37044}  # Table V, test loss
ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="random scans (default 1000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-single", type=int, default=100, help="scans timed through fit() one by one")
    ap.add_argument("--detectors", default=",".join(DETECTORS), help="comma-separated names")
    ap.add_argument("--conf-dir", default=str(ROOT / "conf" / "detector"))
    args = ap.parse_args(argv)

    geometry = LidarGeometry()
    truth, scans = paper_scans(args.n, seed=args.seed, geometry=geometry)
    hits = np.isfinite(scans).sum(axis=1)
    print(
        f"{args.n} scans of the paper's distribution (seed {args.seed}; hits per scan: median "
        f"{np.median(hits):.0f}, 5-95% {np.percentile(hits, 5):.0f}-{np.percentile(hits, 95):.0f}); "
        f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}"
    )
    print(
        f"{'detector':<14} {'loss':>8} {'sym':>8} {'median':>8} {'no-fit':>7} "
        f"{'ms/scan':>8} {'ms (fit)':>9} {'paper':>8}"
    )
    for name in args.detectors.split(","):
        path = Path(args.conf_dir) / f"{name}.yaml"
        det = build_detector(name, **(load_detector_config(name, args.conf_dir) if path.exists() else {}))
        t0 = time.perf_counter()
        out = det.fit_batch(scans, geometry)
        ms_batch = (time.perf_counter() - t0) / len(scans) * 1e3
        single = scans[: args.n_single]
        t0 = time.perf_counter()
        for s in single:
            try:
                det.fit(s, geometry)
            except ValueError:
                pass
        ms_single = (time.perf_counter() - t0) / max(len(single), 1) * 1e3
        ok = np.isfinite(out[:, 0])
        loss = points_loss(out[ok], truth[ok])
        sym = points_loss_symmetric(out[ok], truth[ok])
        paper = f"{PAPER[name]:.5f}" if name in PAPER else "-"
        print(
            f"{name:<14} {loss.mean():8.5f} {sym.mean():8.5f} {np.median(loss):8.5f} {np.sum(~ok):7d} "
            f"{ms_batch:8.2f} {ms_single:9.2f} {paper:>8}"
        )


if __name__ == "__main__":
    main()
