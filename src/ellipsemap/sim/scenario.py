"""Scenarios as config: ``conf/sim/scenario/<name>.yaml``, and the sweeps of the paper's tables.

A scenario file is a mapping (see the files for every key): ``description``, ``duration`` (s),
``rate_hz``, ``noise_sd`` (m), ``robot``, ``mount``, ``objects``, ``walls``, ``floor``, optionally
``sensor`` (the sensor group's keys; default the UTM-30LX), ``trajectories`` (named trajectory
mappings an object's ``trajectory`` may name by key) and ``sweeps``:

    sweeps:
      table6: {set: objects.0.psi_deg, label: psi, values: [0, 30, -30, ...]}

expands to the scenarios ``table6/psi=0``, ``table6/psi=30``, ... (the file's scenario with the
dotted key set to each value). ``load_scenario("table6/psi=20")`` works for any value, listed or
not, and ``table6/psi:20`` is the same name where an ``=`` is awkward (a Hydra or DVC override:
``sim.scenario=table6/psi:20``, or quote it: ``'sim.scenario="table6/psi=20"'``).
Names: the file stems plus every sweep's expansions (:func:`list_scenarios`).
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ellipsemap.compose import conf_dir
from ellipsemap.sensor import LidarGeometry
from ellipsemap.sim.world import World

__all__ = [
    "Scenario",
    "scenario_dir",
    "load_scenario",
    "list_scenarios",
    "list_sweeps",
    "sweep",
    "scenario_from_dict",
]

_SCENARIO_KEYS = {
    "name",
    "description",
    "duration",
    "rate_hz",
    "noise_sd",
    "robot",
    "mount",
    "objects",
    "walls",
    "floor",
    "sensor",
    "trajectories",
    "sweeps",
}


@dataclass
class Scenario:
    """A named world with its default duration (s) and scan rate (Hz); ``spec`` is the mapping
    it was built from (after sweep values were set)."""

    name: str
    world: World
    duration: float = 60.0
    rate_hz: float = 20.0
    description: str = ""
    spec: dict = field(default_factory=dict, repr=False)


def scenario_dir() -> Path:
    """``$ELLIPSEMAP_SCENARIOS``, else ``<conf>/sim/scenario`` (see ``ellipsemap.compose.conf_dir``)."""
    if os.environ.get("ELLIPSEMAP_SCENARIOS"):
        return Path(os.environ["ELLIPSEMAP_SCENARIOS"]).resolve()
    return conf_dir() / "sim" / "scenario"


def _read(path: Path) -> dict:
    with open(path) as f:
        d = yaml.safe_load(f) or {}
    if not isinstance(d, dict):
        raise ValueError(f"{path}: a scenario file must be a mapping")
    return d


def _files(root=None) -> dict[str, Path]:
    root = Path(root) if root is not None else scenario_dir()
    return {p.stem: p for p in sorted(root.glob("*.yaml"))}


def _fmt(v) -> str:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return str(v)
    return f"{v:g}"


def _set(d, dotted: str, value):
    """Set ``d[a][b][0]...`` for ``dotted = "a.b.0..."`` (integers index lists)."""
    parts = dotted.split(".")
    node = d
    for i, part in enumerate(parts):
        key = int(part) if isinstance(node, list) else part
        if i == len(parts) - 1:
            node[key] = value
            return
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError) as err:
            raise ValueError(f"sweep key {dotted!r}: no {'.'.join(parts[: i + 1])!r}") from err


def _sweeps(root=None) -> dict[str, tuple[Path, dict]]:
    found = {}
    for stem, path in _files(root).items():
        for sweep_name, spec in (_read(path).get("sweeps") or {}).items():
            if sweep_name in found:
                raise ValueError(f"sweep {sweep_name!r} is defined in {found[sweep_name][0]} and {path}")
            if sweep_name in _files(root):
                raise ValueError(f"sweep {sweep_name!r} in {path} has the name of a scenario file")
            missing = {"set", "label", "values"} - set(spec)
            if missing:
                raise ValueError(f"sweep {sweep_name!r} in {path}: missing {sorted(missing)}")
            found[sweep_name] = (path, spec)
    return found


def scenario_from_dict(
    d: dict, name: str = "", *, geometry: LidarGeometry | None = None, overrides: dict | None = None
) -> Scenario:
    """Build a scenario from its mapping; ``overrides`` sets dotted keys first."""
    d = copy.deepcopy(dict(d))
    for k, v in (overrides or {}).items():
        _set(d, k, v)
    extra = set(d) - _SCENARIO_KEYS
    if extra:
        raise ValueError(
            f"scenario {name or d.get('name', '')!r}: unknown keys {sorted(extra)} "
            f"(allowed: {sorted(_SCENARIO_KEYS)})"
        )
    world = World.from_dict(
        {k: d[k] for k in ("robot", "mount", "objects", "walls", "floor", "sensor", "noise_sd") if k in d},
        geometry=geometry,
        trajectories=d.get("trajectories"),
    )
    duration, rate = float(d.get("duration", 60.0)), float(d.get("rate_hz", 20.0))
    if not (math.isfinite(duration) and duration >= 0 and math.isfinite(rate) and rate > 0):
        raise ValueError(f"scenario {name!r}: duration={duration!r} must be >= 0 and rate_hz={rate!r} > 0")
    return Scenario(
        name or str(d.get("name", "")), world, duration, rate, str(d.get("description", "")).strip(), d
    )


def load_scenario(
    name_or_path, *, geometry: LidarGeometry | None = None, overrides: dict | None = None, root=None
) -> Scenario:
    """A scenario by name (``"paper"``, ``"multi"``, ``"table6/psi=45"``, ...), by YAML path, or
    from a mapping. ``geometry`` replaces the scenario's sensor; ``root`` the scenario folder."""
    if isinstance(name_or_path, Scenario):
        return name_or_path
    if isinstance(name_or_path, dict):
        return scenario_from_dict(name_or_path, geometry=geometry, overrides=overrides)
    text = str(name_or_path)
    path = Path(text)
    if text.endswith((".yaml", ".yml")) or path.is_file():
        if not path.is_file():
            raise FileNotFoundError(f"no scenario file {path}")
        return scenario_from_dict(_read(path), path.stem, geometry=geometry, overrides=overrides)
    files = _files(root)
    if text in files:
        return scenario_from_dict(_read(files[text]), text, geometry=geometry, overrides=overrides)
    if "/" in text:
        family, _, setting = text.partition("/")
        sweeps = _sweeps(root)
        label, eq, value = setting.partition("=") if "=" in setting else setting.partition(":")
        if family in sweeps and eq:
            path, spec = sweeps[family]
            if label != spec["label"]:
                raise KeyError(f"scenario {text!r}: sweep {family!r} sets {spec['label']!r}, not {label!r}")
            d = _read(path)
            d.pop("sweeps", None)
            parsed = yaml.safe_load(value)
            _set(d, spec["set"], parsed)
            return scenario_from_dict(
                d, f"{family}/{label}={_fmt(parsed)}", geometry=geometry, overrides=overrides
            )
    raise KeyError(f"unknown scenario {text!r}; known: {', '.join(list_scenarios(root))}")


def list_sweeps(root=None) -> dict[str, list[str]]:
    """``{sweep: [scenario names]}``, e.g. ``{"table6": ["table6/psi=0", ...], ...}``."""
    return {
        name: [f"{name}/{spec['label']}={_fmt(v)}" for v in spec["values"]]
        for name, (_, spec) in _sweeps(root).items()
    }


def list_scenarios(root=None) -> list[str]:
    """Every scenario name: the files, then each sweep's expansions."""
    names = list(_files(root))
    for expanded in list_sweeps(root).values():
        names += expanded
    return names


def sweep(name: str, *, geometry: LidarGeometry | None = None, root=None) -> list[Scenario]:
    """The scenarios of one sweep (``"table6"`` ... ``"table9"``), in the file's order."""
    sweeps = list_sweeps(root)
    if name not in sweeps:
        raise KeyError(f"unknown sweep {name!r}; known: {sorted(sweeps)}")
    return [load_scenario(n, geometry=geometry, root=root) for n in sweeps[name]]
