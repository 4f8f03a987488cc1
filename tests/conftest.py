import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def run_stage(module, *overrides, cwd=REPO, check=True):
    """Run a real stage script (a Hydra app) in a subprocess; returns the CompletedProcess."""
    env = dict(os.environ, HYDRA_FULL_ERROR="0")
    proc = subprocess.run(
        [sys.executable, "-m", module, *overrides],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"{module} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return proc


@pytest.fixture(scope="session")
def smoke_dataset(tmp_path_factory):
    """The smoke profile's dataset, made by the real generate stage."""
    root = tmp_path_factory.mktemp("smoke") / "synthetic"
    run_stage("ellipsemap.stages.generate", "profile=smoke", f"paths.data={root}")
    return root
