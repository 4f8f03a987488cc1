"""The segmentation's breakpoint angles swept through the runtime on validation data (never test).

Each setting ``lambda[:lambda_join]`` builds ``SituationAwareness.from_model`` with
``perception.lambda_deg`` and ``perception.lambda_join_deg`` overridden (``none``: no rejoin) and
runs its real path (front end, segmentation, a detection per segment) over validation scenes and
single-object validation scans. Prints, per setting: scene recall and precision, the recall of
objects closer than 5 cm to a neighbour, the share of single scans found and their eq. (1) on the
scans every setting found; the setting in conf/runtime/perception.yaml is marked.

    python benchmarks/segmentation_sweep.py --model exports/vgg.onnx --scenes 600 --singles 2000
"""

from __future__ import annotations

import argparse

import numpy as np
from rich.console import Console
from rich.table import Table

from ellipsemap.data.scenes import read_scenes
from ellipsemap.data.store import SparseSplit
from ellipsemap.evaluation.one_pass import score_scenes, score_single
from ellipsemap.host import describe
from ellipsemap.runtime import SituationAwareness
from ellipsemap.runtime.config import load_runtime_config


def parse_setting(text: str) -> tuple[float, float | None]:
    split, _, join = text.partition(":")
    return float(split), None if join in ("", "none", "null") else float(join)


def label(setting) -> str:
    split, join = setting
    return f"{split:g} / {'none' if join is None else f'{join:g}'}"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="exports/vgg.onnx")
    p.add_argument("--data", default="data/synthetic")
    p.add_argument("--scenes-data", default="data/scenes")
    p.add_argument("--scenes", type=int, default=600)
    p.add_argument("--singles", type=int, default=2000)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--settings", nargs="+", default=["10:none", "17.5:none", "20:none", "20:8", "20:10"])
    args = p.parse_args(argv)

    settings = [parse_setting(s) for s in args.settings]
    perception = load_runtime_config()["perception"]
    current = (float(perception["lambda_deg"]), perception.get("lambda_join_deg"))
    scenes = read_scenes(args.scenes_data, "val", limit=args.scenes)
    split = SparseSplit.open(args.data, "val", limit=args.singles)
    scans, truth = split.gather(np.arange(len(split)), fill=np.nan)

    runtimes, multi = {}, {}
    for s in settings:
        sa = SituationAwareness.from_model(
            args.model, threads=args.threads, lambda_deg=s[0], lambda_join_deg=s[1]
        )
        runtimes[label(s)] = sa.detect
        multi[label(s)] = score_scenes(label(s), sa.detect, scenes)
    single = score_single(runtimes, scans, truth)

    table = Table(
        title=f"{args.model} on {len(scenes)} validation scenes and {len(scans)} single scans "
        f"({describe()}); * conf/runtime/perception.yaml"
    )
    columns = ("lambda / join (deg)", "recall", "precision", "recall < 5 cm", "single found", "eq. (1) m")
    for col in columns:
        table.add_column(col, justify="right")
    for s in settings:
        name = label(s)
        m, one = multi[name], single[name]
        near = [b for b in m.by_gap if b["hi"] <= 0.05 and b["objects"]]
        n_near = sum(b["objects"] for b in near)
        r_near = sum(b["recall"] * b["objects"] for b in near) / n_near if n_near else float("nan")
        table.add_row(
            name + (" *" if s == current else ""),
            f"{m.overall['recall']:.3f}",
            f"{m.overall['precision']:.3f}",
            f"{r_near:.3f} ({n_near})",
            f"{one['found']:.4f}",
            f"{one['loss_common']:.4f}",
        )
    Console().print(table)


if __name__ == "__main__":
    main()
