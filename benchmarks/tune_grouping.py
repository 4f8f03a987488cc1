"""The one-pass detector's grouping settings swept on validation scenes (never the test split).

The net runs once per scene (ONNX Runtime on the exported model); each setting then groups the
same votes, so the sweep costs the grouping alone. Prints recall, precision, their F1 and eq. (1)
of the found objects per setting, best F1 first, beside the setting in conf/scan_net/default.yaml.

    python benchmarks/tune_grouping.py --model exports/scan.onnx --scenes 1000
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np
import onnxruntime as ort
import yaml
from rich.console import Console
from rich.table import Table

from ellipsemap.data.scenes import read_scenes
from ellipsemap.evaluation.scenes import match_scene, summarise
from ellipsemap.grouping import GroupingConfig
from ellipsemap.host import describe


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="exports/scan.onnx")
    p.add_argument("--data", default="data/scenes")
    p.add_argument("--scenes", type=int, default=1000)
    p.add_argument("--threshold", type=float, nargs="+", default=[0.3, 0.5, 0.7])
    p.add_argument("--radius", type=float, nargs="+", default=[0.4, 0.7, 1.0, 1.3])
    p.add_argument("--min-reach", type=float, nargs="+", default=[0.03, 0.06])
    p.add_argument("--min-votes", type=int, nargs="+", default=[2, 3, 5])
    args = p.parse_args(argv)

    val = read_scenes(args.data, "val", limit=args.scenes)
    sess = ort.InferenceSession(args.model, providers=["CPUExecutionProvider"])
    names = [o.name for o in sess.get_outputs()]
    prob, votes = [], []
    for i in range(0, len(val), 256):
        a, b = sess.run(names, {sess.get_inputs()[0].name: val.ranges[i : i + 256]})
        prob.append(a)
        votes.append(b)
    prob, votes = np.concatenate(prob), np.concatenate(votes)
    current = yaml.safe_load(open("conf/scan_net/default.yaml"))["grouping"]
    rows = []
    grid = itertools.product(args.threshold, args.radius, args.min_reach, args.min_votes)
    for threshold, radius, min_reach, min_votes in grid:
        cfg = GroupingConfig.from_dict(
            {
                **current,
                "threshold": threshold,
                "radius": radius,
                "min_reach": min_reach,
                "min_votes": min_votes,
            }
        )
        m = summarise(
            [
                match_scene(prob[i], votes[i], val.ranges[i], val.owner[i], val.objects[i], cfg)
                for i in range(len(val))
            ]
        )
        f1 = 2 * m["recall"] * m["precision"] / (m["recall"] + m["precision"])
        rows.append((f1, m, cfg))
    rows.sort(key=lambda r: -r[0])
    table = Table(title=f"grouping on {len(val)} validation scenes ({describe()}); now: {current}")
    for col in ("threshold", "radius", "min_reach", "min_votes", "recall", "precision", "F1", "eq. (1) m"):
        table.add_column(col, justify="right")
    for f1, m, cfg in rows[:15]:
        table.add_row(
            f"{cfg.threshold:g}",
            f"{cfg.radius:g}",
            f"{cfg.min_reach:g}",
            str(cfg.min_votes),
            f"{m['recall']:.4f}",
            f"{m['precision']:.4f}",
            f"{f1:.4f}",
            f"{m['loss']:.4f}",
        )
    Console().print(table)


if __name__ == "__main__":
    main()
