"""The runtime's import layers go one way: ``replay -> ros -> runtime core``. The ROS glue never
imports the replay, and the core (``runtime/*.py``, ``perception/``, ``mapping/``, ``geometry.py``,
``sensor.py``) imports neither. Read from the source (an AST walk: an import inside a function
counts), directly and through whatever else a module imports."""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))

from stage_deps import SRC, imported, module_file  # noqa: E402

PKG = SRC / "ellipsemap"
ROS, REPLAY = "ellipsemap.runtime.ros", "ellipsemap.runtime.replay"


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, source: str | None = None) -> set[str]:
    return imported(path, source)


@functools.lru_cache(maxsize=None)
def _imports_of(path: Path) -> frozenset[str]:
    return frozenset(imports(path))


def closure(path: Path) -> set[str]:
    """Every ellipsemap module importing ``path`` runs: its imports, theirs, and their packages."""
    seen, todo = set(), [module_name(path)]
    while todo:
        name = todo.pop()
        parts = name.split(".")
        for i in range(1, len(parts) + 1):  # importing a.b.c runs a/__init__ and a/b/__init__
            prefix = ".".join(parts[:i])
            file = module_file(prefix)
            if file is not None and prefix not in seen:
                seen.add(prefix)
                todo += _imports_of(file)
    return seen


def inside(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def files(*where: str) -> list[Path]:
    out = []
    for w in where:
        path = PKG / w
        out += sorted(path.rglob("*.py")) if path.is_dir() else [path]
    return out


ROS_FILES = files("runtime/ros")
CORE = ("perception", "mapping", "geometry.py", "sensor.py")
CORE_FILES = sorted((PKG / "runtime").glob("*.py")) + files(*CORE)  # runtime/*.py: not its subpackages


def rel(path: Path) -> str:
    return str(path.relative_to(SRC))


def test_the_layers_are_where_the_test_looks():
    assert len(ROS_FILES) >= 4 and all(p.exists() for p in CORE_FILES)
    assert {"frames.py", "poses.py", "situation_awareness.py"} <= {p.name for p in CORE_FILES}


@pytest.mark.parametrize("path", ROS_FILES, ids=rel)
def test_ros_never_imports_the_replay(path):
    direct = sorted(n for n in imports(path) if inside(n, REPLAY))
    assert direct == [], f"{rel(path)} imports {direct}"
    through = sorted(n for n in closure(path) if inside(n, REPLAY))
    assert through == [], f"importing {rel(path)} runs {through}"


@pytest.mark.parametrize("path", CORE_FILES, ids=rel)
def test_the_runtime_core_imports_neither_ros_nor_the_replay(path):
    direct = sorted(n for n in imports(path) if inside(n, ROS) or inside(n, REPLAY))
    assert direct == [], f"{rel(path)} imports {direct}"
    through = sorted(n for n in closure(path) if inside(n, ROS) or inside(n, REPLAY))
    assert through == [], f"importing {rel(path)} runs {through}"


def test_the_walk_sees_every_form_of_import():
    """``import a.b``, ``from a import b``, relative and function-local imports all count."""
    source = (
        "import ellipsemap.runtime.replay.bag\n"
        "from ellipsemap.runtime import ros\n"
        "def f():\n"
        "    from ..replay.types import ScanFrame\n"
    )
    found = imports(PKG / "runtime" / "ros" / "example.py", source)  # as if it were in runtime/ros/
    assert {
        "ellipsemap.runtime.replay.bag",
        "ellipsemap.runtime.ros",
        "ellipsemap.runtime.replay.types",
    } <= found
