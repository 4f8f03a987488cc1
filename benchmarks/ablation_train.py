"""Training ablation at a fixed wall-clock budget: which choices make the shape learnable.

    python benchmarks/ablation_train.py                 # every row of ablation_train.yaml
    python benchmarks/ablation_train.py recipe miss_far # some rows

Each row is a real `python -m ellipsemap.stages.train` run (the laptop profile, the same dataset at
``paths.data``, the same budget, ``threads`` cores each, ``parallel`` rows at once) into
``models/ablation/<row>/``; a row whose metrics exist is not run again (delete its folder to
redo it). Then every row's best checkpoint is evaluated on the first ``n_breakdown`` test
scans: eq. (1), its symmetric form, and the median error of the centre, rx, ry and psi (modulo
pi, over scans with rx/ry >= 1.2 where psi is defined enough to measure).

Writes ``metrics/ablation.json`` and ``reports/ablation.md``. Needs the dataset (`dvc repro
generate`). Rows trained at once share the machine: compare rows by the samples each saw too.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
SPEC = Path(__file__).with_suffix(".yaml")
WORK = ROOT / "models" / "ablation"


def row_net(spec, name) -> str:
    """A row's net: its own ``net`` (a row written as ``{net: alexnet, overrides: [...]}``),
    else the spec's."""
    row = spec["rows"][name]
    return row.get("net", spec["net"]) if isinstance(row, dict) else spec["net"]


def row_overrides(spec, name) -> list:
    row = spec["rows"][name]
    return list(row.get("overrides", [])) if isinstance(row, dict) else list(row)


def run_row(name, overrides, spec):
    out = WORK / name
    net = row_net(spec, name)
    metrics = out / "metrics" / f"train_{net}.json"
    if metrics.exists():
        return None
    cmd = [
        sys.executable,
        "-m",
        "ellipsemap.stages.train",
        f"model.name={net}",
        f"train.max_time.{net}={spec['minutes']}",
        f"train.threads={spec['threads']}",
        "train.progress_bar=0",
        f"paths.models={out}/models",
        f"paths.metrics={out}/metrics",
        f"paths.figures={out}/figures",
        *spec.get("base", []),
        *overrides,
    ]
    out.mkdir(parents=True, exist_ok=True)
    log = open(out / "train.log", "w")
    return subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)


def batch_size(spec, name) -> int:
    """The row's training batch: its ``train.batch_size`` override, else conf/train/default.yaml's."""
    for o in [*spec.get("base", []), *row_overrides(spec, name)][::-1]:
        if o.startswith("train.batch_size="):
            return int(o.split("=", 1)[1])
    return int(yaml.safe_load((ROOT / "conf" / "train" / "default.yaml").read_text())["batch_size"])


def singular_probe(net, n_noise: int = 8, seed: int = 0):
    """psi errors (deg, modulo pi) at the paper's singular orientation: an rx = 0.35, ry = 0.175 m
    ellipse at psi = 90 deg in the sensor frame, centred 2, 3 or 4 m away at bearings -60 ... 60
    deg, ``n_noise`` draws of 0.01 m range noise each."""
    import torch

    from ellipsemap.sensor import LidarGeometry

    g, rng = LidarGeometry(), np.random.default_rng(seed)
    ellipses = [
        [r * np.cos(b), r * np.sin(b), np.pi / 2, 0.35, 0.175]
        for r in (2.0, 3.0, 4.0)
        for b in np.radians([-60, -30, 0, 30, 60])
    ]
    clean = np.repeat(g.cast_each(np.array(ellipses)), n_noise, axis=0)
    scans = clean + rng.normal(0, 0.01, clean.shape)
    with torch.no_grad():
        psi = net(torch.as_tensor(scans, dtype=torch.float32)).numpy()[:, 2].astype(np.float64)
    return np.degrees(np.abs((psi - np.pi / 2 + np.pi / 2) % np.pi - np.pi / 2))


def breakdown(name, spec, scans, target):
    import torch

    from ellipsemap.evaluation.errors import parameter_errors, per_scan
    from ellipsemap.learn.module import load_detector

    out = WORK / name
    net_name = row_net(spec, name)
    ckpt = out / "models" / net_name / "best.ckpt"
    net = load_detector(ckpt)
    with torch.no_grad():
        pred = np.concatenate(
            [net(torch.as_tensor(scans[i : i + 1000])).numpy() for i in range(0, len(scans), 1000)]
        ).astype(np.float64)
    s = per_scan(pred, target)
    err = np.abs(parameter_errors(pred, target))
    elongated = target[:, 3] >= 1.2 * target[:, 4]
    at90 = singular_probe(net)
    m = json.loads((out / "metrics" / f"train_{net_name}.json").read_text())
    return {
        "net": net_name,
        "overrides": row_overrides(spec, name),
        "test_loss": m["test"]["loss"],
        "test_loss_symmetric": m["test"]["loss_symmetric"],
        "steps": m["steps"],
        "samples": m.get("samples_seen", m["steps"] * batch_size(spec, name)),
        "train_seconds": m["train_seconds"],
        "breakdown": {
            "loss": float(s["loss"].mean()),
            "loss_symmetric": float(s["loss_symmetric"].mean()),
            "centre_median_m": float(np.median(np.hypot(err[:, 0], err[:, 1]))),
            "rx_median_m": float(np.median(err[:, 3])),
            "ry_median_m": float(np.median(err[:, 4])),
            "psi_median_deg": float(np.degrees(np.median(err[elongated, 2]))),
            "psi_at_90_median_deg": float(np.median(at90)),
            "psi_at_90_over_20deg": float(np.mean(at90 > 20)),
            "n": int(len(target)),
        },
    }


def main(argv):
    spec = yaml.safe_load(SPEC.read_text())
    rows = argv or list(spec["rows"])
    unknown = [r for r in rows if r not in spec["rows"]]
    if unknown:
        sys.exit(f"unknown rows {unknown}; {SPEC.name} has {list(spec['rows'])}")
    pending, running = list(rows), []
    t0 = time.time()
    while pending or running:
        while pending and len(running) < spec["parallel"]:
            name = pending.pop(0)
            proc = run_row(name, row_overrides(spec, name), spec)
            if proc is not None:
                running.append((name, proc))
                print(f"[{time.time() - t0:6.0f} s] started {name}", flush=True)
        for name, proc in list(running):
            if proc.poll() is not None:
                running.remove((name, proc))
                print(f"[{time.time() - t0:6.0f} s] {name} exited {proc.returncode}", flush=True)
                if proc.returncode:
                    print((WORK / name / "train.log").read_text()[-3000:], file=sys.stderr)
        time.sleep(2)

    from ellipsemap.data.store import SparseSplit

    test = SparseSplit.open(ROOT / "data" / "synthetic", "test", limit=spec["n_breakdown"])
    scans, target = test.gather(np.arange(len(test)), fill=np.nan)
    target = target.astype(np.float64)
    results_path = ROOT / "metrics" / "ablation.json"
    # rows run before (their folders may be gone) stay, as long as the spec still has them
    results = json.loads(results_path.read_text()).get("rows", {}) if results_path.exists() else {}
    results = {k: v for k, v in results.items() if k in spec["rows"]}
    for name in spec["rows"]:
        if (WORK / name / "metrics" / f"train_{row_net(spec, name)}.json").exists():
            results[name] = breakdown(name, spec, scans, target)
    results = {k: results[k] for k in spec["rows"] if k in results}
    meta = {
        "net": spec["net"],
        "minutes": spec["minutes"],
        "threads": spec["threads"],
        "parallel": spec["parallel"],
        "base": spec.get("base", []),
    }
    from ellipsemap.data.store import atomic_write_json

    atomic_write_json(results_path, {"setup": meta, "rows": results})
    lines = [
        f"# Training ablation ({spec['net']} unless a row says, {spec['minutes']} min each, "
        f"{spec['threads']} thread(s), "
        f"{spec['parallel']} rows at once, laptop profile)",
        "",
        "Written by `python benchmarks/ablation_train.py`. Test split: eq. (1) on the first "
        f"{spec['n_breakdown']} test scans; median errors (psi modulo pi, rx/ry >= 1.2). Every row "
        f"starts from `{' '.join(spec.get('base', []))}` (the recipe before this ablation), then its "
        "overrides; samples = steps x batch size.",
        "",
        "psi at 90: the median psi error (deg) at the paper's singular orientation, and the share of "
        "errors over 20 deg (`singular_probe`: 120 scans of an rx = 0.35, ry = 0.175 m ellipse at psi = "
        "90 deg, 2-4 m away, bearings -60 ... 60 deg).",
        "",
        "| row | net | overrides | samples | eq. (1) m | symmetric m | centre cm | rx cm | ry cm | psi deg "
        "| psi at 90 deg | > 20 deg |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in results.items():
        b = r["breakdown"]
        lines.append(
            f"| {name} | {r['net']} | {' '.join(r['overrides']) or '(the recipe)'} | {r['samples']:,} | "
            f"{b['loss']:.4f} | {b['loss_symmetric']:.4f} | {100 * b['centre_median_m']:.1f} | "
            f"{100 * b['rx_median_m']:.1f} | {100 * b['ry_median_m']:.1f} | {b['psi_median_deg']:.1f} | "
            f"{b['psi_at_90_median_deg']:.1f} | {100 * b['psi_at_90_over_20deg']:.0f}% |"
        )
    out = ROOT / "reports" / "ablation.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main(sys.argv[1:])
