"""Training throughput of the two nets: a bare torch loop (Adam, eq. 1 loss) on random inputs.

    .venv/bin/python benchmarks/bench_models.py --seconds 5 --batch 256

Prints, per net and precision (fp32, bf16 autocast), the training samples/s and the MACs and
parameters per scan. A script, not a test: numbers depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import contextlib
import time

import torch

from ellipsemap.learn.loss import characteristic_points_loss
from ellipsemap.learn.models import build_model, count_parameters


def bench(name, precision, n_beams, batch, seconds, warmup, device):
    torch.manual_seed(0)
    net = build_model(name, n_beams, head="log_radii", init="kaiming").to(device)
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    x = torch.rand(batch, 1, n_beams, device=device)
    y = torch.rand(batch, 5, device=device)
    ctx = (
        torch.autocast(device_type=device, dtype=torch.bfloat16)
        if precision == "bf16"
        else contextlib.nullcontext()
    )

    def step():
        opt.zero_grad(set_to_none=True)
        with ctx:
            loss = characteristic_points_loss(net(x), y)
        loss.backward()
        opt.step()
        return loss.detach()

    for _ in range(warmup):
        step()
    steps, t0 = 0, time.perf_counter()
    while True:
        loss = step()
        steps += 1
        if device == "cuda":
            torch.cuda.synchronize()
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            break
    return {
        "net": name,
        "precision": precision,
        "samples_per_s": steps * batch / elapsed,
        "steps": steps,
        "loss": loss.item(),
        "params": count_parameters(net),
        "macs_per_scan": net.macs_per_scan,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nets", nargs="+", default=["alexnet", "vgg"])
    ap.add_argument("--precisions", nargs="+", default=["fp32", "bf16"])
    ap.add_argument("--n-beams", type=int, default=1081)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--seconds", type=float, default=5.0, help="timed seconds per config")
    ap.add_argument("--warmup", type=int, default=2, help="untimed steps per config")
    ap.add_argument("--threads", type=int, default=None, help="torch intra-op threads")
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    print(
        f"torch {torch.__version__}, device {args.device}, threads {torch.get_num_threads()}, "
        f"batch {args.batch}, n_beams {args.n_beams}"
    )
    print(
        f"{'net':8s} {'prec':5s} {'samples/s':>10s} {'steps':>6s} {'params':>10s} "
        f"{'MMACs/scan':>11s} {'GMAC/s fwd':>11s}"
    )
    for name in args.nets:
        for precision in args.precisions:
            r = bench(name, precision, args.n_beams, args.batch, args.seconds, args.warmup, args.device)
            print(
                f"{r['net']:8s} {r['precision']:5s} {r['samples_per_s']:10.1f} {r['steps']:6d} "
                f"{r['params']:10d} {r['macs_per_scan'] / 1e6:11.2f} "
                f"{r['samples_per_s'] * r['macs_per_scan'] / 1e9:11.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
