import numpy as np
import pytest
import torch

from ellipsemap.learn.models import (
    Normalizer,
    RadiusHead,
    build_model,
    count_parameters,
    macs_per_scan,
    shape_to_ellipse,
    with_normalizer,
)

PAPER_PARAMS = {"alexnet": 1_814_105, "vgg": 1_846_505}


@pytest.mark.parametrize("name", ["alexnet", "vgg"])
@pytest.mark.parametrize("head", ["paper", "log_radii", "log_shape"])
def test_paper_parameter_counts(name, head):
    assert count_parameters(build_model(name, 1081, head=head)) == PAPER_PARAMS[name]


def test_flatten_sizes():
    assert build_model("alexnet").flatten_size == 12_400
    assert build_model("vgg").flatten_size == 4_250


@pytest.mark.parametrize("name", ["alexnet", "vgg"])
@pytest.mark.parametrize("n_beams", [1081, 768])
def test_output_shape(name, n_beams):
    net = build_model(name, n_beams)
    with torch.no_grad():
        assert net(torch.rand(3, 1, n_beams)).shape == (3, 5)
        assert net(torch.rand(2, n_beams)).shape == (2, 5)


def test_too_short_scan_is_refused():
    with pytest.raises(ValueError):
        build_model("alexnet", 20)


@pytest.mark.parametrize("name", ["alexnet", "vgg"])
@pytest.mark.parametrize("head", ["paper", "log_radii", "log_shape"])
def test_radii_non_negative(name, head):
    torch.manual_seed(0)
    net = build_model(name, 256, head=head, init="kaiming")
    with torch.no_grad():
        out = net(torch.randn(64, 1, 256) * 3)
    assert torch.isfinite(out).all()
    assert (out[:, 3:] >= 0).all()
    if head != "paper":
        assert (out[:, 3:] > 0).all()
    else:  # the ReLU head really clips: some radii are exactly 0 for random inputs
        assert (out[:, 3:] == 0).any() and (out[:, :3] < 0).any()


def test_kaiming_init():
    torch.manual_seed(0)
    net = build_model("vgg", 1081, init="kaiming")
    conv = net.features[0]
    fc = net.regressor[0]
    assert torch.all(conv.bias == 0) and torch.all(fc.bias == 0)
    assert fc.weight.std().item() == pytest.approx(np.sqrt(2 / fc.in_features), rel=0.02)
    assert conv.weight.std().item() == pytest.approx(np.sqrt(2 / 3), rel=0.3)  # 75 weights


def test_macs_per_scan():
    vgg = build_model("vgg")
    lengths = [1081, 541, 541, 271, 271, 136, 136, 68, 68, 34, 34, 17]
    chans = [1, 25, 25, 50, 50, 100, 100, 150, 150, 200, 200, 250, 250]
    conv = sum(L * chans[i + 1] * chans[i] * 3 for i, L in enumerate(lengths))
    assert vgg.macs_per_scan == conv + 4250 * 250 + 250 * 250 + 250 * 5
    alex = build_model("alexnet")
    conv = (
        1075 * 50 * 7
        + 1069 * 50 * 50 * 7
        + 528 * 100 * 50 * 7
        + 522 * 100 * 100 * 7
        + 255 * 100 * 100 * 7
        + 249 * 100 * 100 * 7
    )
    assert alex.macs_per_scan == conv + 12400 * 125 + 125 * 5
    assert macs_per_scan(with_normalizer(alex, 0.0, 10.0)) == alex.macs_per_scan


@pytest.mark.parametrize("per_beam", [False, True])
def test_normalizer_matches_numpy(per_beam):
    rng = np.random.default_rng(0)
    x = rng.uniform(0.1, 10.0, (4, 1, 50)).astype(np.float32)
    x[rng.random(x.shape) < 0.3] = np.nan
    lo, hi = (rng.uniform(-1, 0, 50), rng.uniform(5, 10, 50)) if per_beam else (0.0, 10.0)
    expected = (np.nan_to_num(x, nan=0.0) - lo) / (np.asarray(hi) - lo)
    out = Normalizer(lo, hi)(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(out, expected, rtol=1e-5, atol=1e-6)
    miss = np.isnan(x)
    np.testing.assert_allclose(
        out[miss], np.broadcast_to((0.0 - lo) / (np.asarray(hi) - lo), x.shape)[miss], rtol=1e-6
    )


def test_normalizer_zero_span_and_inf():
    norm = Normalizer(np.array([0.0, 2.0]), np.array([10.0, 2.0]))
    out = norm(torch.tensor([[5.0, 2.0], [float("inf"), float("nan")]]))
    np.testing.assert_allclose(out.numpy(), [[0.5, 0.0], [0.0, -2.0]])


def test_with_normalizer():
    net = build_model("vgg", 128)
    model = with_normalizer(net, 0.0, 10.0)
    assert isinstance(model[0], Normalizer) and model[1] is net
    assert count_parameters(model) == count_parameters(net)
    x = torch.full((2, 1, 128), float("nan"))
    with torch.no_grad():
        np.testing.assert_allclose(model(x).numpy(), net(torch.zeros_like(x)).numpy())
    assert set(dict(model.named_buffers())) == {"0.lo", "0.hi", "0.miss"}


def _log_shape(psi, rx, ry):
    """The log shape ``(u, a, b)`` of an ellipse, written out from the matrix logarithm."""
    d = 0.5 * (np.log(rx) - np.log(ry))
    return [0.5 * (np.log(rx) + np.log(ry)), d * np.cos(2 * psi), d * np.sin(2 * psi)]


def test_log_shape_inverts_the_matrix_logarithm():
    """shape_to_ellipse(log shape) gives the ellipse back, and exp of the log-shape matrix is the
    ellipse's shape matrix R diag(rx^2, ry^2) R^T (scipy's expm as the independent reference)."""
    from scipy.linalg import expm

    rng = np.random.default_rng(0)
    for _ in range(20):
        psi, ry = rng.uniform(-np.pi / 2, np.pi / 2), rng.uniform(0.05, 0.5)
        rx = ry * rng.uniform(1.01, 5)
        u, a, b = _log_shape(psi, rx, ry)
        got_psi, got_r = shape_to_ellipse(torch.tensor([u, a, b], dtype=torch.float64))
        assert got_r.numpy() == pytest.approx([rx, ry], rel=1e-9)
        assert got_psi.item() == pytest.approx(psi, abs=1e-9)
        R = np.array([[np.cos(psi), -np.sin(psi)], [np.sin(psi), np.cos(psi)]])
        assert expm(2 * np.array([[u + a, b], [b, u - a]])) == pytest.approx(
            R @ np.diag([rx**2, ry**2]) @ R.T, rel=1e-9
        )


def test_log_shape_follows_an_orientation_through_90_degrees_continuously():
    """The singularity a scalar psi output has: the canonical labels jump from +90 to -90 deg, so
    a net fitting them must jump (or hedge) there. The log shape of the same sweep moves by small
    steps only, and the head gives the same ellipse (psi modulo pi) on either side."""
    psis = np.radians(np.linspace(80, 100, 41))
    shapes = np.array([_log_shape(p, 0.35, 0.175) for p in psis])
    canonical = (psis + np.pi / 2) % np.pi - np.pi / 2
    assert np.abs(np.diff(canonical)).max() > 3.0  # the label jumps by ~pi
    assert np.abs(np.diff(shapes, axis=0)).max() < 0.03  # the shape does not
    got, radii = shape_to_ellipse(torch.tensor(shapes))
    err = (got.squeeze(-1).numpy() - psis + np.pi / 2) % np.pi - np.pi / 2
    assert np.abs(err).max() < 1e-9 and (radii[:, 0] > radii[:, 1]).all()


def test_log_shape_head_gradient_is_finite_at_a_circle():
    z = torch.zeros(1, 5, dtype=torch.float64, requires_grad=True)
    out = RadiusHead("log_shape")(z)
    assert out[0, 3:].tolist() == pytest.approx([1.0, 1.0], rel=1e-5)
    out.sum().backward()
    assert torch.isfinite(z.grad).all()
