"""The learning-curve fit: a power law through finished runs, and the scans a target loss needs."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from ellipsemap.learn.scaling import fit_power_law

ROOT = Path(__file__).resolve().parents[1]


def test_a_power_law_is_recovered_and_inverted():
    n = np.array([5e4, 2e5, 1e6, 4e6])
    law = fit_power_law(n, 3.0 * n**-0.3)
    assert law.b == pytest.approx(-0.3) and law.a == pytest.approx(3.0)
    assert law.rms_log == pytest.approx(0.0, abs=1e-12)
    assert law.samples_for(float(3.0 * 1e7**-0.3)) == pytest.approx(1e7, rel=1e-9)
    noisy = fit_power_law(n, 3.0 * n**-0.3 * np.array([1.1, 0.9, 1.1, 0.9]))
    assert 0.05 < noisy.rms_log < 0.15


def test_a_fit_that_does_not_fall_never_reaches_a_lower_loss():
    assert fit_power_law([1e5, 1e6], [0.1, 0.1]).samples_for(0.05) == float("inf")


@pytest.mark.parametrize(
    "samples, losses, match",
    [
        ([1e5, 1e5], [0.1, 0.09], "two different lengths"),
        ([1e5, -1], [0.1, 0.09], "finite and > 0"),
        ([1e5], [0.1, 0.2], "one length"),
    ],
)
def test_bad_points_are_refused(samples, losses, match):
    with pytest.raises(ValueError, match=match):
        fit_power_law(samples, losses)


def test_the_script_writes_the_figure_report_and_fit(tmp_path):
    (tmp_path / "metrics").mkdir()
    (tmp_path / "metrics" / "train_vgg.json").write_text(
        json.dumps(
            {"samples_seen": 400000, "samples_per_s": 320.0, "precision": "32-true", "test": {"loss": 0.07}}
        )
    )
    spec = {
        "target_loss": 0.01408,
        "runs": [
            {"net": "vgg", "recipe": "new", "label": "short", "samples": 100000, "loss": 0.1},
            {
                "net": "vgg",
                "recipe": "new",
                "label": "pipeline (this checkout)",
                "metrics": "metrics/train_vgg.json",
            },
            {"net": "vgg", "recipe": "old", "label": "old recipe", "samples": 200000, "loss": 0.2},
            {"net": "alexnet", "recipe": "new", "label": "missing", "metrics": "metrics/train_alexnet.json"},
        ],
    }
    (tmp_path / "spec.yaml").write_text(yaml.safe_dump(spec))
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "scaling.py"),
            "--spec",
            str(tmp_path / "spec.yaml"),
            "--root",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "missing: no" in proc.stderr
    out = json.loads((tmp_path / "metrics" / "scaling.json").read_text())
    assert set(out["fits"]) == {"vgg new"}  # one run of the old recipe: no line through it
    fit = out["fits"]["vgg new"]
    assert fit["b"] == pytest.approx(np.log(0.07 / 0.1) / np.log(4.0))
    assert fit["samples_for_target"] == pytest.approx(4e5 * (0.01408 / 0.07) ** (1 / fit["b"]), rel=1e-6)
    assert fit["this_machine_hours"] == pytest.approx(fit["samples_for_target"] / 320 / 3600)
    assert (tmp_path / "reports" / "figures" / "scaling.png").stat().st_size > 5000
    assert "| vgg | old | old recipe |" in (tmp_path / "reports" / "scaling.md").read_text()
