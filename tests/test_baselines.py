"""The classical ellipse detectors (``ellipsemap.baselines``): recovery, no-fit cases, canonical
output, configs, and the comparison on the paper's scan distribution (eq. 1)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from ellipsemap.baselines import (
    DETECTORS,
    NoFit,
    build_detector,
    conic_to_ellipse,
    extract_hits,
    fit_conic_direct,
    load_detector_config,
)
from ellipsemap.baselines.direct import fit_ellipse_direct
from ellipsemap.baselines.synthetic import paper_scans
from ellipsemap.geometry import canonical, points_loss
from ellipsemap.sensor import LidarGeometry, ray_ellipse_range

CONF = Path(__file__).resolve().parents[1] / "conf" / "detector"
NAMES = sorted(DETECTORS)
GEOMETRY = LidarGeometry()
# close and large: well observed (a few hundred hits)
WELL_OBSERVED = [np.array([1.5, 0.2, 0.4, 0.4, 0.2]), np.array([0.3, -1.4, -1.1, 0.35, 0.25])]


@pytest.fixture(scope="module")
def random_scans():
    return paper_scans(200, seed=12345, geometry=GEOMETRY)


@pytest.fixture(scope="module")
def random_fits(random_scans):
    _, scans = random_scans
    return {name: build_detector(name).fit_batch(scans, GEOMETRY, return_reasons=True) for name in NAMES}


def _scan(params):
    return GEOMETRY.cast_each(np.asarray(params)[None])[0]


# --- recovery --------------------------------------------------------------------------------


@pytest.mark.parametrize("truth", WELL_OBSERVED, ids=["ahead", "right"])
@pytest.mark.parametrize("name", NAMES)
def test_recovers_noise_free_well_observed_ellipse(name, truth):
    est = build_detector(name).fit(_scan(truth), GEOMETRY)
    assert est.shape == (5,)
    # sensor_aware is a MAP fit: its weak size prior pulls a noise-free fit by a few mm
    assert points_loss(est, canonical(truth)) < (5e-3 if name == "sensor_aware" else 1e-4), est


@pytest.mark.parametrize("truth", WELL_OBSERVED, ids=["ahead", "right"])
def test_sensor_aware_without_prior_is_exact_on_noise_free_scans(truth):
    est = build_detector("sensor_aware", radius_prior_sd=0.0).fit(_scan(truth), GEOMETRY)
    np.testing.assert_allclose(est, canonical(truth), atol=1e-6)


def test_direct_fit_recovers_exact_conic_points():
    truth = np.array([2.0, -0.7, 0.9, 0.45, 0.12])
    t = np.linspace(0.0, 2 * np.pi, 9, endpoint=False)
    c, s = np.cos(truth[2]), np.sin(truth[2])
    pts = truth[:2] + np.stack([truth[3] * np.cos(t), truth[4] * np.sin(t)], -1) @ np.array([[c, s], [-s, c]])
    est = canonical(fit_ellipse_direct(pts))
    np.testing.assert_allclose(est, canonical(truth), atol=1e-6)
    # and from a noise-free scan (only the near side is seen)
    truth = WELL_OBSERVED[0]
    est = build_detector("direct").fit(_scan(truth), GEOMETRY)
    np.testing.assert_allclose(est, canonical(truth), atol=1e-6)


def test_conic_round_trip():
    conic = fit_conic_direct(np.array([[1, 0], [0, 0.5], [-1, 0], [0, -0.5], [0.6, 0.4]]))
    e = conic_to_ellipse(conic)
    assert np.all(np.isfinite(e)) and e[3] > 0 and e[4] > 0


def test_sensor_model_is_the_ray_caster():
    """The sensor-aware fit's range model equals ``sensor.ray_ellipse_range`` on the hit beams."""
    det = build_detector("sensor_aware")
    truth = WELL_OBSERVED[0]
    scan = _scan(truth)
    hits = extract_hits(scan, GEOMETRY)
    data, *_ = det.pack([hits], GEOMETRY)
    res = det.residuals(truth[None, None], data)[0, 0]
    m, nb = len(hits.index), data[0].shape[-1]
    np.testing.assert_allclose(
        res[:m] * det.sigma, hits.ranges - ray_ellipse_range(hits.angles, truth), atol=1e-12
    )
    # noise-free at the truth: no range residual, no gap, the free beams miss
    np.testing.assert_allclose(res[: 2 * nb], 0.0, atol=1e-9)
    # a candidate grown over the free beams is penalised there
    big = truth + np.array([0.0, 0.0, 0.0, 0.05, 0.05])
    res = det.residuals(big[None, None], data)[0, 0]
    assert np.all(res[m:nb] > 0)


def test_sensor_aware_fit_and_batch_agree(random_scans):
    _, scans = random_scans
    det = build_detector("sensor_aware")
    batch = det.fit_batch(scans[:12], GEOMETRY)
    single = np.array([det.fit(s, GEOMETRY) for s in scans[:12]])
    np.testing.assert_allclose(batch, single, atol=1e-4)


def test_ransac_is_reproducible_and_rejects_outliers():
    truth = WELL_OBSERVED[0]
    scan = _scan(truth)
    hit = np.flatnonzero(np.isfinite(scan))
    scan[hit[[10, 30, 31, 55]]] -= 0.3  # four spurious returns in front of the object
    det = build_detector("ransac")
    a, b = det.fit(scan, GEOMETRY), det.fit(scan, GEOMETRY)
    np.testing.assert_array_equal(a, b)
    assert points_loss(a, truth) < 0.01
    assert points_loss(a, truth) < points_loss(build_detector("least_squares").fit(scan, GEOMETRY), truth)


# --- no fit ----------------------------------------------------------------------------------


def _wall(n_hits):
    """A straight wall 2 m ahead seen by ``n_hits`` beams: collinear points."""
    r = np.full(GEOMETRY.n_beams, np.nan)
    idx = np.arange(540 - n_hits // 2, 540 - n_hits // 2 + n_hits)
    r[idx] = 2.0 / np.cos(GEOMETRY.angles[idx])
    return r


def _four_hits():
    scan = _scan(WELL_OBSERVED[0])
    hit = np.flatnonzero(np.isfinite(scan))
    scan[hit[4:]] = np.nan
    return scan


NOFIT_CASES = {
    "four_hits": (_four_hits, "fewer than 5 hits"),
    "all_nan": (lambda: np.full(GEOMETRY.n_beams, np.nan), "fewer than 5 hits"),
    "collinear": (lambda: _wall(30), "collinear"),
}


@pytest.mark.parametrize("case", sorted(NOFIT_CASES))
@pytest.mark.parametrize("name", NAMES)
def test_no_fit_is_clear(name, case):
    make, why = NOFIT_CASES[case]
    det = build_detector(name)
    with pytest.raises(NoFit, match=why):
        det.fit(make(), GEOMETRY)
    good = _scan(WELL_OBSERVED[0])
    out, reasons = det.fit_batch(np.stack([make(), good]), GEOMETRY, return_reasons=True)
    assert np.all(np.isnan(out[0])) and why in reasons[0]
    assert np.all(np.isfinite(out[1])) and reasons[1] is None


@pytest.mark.parametrize("name", NAMES)
def test_wrong_scan_length_is_a_caller_error(name):
    with pytest.raises(ValueError, match="shape") as info:
        build_detector(name).fit(np.ones(10), GEOMETRY)
    assert not isinstance(info.value, NoFit)


# --- output form, registry, configs ----------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_output_is_canonical(name, random_fits):
    out, _ = random_fits[name]
    ok = np.isfinite(out[:, 0])
    assert ok.mean() > 0.98, f"{name}: {np.sum(~ok)} no-fits on the paper's distribution"
    o = out[ok]
    assert np.all(o[:, 3] >= o[:, 4]) and np.all(o[:, 4] > 0)
    assert np.all((o[:, 2] >= -np.pi / 2) & (o[:, 2] < np.pi / 2))
    np.testing.assert_array_equal(canonical(o), o)


def test_registry_and_factory():
    assert set(DETECTORS) == {"least_squares", "ransac", "direct", "sensor_aware"}
    for name in NAMES:
        assert build_detector(name).name == name
    assert build_detector("ransac", seed=3, n_iterations=7).n_iterations == 7
    with pytest.raises(KeyError, match="registered"):
        build_detector("hough")
    with pytest.raises(TypeError):
        build_detector("ransac", iterations=7)  # a config typo is an error


@pytest.mark.parametrize("name", NAMES)
def test_yaml_config_is_complete_and_equals_code_defaults(name):
    cfg = load_detector_config(name, CONF)
    fields = {f.name for f in dataclasses.fields(DETECTORS[name])}
    assert set(cfg) == fields, f"conf/detector/{name}.yaml keys differ from {DETECTORS[name].__name__}'s"
    assert build_detector(name, **cfg) == build_detector(name)


# --- the claim: on the paper's distribution ---------------------------------------------------


def test_mean_loss_on_paper_distribution(random_scans, random_fits):
    truth, _ = random_scans
    losses = {}
    for name in NAMES:
        out, _ = random_fits[name]
        ok = np.isfinite(out[:, 0])
        losses[name] = float(points_loss(out[ok], truth[ok]).mean())
    print(
        "\nmean eq. (1) loss on 200 scans of the paper's distribution:",
        ", ".join(f"{k} {v:.4f}" for k, v in losses.items()),
    )
    assert losses["sensor_aware"] < losses["least_squares"]
    assert losses["sensor_aware"] < losses["direct"]
    # the paper's Table V: least squares 0.34349, RANSAC 0.37044
    assert 0.25 < losses["least_squares"] < 0.45
    assert 0.25 < losses["ransac"] < 0.5


@pytest.mark.parametrize("name", NAMES)
def test_other_sensor_geometry(name):
    """Any beam layout works (the sensor is a config group): 360 deg at 0.5 deg."""
    geometry = LidarGeometry(angle_min=-np.pi, angle_increment=np.radians(0.5), n_beams=720)
    truth = np.array([-1.2, 0.9, 0.7, 0.4, 0.2])
    scan = geometry.cast_each(truth[None])[0]
    det = build_detector(name)
    est = det.fit(scan, geometry)
    assert points_loss(est, truth) < (5e-3 if name == "sensor_aware" else 1e-4)
    np.testing.assert_array_equal(det.detect(scan[None], geometry)[0], det.fit_batch(scan[None], geometry)[0])


def test_detection_sigma_recovers_the_noise_and_ignores_gross_errors():
    from ellipsemap.evaluation.errors import detection_sigma

    rng = np.random.default_rng(3)
    n = 20000
    target = np.stack(
        [
            rng.uniform(1, 5, n),
            rng.uniform(-2, 2, n),
            rng.uniform(-1.5, 1.5, n),
            rng.uniform(0.3, 0.5, n),
            rng.uniform(0.05, 0.2, n),
        ],
        1,
    )
    sd = np.array([0.04, 0.02, 0.1, 0.01, 0.015])
    pred = target + rng.normal(0, 1, (n, 5)) * sd
    gross = rng.random(n) < 0.03  # 3 % gross errors: 2 m off
    pred[gross, 0] += 2.0
    np.testing.assert_allclose(detection_sigma(pred, target), sd, rtol=0.05)


def test_detection_sigma_polar_splits_the_centre_error_along_and_across_the_line_of_sight():
    from ellipsemap.evaluation.errors import detection_sigma_polar

    rng = np.random.default_rng(4)
    n = 40000
    d, b = rng.uniform(1, 9, n), rng.uniform(-2.3, 2.3, n)
    target = np.stack(
        [
            d * np.cos(b),
            d * np.sin(b),
            rng.uniform(-1.5, 1.5, n),
            rng.uniform(0.3, 0.5, n),
            rng.uniform(0.05, 0.2, n),
        ],
        1,
    )
    k = np.digitize(d, [3, 6])  # depth error grows with range, cross-range too
    along, across = np.array([0.015, 0.02, 0.03])[k], np.array([0.002, 0.005, 0.008])[k]
    e = rng.normal(0, 1, n) * along, rng.normal(0, 1, n) * across
    pred = target.copy()
    pred[:, 0] += e[0] * np.cos(b) - e[1] * np.sin(b)
    pred[:, 1] += e[0] * np.sin(b) + e[1] * np.cos(b)
    table = detection_sigma_polar(pred, target, [0, 3, 6, 9.5], min_count=50)
    r = np.array(table["range"])
    assert len(r) == 3 and sum(table["n"]) == n
    sigma = np.array(table["sigma"])
    np.testing.assert_allclose(r, [2, 4.5, 7.5], rtol=0.03)  # each row at its scans' median range
    np.testing.assert_allclose(sigma[:, 0], [0.015, 0.02, 0.03], rtol=0.04)
    np.testing.assert_allclose(sigma[:, 1], [0.002, 0.005, 0.008], rtol=0.04)
    assert np.all(sigma[:, 2:] < 1e-9)  # no shape error was added
    assert (
        len(detection_sigma_polar(pred[:10], target[:10], [0, 3, 6, 9.5])["range"]) == 0
    )  # too few: left out


def test_valley_restarts_remove_the_near_and_small_bias_of_the_sensor_aware_fit():
    """The paper's baseline object (rx 0.35, ry 0.175, psi 45 deg) 3 m ahead, 1 cm range noise:
    without the restarts the fit sits centimetres too near and too small (the size / depth
    valley); with them the mean radial error and the rx error are below 1.5 cm."""
    G = LidarGeometry()
    rng = np.random.default_rng(11)
    truth = np.array([[2.2, 0.9, np.pi / 4, 0.35, 0.175], [3.0, -0.4, np.pi / 4, 0.35, 0.175]])
    scans, targets = [], []
    for k in range(40):
        t = truth[k % 2]
        scans.append(G.apply_window(G.cast(t[None]) + rng.normal(0, 0.01, G.n_beams)))
        targets.append(t)
    targets = np.array(targets)
    bearing = targets[:, :2] / np.linalg.norm(targets[:, :2], axis=1, keepdims=True)

    def bias(**kw):
        z = np.array(build_detector("sensor_aware", **kw).fit_batch(np.array(scans), G))
        return np.mean(np.sum((z[:, :2] - targets[:, :2]) * bearing, 1)), np.mean(
            z[:, 3:].max(1) - targets[:, 3]
        )

    radial0, rx0 = bias(refine_scales=())
    radial, rx = bias()
    assert radial0 < -0.02 and rx0 < -0.015  # the bias the restarts are for
    assert abs(radial) < 0.015 and abs(rx) < 0.015
