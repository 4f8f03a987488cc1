"""The training precision chosen for the machine, and what a budget buys."""

import math

import pytest
import yaml

from ellipsemap.learn.budget import expected_loss, max_steps_for
from ellipsemap.learn.precision import choose_precision, cpu_flags

AVX2_ONLY = frozenset({"fpu", "sse2", "avx", "avx2", "fma"})
SAPPHIRE_RAPIDS = AVX2_ONLY | {"avx512f", "avx512_bf16", "amx_bf16", "amx_tile"}
ZEN4 = AVX2_ONLY | {"avx512f", "avx512_bf16"}


@pytest.mark.parametrize(
    "flags, expected",
    [
        (AVX2_ONLY, "32-true"),
        (AVX2_ONLY | {"avx512f"}, "32-true"),
        (SAPPHIRE_RAPIDS, "bf16-mixed"),
        (ZEN4, "bf16-mixed"),
    ],
)
def test_auto_on_a_cpu_picks_bf16_only_where_it_is_native(flags, expected):
    for accelerator in ("cpu", "auto"):
        choice = choose_precision("auto", accelerator, flags=flags, cuda=(False, False))
        assert choice.precision == expected
        assert choice.reason.startswith("auto")


@pytest.mark.parametrize(
    "cuda, expected", [((True, True), "bf16-mixed"), ((True, False), "16-mixed"), ((False, False), "32-true")]
)
def test_auto_on_a_gpu(cuda, expected):
    assert choose_precision("auto", "gpu", flags=AVX2_ONLY, cuda=cuda).precision == expected


def test_an_explicit_precision_wins():
    assert choose_precision("bf16-mixed", "cpu", flags=AVX2_ONLY).precision == "bf16-mixed"
    assert choose_precision("32-true", "cpu", flags=SAPPHIRE_RAPIDS).precision == "32-true"


def test_cpu_flags_are_read_from_cpuinfo(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nmodel name\t: X\nflags\t\t: fpu avx2 amx_bf16\n\nprocessor\t: 1\n")
    assert cpu_flags(info) == {"fpu", "avx2", "amx_bf16"}
    assert cpu_flags(tmp_path / "missing") == frozenset()
    assert (
        choose_precision("auto", "cpu", flags=cpu_flags(info), cuda=(False, False)).precision == "bf16-mixed"
    )


def test_the_defaults_say_auto():
    from ellipsemap.compose import conf_dir

    assert yaml.safe_load((conf_dir() / "train" / "default.yaml").read_text())["precision"] == "auto"
    for profile in ("laptop", "paper"):
        assert (
            yaml.safe_load((conf_dir() / "profile" / f"{profile}.yaml").read_text())["train"]["precision"]
            == "auto"
        )


def test_a_sample_budget_is_the_same_scans_on_any_number_of_ranks():
    assert max_steps_for(None, 128, 1) is None
    assert max_steps_for(1000, 128, 1) == 8
    assert max_steps_for(1000, 128, 2) == 4
    assert max_steps_for(1, 128, 4) == 1


def test_expected_loss_interpolates_in_log_samples():
    ref = {"samples": [1e5, 1e6], "loss": [0.10, 0.06]}
    assert expected_loss(1e5, ref) == pytest.approx(0.10)
    assert expected_loss(1e6, ref) == pytest.approx(0.06)
    assert expected_loss(math.sqrt(1e5 * 1e6), ref) == pytest.approx(0.08)
    assert expected_loss(1e4, ref) == pytest.approx(0.14)  # extrapolated from the nearest pair
    assert expected_loss(1e5, None) is None and expected_loss(1e5, {"samples": [1], "loss": [1]}) is None
