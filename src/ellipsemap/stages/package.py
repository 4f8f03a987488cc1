"""DVC stage `package`: the deployable runtime bundle in `package.out` (`dist/`, see ellipsemap.bundle).

python -m ellipsemap.stages.package                        # exports/vgg.onnx -> dist/
python -m ellipsemap.stages.package package.nets=[alexnet,vgg] package.out=/tmp/dist
"""

from __future__ import annotations

import logging

from ellipsemap.bundle import build_bundle
from ellipsemap.compose import stage

log = logging.getLogger("ellipsemap.package")


@stage
def main(cfg):
    p = cfg.package
    manifest = build_bundle(
        p.out,
        exports=cfg.paths.exports,
        nets=list(p.nets),
        runtime_config=p.runtime_config,
        deploy=p.deploy,
        default_net=p.default_net,
    )
    total = sum(f["bytes"] for f in manifest["files"].values())
    for rel, f in manifest["files"].items():
        log.info("  %-44s %10s  %s", rel, f"{f['bytes']:,}", f["sha256"][:12])
    src = manifest["source"]
    log.info(
        "wrote %s: %d files, %.1f MB; wheel %s; models %s (default %s); source %s%s",
        p.out,
        len(manifest["files"]),
        total / 1e6,
        manifest["wheel"],
        ", ".join(manifest["models"]),
        manifest["default_model"],
        (src.get("git_commit") or "?")[:12],
        " (dirty)" if src.get("dirty") else "",
    )
    log.info(
        "runtime requirements: %s (+ replay: %s)",
        ", ".join(manifest["requires"]),
        ", ".join(manifest["extras"]["replay"]),
    )


if __name__ == "__main__":
    main()
