"""`ellipsemap`: the user-facing commands. Stage scripts are Hydra apps, forwarded from here."""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

from ellipsemap.compose import compose_params
from ellipsemap.data.store import atomic_write_bytes, read_card

# name -> (module whose main() is a Hydra stage, one-line help)
STAGES = {
    "generate": (
        "ellipsemap.stages.generate",
        "generate the synthetic dataset (Hydra overrides: key=value ...)",
    ),
    "scenes": ("ellipsemap.stages.scenes", "generate the multi-object scenes of the one-pass detector"),
    "train": ("ellipsemap.stages.train", "train one CNN (model.name=alexnet|vgg, train.lr=..., profile=...)"),
    "train_scan": ("ellipsemap.stages.train_scan", "train the one-pass detector on the scenes (scan_net.*)"),
    "export": ("ellipsemap.stages.export", "export the trained nets to ONNX with their model cards"),
    "evaluate": ("ellipsemap.stages.evaluate", "every detector on the same scans: Table V, figures"),
    "legs": (
        "ellipsemap.stages.legs",
        "leg recall on labelled real scans, every detector through the runtime",
    ),
    "one_pass": (
        "ellipsemap.stages.one_pass",
        "the one-pass detector beside the per-segment VGG: recall by gap, time per scan",
    ),
    "sitl": ("ellipsemap.stages.sitl", "simulation in the loop: Tables VI-IX, multi-object scenes"),
    "package": (
        "ellipsemap.stages.package",
        "the deployable runtime bundle in dist/ (wheel, models, config, manifest)",
    ),
}


def _params(args) -> int:
    text = compose_params(args.overrides)
    if args.check:
        current = Path(args.output).read_text() if Path(args.output).exists() else ""
        if current != text:
            print(f"{args.output} is stale: run `ellipsemap params` (or `dvc exp run`)", file=sys.stderr)
            return 1
        print(f"{args.output} is up to date")
        return 0
    atomic_write_bytes(Path(args.output), lambda f: f.write(text.encode()))
    print(f"wrote {args.output}")
    return 0


def _card(args) -> int:
    try:
        card = read_card(args.root)
    except FileNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    brief = {k: card[k] for k in ("checksum", "n_scans", "seed", "generator_version")}
    brief["sensor"] = card["sensor"]["description"]
    brief["splits"] = {k: {"n": v["n"], "hits": v["hits"]} for k, v in card["splits"].items()}
    brief["storage"] = card["storage"]
    print(json.dumps(brief, indent=2))
    return 0


# name -> (module, function(argv) -> exit code, one-line help): commands with their own parser
TOOLS = {
    "replay": (
        "ellipsemap.runtime.replay.cli",
        "replay_main",
        "run the runtime over a ROS 1/2 bag or a CARMEN log; map as JSON lines and MarkerArray bag",
    ),
    "fig5": (
        "ellipsemap.stages.fig5",
        "main",
        "the paper's Fig. 5 from the train stages' curves: reports/figures/loss_curves.png",
    ),
    "bench": (
        "ellipsemap.sim.throughput",
        "bench_main",
        "end-to-end runtime benchmark (front end, detector, EKF) on simulated scans",
    ),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ellipsemap", description="Semantic situation awareness of ellipse shapes from a 2D LIDAR."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_) in STAGES.items():
        p = sub.add_parser(name, help=help_, add_help=False)
        p.add_argument("overrides", nargs=argparse.REMAINDER)
    for name, (_, _, help_) in TOOLS.items():
        p = sub.add_parser(name, help=help_, add_help=False)
        p.add_argument("args", nargs=argparse.REMAINDER)
    p = sub.add_parser("params", help="compose conf/ into params.yaml (what `dvc exp run` does)")
    p.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. profile=smoke")
    p.add_argument("--output", default="params.yaml")
    p.add_argument("--check", action="store_true", help="exit 1 if the file differs from conf/")
    p.set_defaults(func=_params)
    p = sub.add_parser("card", help="summarise a dataset's card")
    p.add_argument("root", nargs="?", default="data/synthetic")
    p.set_defaults(func=_card)
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    if argv and argv[0] in STAGES:
        module = importlib.import_module(STAGES[argv[0]][0])
        sys.argv = [f"ellipsemap {argv[0]}", *argv[1:]]
        module.main()
        return 0
    if argv and argv[0] in TOOLS:
        module, func, _ = TOOLS[argv[0]]
        return int(getattr(importlib.import_module(module), func)(argv[1:]) or 0)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
