"""Every number of conf/runtime/ has a range, checked at load: a value outside it stops the runtime
with the setting's name, the value and the range; a value inside it runs (no internal error, a
finite map that holds the objects). A setting of the right kind but an impossible value (a NaN
radius floor, an sd whose square overflows, a negative count) must not start a runtime that is
blind, never confirms, or fails on every scan."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import yaml
from helpers.onnx_models import circles_model, tiny_model

from ellipsemap import settings
from ellipsemap.compose import conf_dir
from ellipsemap.grouping import GroupingConfig
from ellipsemap.mapping import MappingConfig
from ellipsemap.perception import FrontEndConfig
from ellipsemap.runtime import SituationAwareness
from ellipsemap.runtime.config import DetectorConfig, InputConfig
from ellipsemap.sensor import LidarGeometry

G = LidarGeometry()
CLASSES = {
    "perception": FrontEndConfig,
    "mapping": MappingConfig,
    "detector": DetectorConfig,
    "input": InputConfig,
    "grouping": GroupingConfig,
}
BAD = (math.nan, math.inf, -math.inf, -1, 0, 1e200, 1e300)
SCANS = 4  # confirm_hits (3) and one more
# the scenes: two objects for the classical fit; the tiny model sees one constant ellipse; the
# one-pass circles net, circles of its radius
TWO = np.array([[3.0, 0.5, 0.4, 0.4, 0.2], [2.0, -1.5, 0.0, 0.3, 0.3]])
ONE = np.array([[3.0, 0.0, 0.0, 0.3, 0.2]])
CIRCLES = np.array([[3.0, 0.5, 0.0, 0.06, 0.06], [4.0, -1.0, 0.0, 0.06, 0.06]])


def runtime_yaml() -> dict:
    runtime = conf_dir() / "runtime"
    return {s: yaml.safe_load((runtime / f"{s}.yaml").read_text()) or {} for s in CLASSES}


def probes() -> list:
    """``(section, key, value)``: each bad value for each number of conf/runtime/ (each item of a list,
    each key of a mapping in turn, the rest as the YAML has it); a key the YAML leaves out
    (grouping's, from the model card) or sets to null (the arena) is probed from its dataclass."""
    yamls, out = runtime_yaml(), []
    for section, cls in CLASSES.items():
        for f in dataclasses.fields(cls):
            kind, _ = settings._kind(f.type)
            if kind in ("bool", "str") or f.name == "providers":
                continue
            default = yamls[section].get(f.name, f.default)
            for bad in BAD:
                if isinstance(default, dict):
                    out += [(section, f.name, {**default, k: bad}) for k in default]
                elif isinstance(default, list) and default:
                    out += [
                        (section, f.name, [bad if j == i else v for j, v in enumerate(default)])
                        for i in range(len(default))
                    ]
                elif isinstance(default, list) or "tuple" in str(f.type):
                    out += [(section, f.name, items) for items in ([bad], [bad, 5.0], [-5.0, bad])]
                else:
                    out.append((section, f.name, bad))
    return out


PROBES = probes()


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """A per-segment model (the tiny constant ellipse) and a one-pass one (the circles net)."""
    d = tmp_path_factory.mktemp("ranges")
    return {"detector": (tiny_model(d)[0], ONE), "grouping": (circles_model(d), CIRCLES)}


def load(section, key, value, models):
    """The runtime with ``section.key=value``; the detector's and the grouping's settings are read only
    where a model is loaded."""
    if section in models:
        path, truth = models[section]
        return SituationAwareness.from_model(path, **{f"{section}__{key}": value}), truth
    return SituationAwareness.with_classical("sensor_aware", **{f"{section}__{key}": value}), TWO


def assert_works(sa, truth, seen=True, where=True):
    """A few scans of ``truth``: all processed, no internal error, a finite map now and ahead, and
    (``seen``) each object confirmed once (``where``: at its place)."""
    scan = G.cast(truth)
    for k in range(SCANS):
        sa.process(0.05 * k, scan, (0.0, 0.0, 0.0))
    stats = sa.stats()
    assert stats.get("skipped_internal_error", 0) == 0, stats
    assert stats.get("scans_processed", 0) == SCANS, stats
    for stamp in (None, 0.05 * SCANS + 0.5):
        for e in sa.map(stamp):
            numbers = np.concatenate([np.ravel(v) for v in (e.t, e.v, e.psi, e.w, e.r, e.cov_t, e.cov_v)])
            numbers = np.concatenate([numbers, [e.var_psi, e.var_w, e.last_update], np.ravel(e.cov_r)])
            assert np.all(np.isfinite(numbers)), e
    confirmed = [e for e in sa.map() if e.confirmed]
    if not seen:
        return
    assert len(confirmed) == len(truth), sa.map()
    if where:
        for t in truth:
            assert min(np.hypot(*(e.t - t[:2])) for e in confirmed) < 0.25, (t, confirmed)


@pytest.mark.parametrize("section, key, value", PROBES, ids=[f"{s}.{k}={v!r}" for s, k, v in PROBES])
def test_every_number_is_refused_at_load_naming_it_or_works(section, key, value, models):
    try:
        sa, truth = load(section, key, value, models)
    except ValueError as err:
        assert f"{section}.{key}" in str(err), err
        return
    # a mount moved (input.calibration) moves the objects in the map: each is still mapped once;
    # an arena box elsewhere rightly drops them
    assert_works(sa, truth, seen=not key.startswith("arena_"), where=key != "calibration")


def test_the_probe_covers_every_section():
    assert {s for s, _, _ in PROBES} == set(CLASSES) and len(PROBES) > 400


@pytest.mark.parametrize(
    "override, named",
    [
        ({"init_sigma_v": 1e200}, r"mapping\.init_sigma_v=1e\+200 must lie in \[0, 1000\]"),
        ({"sigma_a": 1e300}, r"mapping\.sigma_a=1e\+300 must lie in \[0, 1000\]"),
        ({"sigma_a": math.nan}, r"mapping\.sigma_a=nan must lie in \[0, 1000\]"),
        ({"mapping__min_radius": math.nan}, r"mapping\.min_radius=nan must lie in \(0, 10\]"),
        ({"max_position_trace": -1}, r"mapping\.max_position_trace=-1\.0 must lie in \(0, inf\)"),
        ({"max_tentative_misses": -1}, r"mapping\.max_tentative_misses=-1 must lie in 1\.\.1000000"),
        ({"max_segments": -1}, r"perception\.max_segments=-1 must lie in 1\.\.100000"),
        ({"range_min": math.nan}, r"perception\.range_min=nan must lie in \[0, inf\)"),
        ({"range_max": -1}, r"perception\.range_max=-1\.0 must lie in \(0, inf\)"),
        ({"coast_decay_time": 0}, r"mapping\.coast_decay_time=0\.0 must lie in \(0, inf\]"),
        ({"calibration": {"x": math.nan}}, r"input\.calibration\.x=nan must lie in \[-1000, 1000\]"),
        ({"detection_sigma": [0.03, 0.03, 1e300, 0.02, 0.02]}, r"mapping\.detection_sigma\[2\]=1e\+300"),
    ],
)
def test_the_cases_found_are_refused_with_name_value_and_range(override, named):
    with pytest.raises(ValueError, match=named):
        SituationAwareness.with_classical("sensor_aware", **override)


@pytest.mark.parametrize("threads", [1_000_000, -1])
def test_a_thread_count_past_any_host_is_refused_before_onnx_runtime_sees_it(tmp_path, threads):
    """ONNX Runtime would try to start a million threads (the load does not return)."""
    path, _ = tiny_model(tmp_path)
    with pytest.raises(ValueError, match=rf"detector\.threads={threads} must lie in 0\.\.256"):
        SituationAwareness.from_model(path, threads=threads)
    with pytest.raises(ValueError, match=r"detector\.threads"):
        DetectorConfig(threads, None, "all", 0.001, 256, 3, "card")
    assert DetectorConfig(256, None, "all", 0.001, 256, 3, "card").threads == 256  # the ceiling itself


@pytest.mark.parametrize(
    "override", [{"range_min": 10.0}, {"range_min": 5.0, "range_max": 5.0}, {"range_max": 0.05}]
)
def test_the_range_window_must_be_a_window(override):
    """``range_min < range_max``: an empty window is a blind runtime."""
    with pytest.raises(ValueError, match=r"perception\.range_max=\S+ must be > perception\.range_min="):
        SituationAwareness.with_classical("sensor_aware", **override)


def test_a_narrow_range_window_works():
    assert_works(SituationAwareness.with_classical("sensor_aware", range_min=1.0, range_max=3.5), TWO)


@pytest.mark.parametrize(
    "override, named",
    [
        (
            {"confirm_hits": 4, "confirm_window": 3},
            r"mapping\.confirm_window=3 must be >= mapping\.confirm_hits",
        ),
        ({"lambda_deg": 10.0, "lambda_join_deg": 12.0}, r"perception\.lambda_join_deg=12\.0 must be <="),
        ({"clock_max_step": 61.0}, r"input\.clock_max_step=61\.0 must be <= input\.clock_max_forward_jump"),
        ({"arena_x": [5.0, -5.0]}, r"perception\.arena_x=\(5\.0, -5\.0\) must increase"),
    ],
)
def test_settings_that_must_be_in_order_are(override, named):
    with pytest.raises(ValueError, match=named):
        SituationAwareness.with_classical("sensor_aware", **override)


@pytest.mark.parametrize(
    "override", [{"coast_decay_time": math.inf}, {"coast_decay_after": math.inf}, {"partial_reach": math.inf}]
)
def test_a_documented_infinity_stays_allowed(override):
    """``.inf`` means something for these (constant velocity, never decay, no reach test)."""
    assert_works(SituationAwareness.with_classical("sensor_aware", **override), TWO)


def test_every_numeric_field_declares_a_range():
    """A number added to a settings dataclass without a range fails here, not on a robot."""
    missing = [
        f"{section}.{f.name}"
        for section, cls in CLASSES.items()
        for f in dataclasses.fields(cls)
        if settings._kind(f.type)[0] not in ("bool", "str")
        and f.name != "providers"  # names of ONNX Runtime providers, no number
        and settings.RANGE not in f.metadata
    ]
    assert missing == []


def test_the_yaml_and_the_defaults_lie_within_their_ranges():
    yamls = runtime_yaml()
    for section, cls in CLASSES.items():
        if section == "detector":
            DetectorConfig(**yamls["detector"])
        elif section == "input":
            InputConfig.from_dict(yamls["input"])
        else:
            cls.from_dict(yamls[section])
            cls()


def test_the_grouping_is_checked_wherever_it_is_made():
    """The training's evaluation and the export make it too, not only the runtime."""
    with pytest.raises(ValueError, match=r"grouping\.radius=-1\.0 must lie in \(0, 100\]"):
        GroupingConfig(radius=-1.0)
    with pytest.raises(ValueError, match=r"grouping\.max_objects=0 must lie in 1\.\.100000"):
        GroupingConfig.from_dict({"max_objects": 0})
    with pytest.raises(ValueError, match=r"grouping\.threshold=1\.0 must lie in \(0, 1\)"):
        GroupingConfig.from_dict({"threshold": 1.0})
