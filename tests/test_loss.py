import numpy as np
import pytest
import torch

from ellipsemap.geometry import points_loss, points_loss_symmetric
from ellipsemap.learn.loss import characteristic_points_loss, characteristic_points_loss_symmetric, mae, mse


def random_ellipses(rng, n):
    return np.column_stack(
        [
            rng.uniform(-5, 5, n),
            rng.uniform(-5, 5, n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(0.05, 0.5, n),
            rng.uniform(0.05, 0.5, n),
        ]
    )


@pytest.fixture
def pair():
    rng = np.random.default_rng(1)
    return random_ellipses(rng, 64), random_ellipses(rng, 64)


def test_equals_eq1_numpy(pair):
    pred, target = pair
    tp, tt = torch.from_numpy(pred), torch.from_numpy(target)
    per_scan = characteristic_points_loss(tp, tt, reduction="none")
    assert per_scan.dtype == torch.float64 and per_scan.shape == (64,)
    np.testing.assert_allclose(per_scan.numpy(), points_loss(pred, target), rtol=0, atol=1e-10)
    assert characteristic_points_loss(tp, tt).item() == pytest.approx(
        points_loss(pred, target).mean(), abs=1e-10
    )
    assert characteristic_points_loss(tp, tt, reduction="sum").item() == pytest.approx(
        points_loss(pred, target).sum(), abs=1e-9
    )


def test_symmetric(pair):
    pred, target = pair
    tp, tt = torch.from_numpy(pred), torch.from_numpy(target)
    flipped = tp.clone()
    flipped[:, 2] += np.pi
    sym = characteristic_points_loss_symmetric(tp, tt, reduction="none")
    np.testing.assert_allclose(sym.numpy(), points_loss_symmetric(pred, target), atol=1e-10)
    np.testing.assert_allclose(
        characteristic_points_loss_symmetric(flipped, tt, reduction="none").numpy(), sym.numpy(), atol=1e-10
    )
    assert (sym <= characteristic_points_loss(tp, tt, reduction="none")).all()
    assert (sym <= characteristic_points_loss(flipped, tt, reduction="none")).all()
    # an exact flip of the target costs nothing
    flipped_target = tt.clone()
    flipped_target[:, 2] -= np.pi
    assert characteristic_points_loss_symmetric(flipped_target, tt).item() < 1e-12
    assert characteristic_points_loss(flipped_target, tt).item() > 0.05


@pytest.mark.parametrize("fn", [characteristic_points_loss, characteristic_points_loss_symmetric, mse, mae])
def test_gradient_finite_at_target(pair, fn):
    target = torch.from_numpy(pair[1]).float()
    pred = target.clone().requires_grad_(True)
    loss = fn(pred, target)
    loss.backward()
    assert loss.item() == 0
    assert torch.isfinite(pred.grad).all()


def test_gradient_matches_finite_differences(pair):
    pred, target = (torch.from_numpy(a[:4]).requires_grad_(i == 0) for i, a in enumerate(pair))
    assert torch.autograd.gradcheck(lambda p: characteristic_points_loss(p, target), (pred,))


def test_bf16_autocast():
    rng = np.random.default_rng(2)
    pred, target = (torch.from_numpy(random_ellipses(rng, 32)) for _ in range(2))
    layer = torch.nn.Linear(5, 5)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = layer(pred.float())
        assert out.dtype == torch.bfloat16
        loss = characteristic_points_loss(out, target.float())
        sym = characteristic_points_loss_symmetric(out, target.float())
    assert loss.dtype == torch.float32 and sym.dtype == torch.float32
    expected = points_loss(out.detach().float().numpy(), target.numpy()).mean()
    assert loss.item() == pytest.approx(expected, rel=1e-5)
    loss.backward()
    assert torch.isfinite(layer.weight.grad).all()


def test_mse_mae(pair):
    pred, target = pair
    tp, tt = torch.from_numpy(pred), torch.from_numpy(target)
    assert mse(tp, tt).item() == pytest.approx(((pred - target) ** 2).mean(), abs=1e-12)
    assert mae(tp, tt).item() == pytest.approx(np.abs(pred - target).mean(), abs=1e-12)
    np.testing.assert_allclose(mse(tp, tt, reduction="none").numpy(), ((pred - target) ** 2).mean(axis=1))
    with pytest.raises(ValueError):
        mse(tp, tt, reduction="max")
