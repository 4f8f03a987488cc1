"""The runtime configuration: the YAML files of ``conf/runtime/`` (no Hydra on the robot)."""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import yaml

from ellipsemap.compose import conf_dir
from ellipsemap.settings import check_settings, setting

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
# the sensor's mount in the robot frame: generously within any robot (m), angles within a turn (deg)
CALIBRATION = {
    **dict.fromkeys(("x", "y", "z"), "[-1e3, 1e3]"),
    **dict.fromkeys(("roll_deg", "pitch_deg", "yaw_deg"), "[-360, 360]"),
}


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

    # a host runs no more than a few hundred threads at once: ONNX Runtime would try to start
    # any number asked for (a million: the load does not return)
    threads: int = setting("[0, 256]", note="intra-op threads; 0 = ONNX Runtime's default")
    providers: tuple | None
    optimization: str
    min_radius: float = setting("(0, 10]", note="m; the largest object is 1 m across")
    max_batch: int = setting("[1, 1e5]", note="segments per ONNX Runtime call")
    log_severity: int = setting("[0, 4]", note="0 verbose, 3 errors only")
    noise: str

    def __post_init__(self):
        check_settings(self, "detector")
        providers = () if self.providers is None else self.providers  # none: the CPU
        if isinstance(providers, str) or not all(isinstance(p, str) for p in _items(providers)):
            raise ValueError(
                f"detector.providers={self.providers!r} must be a list of ONNX Runtime provider names, "
                "e.g. [CPUExecutionProvider]"
            )
        object.__setattr__(self, "providers", tuple(providers))
        if self.noise not in DETECTOR_NOISE:
            raise ValueError(f"detector.noise={self.noise!r} must be {', '.join(DETECTOR_NOISE)}")


@dataclass(frozen=True)
class InputConfig:
    """What the runtime accepts (``conf/runtime/input.yaml``; a test checks that the defaults agree)."""

    geometry_mismatch: str = "resample"
    calibration: Mapping[str, float] = setting(keys=CALIBRATION, default_factory=dict, note="m, deg")
    pose_max_age: float = setting("(0, inf)", 0.2, note="s")
    # stamps within this keep every dt of the filter <= 2e12 s (its sd^2 dt^3 finite, mapping.SD_MAX)
    max_abs_stamp: float = setting("(0, 1e12]", 1.0e10, note="s; the filter's dt^3")
    # a float resolves 1e9 m to 1e-7 m: far beyond, the map's positions lose the detections' cm
    max_abs_position: float = setting("(0, 1e9]", 1.0e6, note="m; a float's resolution")
    max_valid_range: float = setting("(0, inf)", 1000.0, note="m")
    clock_max_forward_jump: float = setting(
        "(0, inf]", 60.0, note="s; .inf = no forward jump restarts the map"
    )
    clock_max_step: float = setting("(0, inf)", 0.5, order="<= clock_max_forward_jump", note="s")
    clock_step_periods: float = setting("[1, inf)", 4.0, note="scan periods")
    clock_period_steps: int = setting("[1, 1000]", 16, note="steps the scan period is the median of")
    clock_candidate_lines: int = setting("[1, 100]", 4, note="pending time lines held at once")
    clock_max_backward_jump: float = setting("[0, inf)", 1.0, note="s")
    clock_backward: str = "reset"
    clock_confirm_scans: int = setting("[1, 1000]", 5, note="scans, held in memory until they agree")
    resampler_cache: int = setting("[1, 1000]", 8, note="geometries kept, each a resampling of its beams")

    def __post_init__(self):
        check_settings(self, "input")
        if self.geometry_mismatch not in ("resample", "refuse"):
            raise ValueError(f"input.geometry_mismatch={self.geometry_mismatch!r} must be resample or refuse")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None) -> "InputConfig":
        values = {k: v for k, v in dict(d or {}).items()}
        unknown = set(values) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise KeyError(f"unknown input config keys: {sorted(unknown)}")
        values["calibration"] = dict(values.get("calibration") or {})
        return cls(**values)
