"""Benchmark of the simulator: scans per second of a multi-object scene, beside a baseline
measured in the same run:

- ``Simulation.run`` (tilted robot, beam cull, noise, ground truth, owners; batches of frames);
- the same with every beam cast at every object (``dense=True``, no cull; noise-free);
- baseline: ``LidarGeometry.cast`` of the same objects, already in each scan's sensor frame,
  one call per scan (the plain ray caster: no tilt, no noise, no truth).

    python benchmarks/bench_sim.py [--scenario multi] [--duration 60] [--rate 20] [--repeat 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ellipsemap.sim import Simulation, load_scenario


def best_of(repeat, fn):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="multi")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    sc = load_scenario(args.scenario)
    sim = Simulation(sc, seed=0)
    stamps = sim.stamps(args.duration, args.rate)
    world, g = sc.world, sc.world.geometry
    n = len(stamps)

    sim_s = best_of(args.repeat, lambda: sim.run(stamps=stamps))

    def dense():
        for i in range(0, n, sim.batch):
            world.cast(stamps[i : i + sim.batch], dense=True)

    dense_s = best_of(args.repeat, dense)

    local = world.objects_in_level_frames(stamps)  # (N, E, 5): the objects in each scan's frame

    def baseline():
        for k in range(n):
            g.cast(local[k])

    base_s = best_of(args.repeat, baseline)

    print(
        f"scenario {args.scenario}: {len(world.objects)} objects, {len(world.walls)} walls, {n} scans of "
        f"{g.n_beams} beams ({args.duration:g} s at {args.rate:g} Hz), best of {args.repeat}"
    )
    print(f"  Simulation.run            {n / sim_s:9.0f} scans/s  ({sim_s:.3f} s)")
    print(f"  World.cast dense=True     {n / dense_s:9.0f} scans/s  ({dense_s:.3f} s)")
    print(f"  baseline LidarGeometry.cast {n / base_s:7.0f} scans/s  ({base_s:.3f} s)")
    print(
        f"  ratio simulation / baseline: {base_s / sim_s:.2f}x  (dense / baseline: {base_s / dense_s:.2f}x)"
    )


if __name__ == "__main__":
    main()
