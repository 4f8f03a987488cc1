"""Config plumbing shared by the stage scripts: where `conf/` is, the Hydra entry decorator,
and validation that turns an impossible config into one clear message before any work."""

from __future__ import annotations

import functools
import logging
import math
import os
import sys
from pathlib import Path

log = logging.getLogger("ellipsemap")


class ConfigError(ValueError):
    """An impossible config value; the message names the key, the value and what is allowed."""


def conf_dir() -> Path:
    """``$ELLIPSEMAP_CONF``, else ``./conf``, else the ``conf/`` of the source checkout."""
    if os.environ.get("ELLIPSEMAP_CONF"):
        return Path(os.environ["ELLIPSEMAP_CONF"]).resolve()
    if (Path.cwd() / "conf" / "config.yaml").exists():
        return (Path.cwd() / "conf").resolve()
    return Path(__file__).resolve().parents[2] / "conf"


# Hydra settings every stage needs even when it runs on DVC's composed params.yaml (which
# carries no `hydra:` node): no timestamped run folders, logs to stdout only.
_HYDRA_DEFAULTS = {
    "hydra.run.dir": ".",
    "hydra.output_subdir": "null",
    "hydra/job_logging": "stdout",
    "hydra/hydra_logging": "none",
}


def stage(task):
    """Make ``task(cfg)`` a Hydra app over ``conf/config.yaml``; a ``ConfigError`` exits 2 with
    its message and no traceback. ``-cd . -cn params`` runs it on DVC's params.yaml."""

    @functools.wraps(task)
    def main():
        import hydra  # the train extra: the runtime imports this module (conf_dir) without it

        given = {a.split("=", 1)[0].lstrip("+~") for a in sys.argv[1:] if "=" in a}
        sys.argv += [f"{k}={v}" for k, v in _HYDRA_DEFAULTS.items() if k not in given]

        @hydra.main(version_base=None, config_path=str(conf_dir()), config_name="config")
        def run(cfg):
            try:
                return task(cfg)
            except ConfigError as err:
                log.error("config error: %s", err)
                sys.exit(2)

        return run()

    return main


# --- validation --------------------------------------------------------------------------------


def _number(cfg, key, *, integer=False):
    node = cfg
    for part in key.split("."):
        if part not in node:
            raise ConfigError(f"{key} is missing")
        node = node[part]
    ok = isinstance(node, int) if integer else isinstance(node, (int, float))
    if isinstance(node, bool) or not ok or not math.isfinite(node):
        kind = "an integer" if integer else "a finite number"
        raise ConfigError(f"{key}={node!r} must be {kind}")
    return node


def _require(ok, message):
    if not ok:
        raise ConfigError(message)


def validate_sensor(cfg) -> None:
    n = _number(cfg, "sensor.n_beams", integer=True)
    _require(n > 0, f"sensor.n_beams={n} must be > 0 (the UTM-30LX has 1081)")
    inc = _number(cfg, "sensor.angle_increment_deg")
    _require(inc > 0, f"sensor.angle_increment_deg={inc} must be > 0 (the UTM-30LX has 0.25)")
    _number(cfg, "sensor.angle_min_deg")
    _require((n - 1) * inc <= 360.0, f"sensor.n_beams={n} x sensor.angle_increment_deg={inc} exceeds 360 deg")
    rmin, rmax = _number(cfg, "sensor.range_min"), _number(cfg, "sensor.range_max")
    _require(rmin >= 0, f"sensor.range_min={rmin} must be >= 0")
    _require(rmin < rmax, f"sensor.range_min={rmin} must be < sensor.range_max={rmax}")


def validate_data(cfg) -> None:
    d = "data"
    n = _number(cfg, f"{d}.n_scans", integer=True)
    _require(n > 0, f"data.n_scans={n} must be > 0")
    shard = _number(cfg, f"{d}.shard_size", integer=True)
    _require(shard > 0, f"data.shard_size={shard} must be > 0")
    split = cfg[d].get("split")
    _require(
        split is not None and set(split) == {"train", "val", "test"},
        f"data.split must have exactly the keys train, val, test (got {list(split or {})})",
    )
    fr = {k: _number(cfg, f"data.split.{k}") for k in ("train", "val", "test")}
    _require(all(v >= 0 for v in fr.values()), f"data.split fractions must be >= 0 (got {fr})")
    _require(
        abs(sum(fr.values()) - 1.0) < 1e-9,
        f"data.split fractions must sum to 1 (got {fr}, sum {sum(fr.values()):g})",
    )
    centre = cfg[d].get("centre")
    _require(centre in ("area", "radius"), f"data.centre={centre!r} must be one of: area, radius")
    rx_min, rx_max = _number(cfg, "data.rx_min"), _number(cfg, "data.rx_max")
    ry_min = _number(cfg, "data.ry_min")
    _require(0 < rx_min <= rx_max, f"data.rx_min={rx_min} must be > 0 and <= data.rx_max={rx_max}")
    _require(
        0 < ry_min <= rx_min,
        f"data.ry_min={ry_min} must be > 0 and <= data.rx_min={rx_min} (ry ~ U[ry_min, rx])",
    )
    pmin, pmax = _number(cfg, "data.psi_min_deg"), _number(cfg, "data.psi_max_deg")
    _require(
        -90.0 <= pmin < pmax <= 90.0,
        f"data.psi_min_deg={pmin}, data.psi_max_deg={pmax} must satisfy -90 <= min < max <= 90",
    )
    sd = _number(cfg, "data.noise_sd")
    _require(sd >= 0, f"data.noise_sd={sd} must be >= 0 (metres)")
    hits = _number(cfg, "data.min_hits", integer=True)
    _require(hits >= 1, f"data.min_hits={hits} must be >= 1")
    _require(
        2 * rx_max < cfg.sensor.range_max - cfg.sensor.range_min,
        f"data.rx_max={rx_max} does not fit in the sensor's range window "
        f"[{cfg.sensor.range_min}, {cfg.sensor.range_max}] m",
    )


# --- DVC's composition -------------------------------------------------------------------------


def compose_params(overrides=()) -> str:
    """``conf/`` composed with ``overrides`` as YAML: what ``dvc exp run`` writes to params.yaml."""
    from hydra import compose, initialize_config_dir  # the train extra, as in stage()
    from omegaconf import OmegaConf

    with initialize_config_dir(str(conf_dir()), version_base=None):
        cfg = compose(config_name="config", overrides=list(overrides))
    OmegaConf.resolve(cfg)
    return OmegaConf.to_yaml(cfg)
