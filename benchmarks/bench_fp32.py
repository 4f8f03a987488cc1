"""What makes fp32 training fast on a CPU: variants of the bare torch loop, same run, same net.

    .venv/bin/python benchmarks/bench_fp32.py                      # both nets, every variant
    .venv/bin/python benchmarks/bench_fp32.py --nets vgg --variants eager compile

Each variant trains the net of the laptop profile (its frame, head, normaliser and objective) on
batches gathered from the dataset beforehand, in fp32, in a fresh process (thread settings and
compiled graphs do not leak between variants). Variants:

- ``eager``: the bare loop, torch's default threads (one per core): the baseline.
- ``compile``: ``torch.compile`` of the net (Inductor's C++ kernels on a CPU).
- ``threads1``: one intra-op thread; ``x2``: two such processes at once, which is what DDP with
  one rank per core does without its gradient all-reduce (the sum of both is reported).
- ``batch32``, ``batch64``, ``batch256``: other batch sizes (samples/s; the recipe's lr is not
  retuned here); ``compile_batch32``, ``compile_batch64``: both.
- ``bf16``: bf16 autocast, for the record (native only with AMX / AVX512_BF16).

Prints samples/s of the median step and the ratio to ``eager``, with the CPU's model and whether
its bf16 is native. A script, not a test: the machine is shared, so rounds alternate variants and
the best round of each is kept.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

VARIANTS = (
    "eager",
    "compile",
    "threads1",
    "threads1x2",
    "batch64",
    "batch256",
    "compile_batch64",
    "compile_batch32",
    "batch32",
    "bf16",
)


def _child(net: str, variant: str, data: str, steps: int, warmup: int) -> dict:
    """One measurement in this process (the child side)."""
    if variant.startswith("threads1"):
        os.environ["OMP_NUM_THREADS"] = "1"
    import torch
    from hydra import compose, initialize_config_dir

    from ellipsemap.compose import conf_dir
    from ellipsemap.learn.fit import build_datamodule, validate_train
    from ellipsemap.learn.loss import objective
    from ellipsemap.learn.module import EllipseModule

    if variant.startswith("threads1"):
        torch.set_num_threads(1)
    batch = {"batch": None, "64": 64, "256": 256, "32": 32}.get(variant.rpartition("batch")[2] or "batch")
    overrides = ["profile=laptop", f"model.name={net}", f"paths.data={data}", "train.precision=32-true"]
    if batch:
        overrides.append(f"train.batch_size={batch}")
    with initialize_config_dir(str(conf_dir()), version_base=None):
        cfg = compose("config", overrides=overrides)
    t = validate_train(cfg)
    t["n_val"] = t["n_test"] = t["n_eval_train"] = 1024
    dm = build_datamodule(cfg, t)
    dm.setup("fit")
    batches = [b for b, _ in zip(dm.train_dataloader(), range(16))]
    torch.manual_seed(0)
    net_module = EllipseModule(model=dict(cfg.model), train=t, normalization=dm.normalization).net
    net_module.train()
    opt = torch.optim.Adam(net_module.parameters(), lr=t["lr"])
    forward = torch.compile(net_module) if variant.startswith("compile") else net_module
    amp = variant == "bf16"
    durations, last = [], None
    t_start = time.perf_counter()
    for i in range(warmup + steps):
        x, y = batches[i % len(batches)]
        opt.zero_grad(set_to_none=True)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=amp):
            pred = forward(x)
        loss, _ = objective(pred.float(), y, t["loss"], t["aux"]["radii"], t["aux"]["orientation"])
        loss.backward()
        opt.step()
        now = time.perf_counter()
        if i == warmup - 1:
            warm_s = now - t_start
        if i >= warmup:
            durations.append(now - last)
        last = now
    return {
        "samples_per_s": t["batch_size"] / statistics.median(durations),
        "warmup_s": warm_s,
        "threads": torch.get_num_threads(),
        "batch": t["batch_size"],
    }


def _run(net, variant, data, steps, warmup, copies=1) -> dict:
    cmd = [
        sys.executable,
        __file__,
        "--child",
        net,
        variant,
        "--data",
        data,
        "--steps",
        str(steps),
        "--warmup",
        str(warmup),
    ]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True) for _ in range(copies)]
    outs = []
    for p in procs:
        out, _ = p.communicate()
        if p.returncode:
            raise SystemExit(f"{net} {variant} failed (exit {p.returncode})")
        outs.append(json.loads(out.strip().splitlines()[-1]))
    res = dict(outs[0])
    res["samples_per_s"] = sum(o["samples_per_s"] for o in outs)
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nets", nargs="+", default=["vgg", "alexnet"])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    ap.add_argument("--data", default="data/synthetic")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", default=None, help="also write the table as JSON here")
    ap.add_argument("--child", nargs=2, metavar=("NET", "VARIANT"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(*args.child, args.data, args.steps, args.warmup)))
        return
    from ellipsemap.host import NATIVE_BF16_FLAGS, cpu_flags, cpu_name

    flags = cpu_flags()
    native = [f for f in NATIVE_BF16_FLAGS if f in flags] or ["none"]
    print(
        f"CPU: {cpu_name()}, {os.cpu_count()} cores, AVX2 {'avx2' in flags}, "
        f"AVX-512 {'avx512f' in flags}, native bf16: {', '.join(native)}; "
        f"median of {args.steps} steps after {args.warmup}, best of {args.rounds} rounds",
        flush=True,
    )
    table = {}
    for net in args.nets:
        best = {}
        for _ in range(args.rounds):
            for v in args.variants:
                copies = 2 if v.endswith("x2") else 1
                r = _run(net, v, args.data, args.steps, args.warmup, copies)
                if v not in best or r["samples_per_s"] > best[v]["samples_per_s"]:
                    best[v] = r
                print(f"  {net} {v}: {r['samples_per_s']:.0f} samples/s", flush=True)
        table[net] = best
    print(
        f"\n{'net':8s} {'variant':11s} {'batch':>5s} {'threads':>7s} {'samples/s':>9s} "
        f"{'vs eager':>8s} {'warm-up s':>9s}"
    )
    for net, best in table.items():
        base = best.get("eager", {}).get("samples_per_s")
        for v, r in best.items():
            ratio = f"{r['samples_per_s'] / base:8.2f}" if base else f"{'':8s}"
            n = "1 x2" if v.endswith("x2") else str(r["threads"])
            print(
                f"{net:8s} {v:11s} {r['batch']:5d} {n:>7s} {r['samples_per_s']:9.1f} {ratio} "
                f"{r['warmup_s']:9.1f}"
            )
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"cpu": cpu_name(), "native_bf16": native, "table": table}, f, indent=1)


if __name__ == "__main__":
    main()
