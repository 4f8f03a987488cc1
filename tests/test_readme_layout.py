"""The README's layout block is the tree: every folder it names exists, and every top-level folder
of the repository and package of src/ellipsemap is named in it."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def layout_block() -> list[str]:
    text = (REPO / "README.md").read_text()
    block = text.split("## Layout", 1)[1].split("```", 2)[1]
    return [line.split()[0] for line in block.strip().splitlines() if line.strip()]


def tracked_dirs() -> set[str]:
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout
    return {f.split("/")[0] for f in files.splitlines() if "/" in f and not f.startswith(".")}


def test_every_folder_the_readme_names_exists():
    for entry in layout_block():
        assert (REPO / entry).is_dir(), f"README layout names {entry}, which is not a folder"


def test_every_folder_and_package_is_in_the_readme():
    named = {e.rstrip("/") for e in layout_block()}
    for top in tracked_dirs() - {"src", "reports", "metrics", "exports", "data", "models", "constraints"}:
        assert top in named, f"{top}/ is missing from the README's layout"
    for pkg in sorted(p for p in (REPO / "src" / "ellipsemap").iterdir() if (p / "__init__.py").exists()):
        name = f"src/ellipsemap/{pkg.name}"
        assert name in named, f"{name}/ is missing from the README's layout"


def test_no_round_of_work_is_named_in_the_docs_code_or_config():
    pattern = re.compile(r"session [0-9]|since session", re.I)
    for root in ("README.md", "docs", "src", "conf"):
        paths = [REPO / root] if root.endswith(".md") else (REPO / root).rglob("*")
        for path in paths:
            if path.is_file() and path.suffix in (".md", ".py", ".yaml"):
                for n, line in enumerate(path.read_text().splitlines(), 1):
                    assert not pattern.search(line), f"{path.relative_to(REPO)}:{n}: {line.strip()}"
