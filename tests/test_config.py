"""The real Hydra config: composition, profiles, params.yaml in step, impossible values refused."""

import pytest
from conftest import REPO, run_stage
from hydra import compose, initialize_config_dir

from ellipsemap.compose import compose_params

CONF = str(REPO / "conf")


def composed(*overrides):
    with initialize_config_dir(CONF, version_base=None):
        return compose(config_name="config", overrides=list(overrides))


def test_profiles_compose():
    laptop, smoke, paper = composed(), composed("profile=smoke"), composed("profile=paper")
    assert laptop.profile_name == "laptop" and laptop.data.n_scans == 4_000_000
    assert smoke.data.n_scans < 10_000
    assert paper.data.n_scans == 4_000_000
    assert laptop.sensor.n_beams == 1081


def test_params_yaml_is_the_composition_of_conf():
    assert (REPO / "params.yaml").read_text() == compose_params(), (
        "params.yaml is stale: run `ellipsemap params` after editing conf/"
    )


@pytest.mark.parametrize(
    "override, key",
    [
        ("data.rx_min=0.6", "data.rx_min"),
        ("data.split.train=0.8", "data.split fractions must sum to 1"),
        ("sensor.n_beams=0", "sensor.n_beams"),
        ("sensor.range_min=10.0", "sensor.range_min"),
        ("data.centre=disc", "data.centre='disc' must be one of: area, radius"),
        ("data.n_scans=1.5", "data.n_scans"),
    ],
)
def test_impossible_config_fails_before_any_work_with_one_clear_message(tmp_path, override, key):
    proc = run_stage(
        "ellipsemap.stages.generate", "profile=smoke", f"paths.data={tmp_path}/d", override, check=False
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out
    assert key in out and "Traceback" not in out
    assert not (tmp_path / "d").exists()


def test_unknown_profile_names_the_choices(tmp_path):
    proc = run_stage("ellipsemap.stages.generate", "profile=fast", f"paths.data={tmp_path}/d", check=False)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert "profile" in out and "laptop" in out and "smoke" in out and "Traceback" not in out
