#!/usr/bin/env python3
"""Check files against an ellipsemap bundle's MANIFEST.json (sha256 of every file). Stdlib only:
it runs before anything is installed.

    verify_manifest.py DIST                         # the bundle itself
    verify_manifest.py /opt/ellipsemap --only models/ config/   # an install, against its copy of the manifest
    verify_manifest.py /opt/ellipsemap --manifest dist/MANIFEST.json --only models/ config/

Exit 0 when every checked file is there with its sha256, 1 otherwise (each problem printed).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def problems(root: Path, manifest: dict, only=()) -> tuple[list[str], int]:
    found, checked = [], 0
    for rel, entry in manifest["files"].items():
        if only and not any(rel.startswith(p) for p in only):
            continue
        checked += 1
        p = root / rel
        if not p.is_file():
            found.append(f"{rel}: missing")
        elif p.stat().st_size != entry["bytes"] or sha256_file(p) != entry["sha256"]:
            found.append(f"{rel}: differs from the manifest (sha256 {entry['sha256'][:12]}...)")
    return found, checked


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", help="the folder whose files are checked")
    ap.add_argument("--manifest", help="the manifest (default: ROOT/MANIFEST.json)")
    ap.add_argument("--only", nargs="+", default=[], metavar="PREFIX", help="check only paths under these")
    ap.add_argument("-q", "--quiet", action="store_true")
    args = ap.parse_args(argv)
    root = Path(args.root)
    mpath = Path(args.manifest) if args.manifest else root / "MANIFEST.json"
    try:
        manifest = json.loads(mpath.read_text())
    except (OSError, ValueError) as err:
        print(f"verify_manifest: cannot read {mpath}: {err}", file=sys.stderr)
        return 1
    found, checked = problems(root, manifest, tuple(args.only))
    for line in found:
        print(f"verify_manifest: {root}/{line}", file=sys.stderr)
    if not found and not args.quiet:
        print(
            f"verify_manifest: {checked} files in {root} match {mpath.name} "
            f"(ellipsemap {manifest.get('version')}, {manifest.get('wheel')})"
        )
    return 1 if found or checked == 0 else 0


if __name__ == "__main__":
    sys.exit(main())
