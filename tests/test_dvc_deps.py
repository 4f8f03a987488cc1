"""Each DVC stage depends on exactly the source it runs (scripts/stage_deps.py walks the imports,
at the top or inside a function): a missing dep would leave a stale output after a code change,
an extra one reruns the stage for nothing."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))

from stage_deps import closure, listed_sources, nonempty  # noqa: E402

STAGES = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]


def entry(stage: dict) -> str:
    cmd = stage.get("cmd") or stage["do"]["cmd"]
    return cmd.split("-m ", 1)[1].split()[0]


def rel(paths) -> list[str]:
    return sorted(str(p.relative_to(REPO)) for p in paths)


@pytest.mark.parametrize("name", [n for n in STAGES if n != "package"])
def test_a_stage_depends_on_the_code_it_runs_and_nothing_else(name):
    stage = STAGES[name]
    wanted = {p for p in closure(entry(stage)) if nonempty(p)}
    listed = listed_sources(stage.get("deps") or stage["do"]["deps"])
    assert rel(wanted - listed) == [], (
        f"{name}: missing from its deps: run python scripts/stage_deps.py --write"
    )
    assert rel(listed - wanted) == [], (
        f"{name}: it never imports these: run python scripts/stage_deps.py --write"
    )


def test_the_import_walk_follows_lazy_imports_and_packages():
    """The train stage imports the trainer inside functions (stages/train.py imports learn/fit.py,
    which imports learn/module.py, each in a function); the walk still finds them. The sitl stage
    runs the runtime and the packages' __init__ files that importing it runs, and no torch."""
    train = rel(closure("ellipsemap.stages.train"))
    assert "src/ellipsemap/learn/fit.py" in train and "src/ellipsemap/learn/module.py" in train
    found = rel(closure("ellipsemap.stages.sitl"))
    assert "src/ellipsemap/runtime/situation_awareness.py" in found
    assert "src/ellipsemap/runtime/__init__.py" in found and "src/ellipsemap/sim/campaign.py" in found
    assert "src/ellipsemap/learn/module.py" not in found  # no torch in the sitl stage


def test_the_package_stage_ships_the_whole_source_tree():
    """The bundle's wheel is built from src/ellipsemap and its metadata carries the README."""
    deps = STAGES["package"]["deps"]
    assert "src/ellipsemap" in deps and "pyproject.toml" in deps and "README.md" in deps
