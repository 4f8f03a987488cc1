"""The ellipsemap source files each DVC stage runs, found by walking the imports (an AST walk,
so a module imported inside a function counts), and dvc.yaml's `deps` rewritten to them.

    python scripts/stage_deps.py            # print each stage's source files
    python scripts/stage_deps.py --write    # rewrite the src/ deps of dvc.yaml's stages

A package whose every file a stage runs is listed as its folder. tests/test_dvc_deps.py checks
that dvc.yaml agrees.
"""

from __future__ import annotations

import argparse
import ast
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"


def module_file(name: str) -> Path | None:
    base = SRC / Path(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.exists():
            return path
    return None


def imported(path: Path, source: str | None = None) -> set[str]:
    """ellipsemap modules named by the imports of one file (``source``: its text, else read),
    anywhere in it (``from a import b``: ``a``, and ``a.b`` where that is a module; relative
    imports resolved)."""
    tree = ast.parse(path.read_text() if source is None else source, str(path))
    package = ".".join(path.relative_to(SRC).with_suffix("").parts[:-1])
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{parent}.{base}" if base else parent
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names)
    return {n for n in names if n.split(".")[0] == "ellipsemap" and module_file(n) is not None}


def closure(module: str) -> set[Path]:
    """Every source file ``module`` runs: its imports, theirs, and each package's __init__."""
    seen, todo = set(), [module]
    while todo:
        name = todo.pop()
        parts = name.split(".")
        for i in range(1, len(parts) + 1):  # importing a.b.c runs a/__init__ and a/b/__init__
            path = module_file(".".join(parts[:i]))
            if path is not None and path not in seen:
                seen.add(path)
                todo += imported(path)
    return seen


def nonempty(path: Path) -> bool:
    """An empty __init__.py changes nothing a stage computes; it is not listed."""
    return path.name != "__init__.py" or bool(path.read_text().strip())


def listed_sources(deps: list[str]) -> set[Path]:
    """The (non-empty) source files a stage's ``deps`` name, folders expanded."""
    out = set()
    for dep in deps:
        if dep.startswith("src/"):
            path = REPO / dep
            out.update(path.rglob("*.py") if path.is_dir() else [path])
    return {p for p in out if nonempty(p)}


def stage_deps(module: str) -> list[str]:
    """dvc.yaml's src/ deps for a stage whose entry point is ``module``: files, and folders
    whose every (non-empty) file it runs."""
    files = {p for p in closure(module) if nonempty(p)}
    out = set(files)
    for folder in sorted({p.parent for p in files} - {SRC / "ellipsemap"}):
        inside = {p for p in folder.rglob("*.py") if nonempty(p)}
        if inside and inside <= files and all(p.parent == folder for p in inside):
            out = (out - inside) | {folder}
    return sorted(str(p.relative_to(REPO)) for p in out)


def rewrite(text: str) -> str:
    """dvc.yaml with each stage's src/ deps replaced by :func:`stage_deps` (other deps kept)."""
    lines, out, stage, i = text.splitlines(), [], None, 0
    while i < len(lines):
        line = lines[i]
        if m := re.match(r"^  (\w+):$", line):
            stage = m.group(1)
        if line.strip() == "deps:" and stage != "package":
            indent = line[: len(line) - len(line.lstrip())] + "  "
            out.append(line)
            i += 1
            others = []
            while i < len(lines) and lines[i].startswith(indent + "- "):
                dep = lines[i].strip()[2:]
                if not dep.startswith("src/"):
                    others.append(dep)
                i += 1
            out += [f"{indent}- {d}" for d in stage_deps(f"ellipsemap.stages.{stage}") + others]
            continue
        out.append(line)
        i += 1
    return "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="rewrite dvc.yaml in place")
    args = ap.parse_args()
    path = REPO / "dvc.yaml"
    if args.write:
        path.write_text(rewrite(path.read_text()))
        print(f"rewrote the src/ deps of {path}")
        return
    for stage in ("generate", "train", "fig5", "export", "evaluate", "sitl"):
        print(stage, *stage_deps(f"ellipsemap.stages.{stage}"), sep="\n  ")


if __name__ == "__main__":
    main()
