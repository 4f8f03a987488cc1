"""The learning half (torch only): datasets, the two nets, the loss, training and export."""

from ellipsemap.learn.loss import characteristic_points_loss, characteristic_points_loss_symmetric, mae, mse
from ellipsemap.learn.models import Normalizer, build_model, count_parameters, macs_per_scan, with_normalizer

__all__ = [
    "Normalizer",
    "build_model",
    "with_normalizer",
    "count_parameters",
    "macs_per_scan",
    "characteristic_points_loss",
    "characteristic_points_loss_symmetric",
    "mse",
    "mae",
]
