"""The runtime configuration: the YAML files of ``conf/runtime/`` (no Hydra on the robot)."""

from __future__ import annotations

from pathlib import Path

SECTIONS = ("perception", "mapping", "detector", "input")


def default_runtime_dir() -> Path:
    from ellipsemap.config import conf_dir  # plain path logic, no Hydra import

    return conf_dir() / "runtime"


def load_runtime_config(directory=None) -> dict:
    """``{section: dict}`` for every ``<section>.yaml`` in ``directory`` (missing = defaults)."""
    import yaml

    directory = Path(directory) if directory else default_runtime_dir()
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
