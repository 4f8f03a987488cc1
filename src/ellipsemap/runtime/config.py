"""The runtime configuration: the YAML files of ``conf/runtime/`` (no Hydra on the robot)."""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml

from ellipsemap.compose import conf_dir
from ellipsemap.settings import check_kinds

SECTIONS = ("perception", "mapping", "detector", "input", "grouping")


def default_runtime_dir() -> Path:
    """``<conf>/runtime`` (``$ELLIPSEMAP_CONF``, ``./conf`` or the checkout's), else the deployed
    bundle's ``config/runtime`` beside its virtual environment (``/opt/ellipsemap``)."""
    here = conf_dir() / "runtime"
    bundle = Path(sys.prefix).parent / "config" / "runtime"
    return here if here.is_dir() or not bundle.is_dir() else bundle


def load_runtime_config(directory=None) -> dict:
    """``{section: dict}`` for every ``<section>.yaml`` in ``directory`` (a missing file: an empty
    section). A directory that does not exist is an error: the code holds no defaults."""
    directory = Path(directory) if directory else default_runtime_dir()
    if not directory.is_dir():
        raise FileNotFoundError(
            f"no runtime config at {directory}: pass config_dir=<folder with perception.yaml, mapping.yaml, "
            "detector.yaml, input.yaml> or set ELLIPSEMAP_CONF to a folder holding runtime/ "
            "(the repo's conf/)"
        )
    out = {}
    for section in SECTIONS:
        path = directory / f"{section}.yaml"
        out[section] = (yaml.safe_load(path.read_text()) or {}) if path.exists() else {}
    return out


def apply_overrides(config: dict, overrides: dict, known: dict) -> dict:
    """Put each ``key=value`` override into the section that knows the key.

    ``known``: ``{section: set of keys}``. ``section__key`` (or ``section.key`` in a dict)
    picks a section explicitly. An unknown key is an error listing the known ones.
    """
    out = {s: dict(v) for s, v in config.items()}
    for key, value in overrides.items():
        if "__" in key or "." in key:
            section, _, name = key.replace("__", ".").partition(".")
        else:
            owners = [s for s, keys in known.items() if key in keys]
            if len(owners) != 1:
                listing = "; ".join(f"{s}: {', '.join(sorted(k))}" for s, k in known.items())
                why = "is ambiguous" if owners else "is not a runtime setting"
                raise ValueError(f"override {key!r} {why}. Known settings: {listing}")
            section, name = owners[0], key
        if section not in known or name not in known[section]:
            raise ValueError(f"override {key!r}: {section!r} has no setting {name!r}")
        out.setdefault(section, {})[name] = value
    return out


DETECTOR_NOISE = ("card", "card_polar", "mapping")


def _items(value) -> list:
    """The items of a list-like setting (a list, a tuple, an OmegaConf ListConfig), else [None]."""
    try:
        return list(value)
    except TypeError:
        return [None]


@dataclass(frozen=True)
class DetectorConfig:
    """The ONNX detector at run time (``conf/runtime/detector.yaml``): every key required, the
    code holds no default for them (the YAML says what each one means)."""

    threads: int
    providers: tuple | None
    optimization: str
    min_radius: float
    max_batch: int
    log_severity: int
    noise: str

    def __post_init__(self):
        check_kinds(self, "detector")
        providers = () if self.providers is None else self.providers  # none: the CPU
        if isinstance(providers, str) or not all(isinstance(p, str) for p in _items(providers)):
            raise ValueError(
                f"detector.providers={self.providers!r} must be a list of ONNX Runtime provider names, "
                "e.g. [CPUExecutionProvider]"
            )
        object.__setattr__(self, "providers", tuple(providers))
        if self.threads < 0 or self.max_batch < 1 or not self.min_radius > 0:
            raise ValueError(
                f"detector.threads={self.threads} must be >= 0 (0 = ONNX Runtime's default), "
                f"max_batch={self.max_batch} >= 1 and min_radius={self.min_radius} > 0"
            )
        if not 0 <= self.log_severity <= 4:
            raise ValueError(
                f"detector.log_severity={self.log_severity} must lie in 0..4 (0 verbose, 3 errors only)"
            )
        if self.noise not in DETECTOR_NOISE:
            raise ValueError(f"detector.noise={self.noise!r} must be {', '.join(DETECTOR_NOISE)}")


@dataclass(frozen=True)
class InputConfig:
    """What the runtime accepts (``conf/runtime/input.yaml``; a test checks that the defaults agree)."""

    geometry_mismatch: str = "resample"
    calibration: Mapping[str, float] = field(default_factory=dict)
    pose_max_age: float = 0.2
    max_abs_stamp: float = 1.0e10
    max_abs_position: float = 1.0e6
    max_valid_range: float = 1000.0
    clock_max_forward_jump: float = 60.0
    clock_max_backward_jump: float = 1.0
    clock_backward: str = "reset"
    clock_confirm_scans: int = 5
    resampler_cache: int = 8

    def __post_init__(self):
        check_kinds(self, "input")
        if self.geometry_mismatch not in ("resample", "refuse"):
            raise ValueError(f"input.geometry_mismatch={self.geometry_mismatch!r} must be resample or refuse")
        for name in ("pose_max_age", "max_abs_stamp", "max_abs_position", "max_valid_range"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"input.{name}={getattr(self, name)!r} must be > 0")
        if int(self.resampler_cache) < 1:
            raise ValueError(f"input.resampler_cache={self.resampler_cache!r} must be >= 1 (geometries kept)")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None) -> "InputConfig":
        values = {k: v for k, v in dict(d or {}).items()}
        unknown = set(values) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise KeyError(f"unknown input config keys: {sorted(unknown)}")
        values["calibration"] = dict(values.get("calibration") or {})
        return cls(**values)
