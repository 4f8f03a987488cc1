"""The runtime's cost per scan (``process`` then ``map``) under two checkouts, timed in turns.

Each checkout's ``src`` runs in a worker process of its own; the workers build the same runtime
on the same simulated scene and, one block of scans at a time in turn, run it and report the
time. A burst of other work on a shared machine then slows both alike, and the ratio holds.

    python benchmarks/runtime_turns.py --tree before=/path/to/old/src --tree after=src \\
        --model exports/scan.int8.onnx --scene multi --blocks 20 --block 50
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numpy as np

WORKER = r"""
import json, sys, time
import numpy as np
from ellipsemap.runtime import SituationAwareness
from ellipsemap.sim import load_scenario
from ellipsemap.sim.simulate import Simulation
a = json.loads(sys.argv[1])
sa = (SituationAwareness.from_model(a["model"], threads=1) if a["model"]
      else SituationAwareness.with_classical(a["classical"]))
frames = list(Simulation(load_scenario(a["scene"]), seed=0).frames(None))
i = 0
for line in sys.stdin:
    n = int(line)
    t0 = time.perf_counter()
    for _ in range(n):
        f = frames[i % len(frames)]
        stamp = f.stamp + (i // len(frames)) * (frames[-1].stamp + 1.0)
        sa.process(stamp, f.ranges, f.robot_pose)
        sa.map(stamp)
        i += 1
    print(json.dumps({"s": time.perf_counter() - t0, "stats": sa.stats()}), flush=True)
"""


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tree", action="append", required=True, help="name=path/to/src (two or more)")
    p.add_argument("--model", help="an exported model; without it a classical fit")
    p.add_argument("--classical", default="sensor_aware")
    p.add_argument("--scene", default="multi")
    p.add_argument("--blocks", type=int, default=20)
    p.add_argument("--block", type=int, default=50, help="scans per turn")
    a = p.parse_args(argv)
    trees = dict(t.split("=", 1) for t in a.tree)
    model = os.path.abspath(a.model) if a.model else None
    job = json.dumps({"model": model, "classical": a.classical, "scene": a.scene})
    # each worker in its own checkout: its code and its conf/ (the runtime settings it knows)
    workers = {
        name: subprocess.Popen(
            [sys.executable, "-c", WORKER, job],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            cwd=os.path.dirname(os.path.abspath(src)),
            env={**os.environ, "PYTHONPATH": os.path.abspath(src), "ELLIPSEMAP_CONF": ""},
        )
        for name, src in trees.items()
    }

    def turn(name, n):
        w = workers[name]
        w.stdin.write(f"{n}\n")
        w.stdin.flush()
        return json.loads(w.stdout.readline())

    for name in workers:  # warm: the model loaded, the map filled
        turn(name, a.block)
    times = {name: [] for name in workers}
    last = {}
    names = list(workers)
    for b in range(a.blocks):
        for name in names[b % len(names) :] + names[: b % len(names)]:  # no checkout always first
            r = turn(name, a.block)
            times[name].append(1e3 * r["s"] / a.block)
            last[name] = r["stats"]
    for w in workers.values():
        w.stdin.close()
        w.wait()
    base = next(iter(times))
    from ellipsemap.host import describe

    print(f"{describe()}; {a.model or a.classical}, scene {a.scene}, {a.blocks} turns of {a.block} scans")
    for name, t in times.items():
        med = float(np.median(t))
        ratio = med / float(np.median(times[base]))
        skipped = {k: v for k, v in last[name].items() if k.startswith("skipped_")}
        print(f"  {name:>8}: {med:.3f} ms/scan (median of turns), {ratio:.3f}x {base}; skipped {skipped}")


if __name__ == "__main__":
    main()
