"""Mapping cost per scan: predict + associate + update of n elements, on one core.

    .venv/bin/python benchmarks/bench_mapping.py --n 20 200 --repeats 300

For each n: a map of n well-separated ellipses (moving, seen once each per scan, the
detections shuffled) is stepped scan after scan; printed are the median ms of one
``SemanticMap.step`` (predict, associate, update, coast, confirm, delete, initiate), of its three
main stages alone, and of a baseline measured in the same run: a plain numpy loop of n
``F @ P @ F.T`` products of 8x8 matrices (what one covariance prediction per element costs when
written as a Python loop), with the ratio step / baseline. Also a per-element loop of
``Element.predict`` + ``Element.update`` (no association) for comparison. Targets: <= 0.5 ms
for 20 elements, <= 5 ms for 200. A script, not a test: numbers depend on the machine and load.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core, set before numpy loads

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from ellipsemap.geometry import wrap_half  # noqa: E402
from ellipsemap.mapping import MappingConfig, SemanticMap  # noqa: E402
from ellipsemap.mapping.element import fx, hx, make_state, measurement_jacobian, update  # noqa: E402

DT = 0.05
TARGET_MS = {20: 0.5, 200: 5.0}


def scene(n, rng):
    side = int(np.ceil(np.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n] * 1.5
    return make_state(
        grid + 1.0,
        rng.uniform(-0.05, 0.05, (n, 2)),
        rng.uniform(-1.5, 1.5, n),
        rng.uniform(-0.3, 0.3, n),
        np.tile([0.35, 0.175], (n, 1)),
    )


def detections(x_true, pose, rng, sd):
    z = hx(x_true, pose) + rng.normal(0.0, sd, (len(x_true), 5))
    z[:, 2] = wrap_half(z[:, 2])
    return z[rng.permutation(len(z))]


def median_ms(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def bench(n, repeats, seed=0):
    rng = np.random.default_rng(seed)
    cfg = MappingConfig()
    pose = np.array([-1.0, -1.0, 0.2])
    x_true = scene(n, rng)
    scans = []
    for _ in range(repeats + 20):
        scans.append(detections(x_true, pose, rng, cfg.detection_sigma))
        x_true = fx(x_true, DT)
    m = SemanticMap(cfg)
    for k in range(20):  # warm up: every element confirmed
        m.step(k * DT, scans[k], robot_pose=pose)
    assert len(m) == n and m.ids.max() == n - 1, (len(m), n)
    k = iter(range(20, 20 + repeats))

    def step():
        i = next(k)
        m.step(i * DT, scans[i], robot_pose=pose)

    step_ms = median_ms(step, repeats)
    lost = int(np.sum(m.ids >= n))  # re-initiated (a true detection outside the gate)

    # the three stages alone, on a copy of the state (the same calls step makes)
    H = measurement_jacobian(pose)
    z, R, _ = m._detections(scans[-1], None)
    t_next = m.time + DT
    predict_ms = median_ms(lambda: m._predicted_arrays(t_next), repeats)
    x, P = m._predicted_arrays(t_next)
    zhat, HPHt = hx(x, pose), H @ P @ H.T
    assoc_ms = median_ms(lambda: m.associator.associate(hx(x, pose), H @ P @ H.T, z, R), repeats)
    a = m.associator.associate(zhat, HPHt, z, R)
    update_ms = median_ms(
        lambda: update(x[a.elements], P[a.elements], a.z, a.R, H, zhat[a.elements], cfg.min_radius), repeats
    )

    # baseline: n 8x8 products F P F^T in a Python loop
    F = np.eye(8)
    F[0, 2] = F[1, 3] = F[4, 5] = DT
    Ps = np.tile(np.eye(8), (n, 1, 1))

    def baseline():
        for i in range(n):
            Ps[i] = F @ Ps[i] @ F.T

    base_ms = median_ms(baseline, repeats)

    # per-element objects: Element.predict + Element.update, no association
    els = m.elements
    zs = hx(np.stack([e.x for e in els]), pose)

    def per_element():
        for e, zz in zip(els, zs):
            e.predict(DT, cfg)
            e.update(zz, pose, config=cfg)

    per_element_ms = median_ms(per_element, max(repeats // 10, 5))
    return dict(
        n=n,
        step=step_ms,
        predict=predict_ms,
        associate=assoc_ms,
        update=update_ms,
        baseline=base_ms,
        per_element=per_element_ms,
        lost=lost,
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[20, 200])
    ap.add_argument("--repeats", type=int, default=300)
    args = ap.parse_args(argv)
    print(
        f"{'n':>5} {'step ms':>8} {'target':>7} {'predict':>8} {'assoc':>8} {'update':>8} "
        f"{'baseline':>9} {'ratio':>6} {'per-elem':>9}"
    )
    for n in args.n:
        r = bench(n, args.repeats)
        target = TARGET_MS.get(n)
        mark = "" if target is None else ("ok" if r["step"] <= target else "OVER")
        print(
            f"{n:>5} {r['step']:8.3f} {target if target else '-':>7} {r['predict']:8.3f} "
            f"{r['associate']:8.3f} {r['update']:8.3f} {r['baseline']:9.3f} "
            f"{r['step'] / r['baseline']:6.2f} {r['per_element']:9.3f} {mark}"
            + (f"  ({r['lost']} re-initiated)" if r["lost"] else "")
        )
    print(
        "ms = median per scan; baseline = n x (F @ P @ F.T, 8x8) in a Python loop; "
        "ratio = step / baseline; per-elem = n x (Element.predict + Element.update)"
    )


if __name__ == "__main__":
    main()
