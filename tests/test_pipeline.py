"""The real DVC pipeline, run small in a temporary copy of the repository."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

pytestmark = pytest.mark.slow


def sh(*cmd, cwd, check=True):
    env = dict(
        os.environ,
        PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
        GIT_AUTHOR_NAME="ci",
        GIT_AUTHOR_EMAIL="ci@example.invalid",
        GIT_COMMITTER_NAME="ci",
        GIT_COMMITTER_EMAIL="ci@example.invalid",
        DVC_NO_ANALYTICS="1",
    )
    proc = subprocess.run(list(cmd), cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed:\n{proc.stdout}\n{proc.stderr}")
    return proc


@pytest.fixture()
def repo_copy(tmp_path):
    """The working tree as git sees it (tracked and new files), committed in a fresh repository."""
    files = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split("\0")
    dest = tmp_path / "repo"
    for name in filter(None, files):
        src = REPO / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    (dest / "dvc.lock").unlink(missing_ok=True)
    sh("git", "init", "-q", cwd=dest)
    sh("git", "add", "-A", cwd=dest)
    sh("git", "commit", "-qm", "copy", cwd=dest)
    return dest


def test_dvc_repro_and_exp_run_drive_the_generate_stage(repo_copy):
    sh("ellipsemap", "params", "profile=smoke", cwd=repo_copy)
    first = sh("dvc", "repro", "generate", cwd=repo_copy)
    card = json.loads((repo_copy / "data/synthetic/card.json").read_text())
    assert card["n_scans"] == 6000
    again = sh("dvc", "repro", "generate", cwd=repo_copy)
    assert "didn't change" in again.stdout or "up to date" in again.stdout, again.stdout
    assert "Running stage" in first.stdout and "Running stage" not in again.stdout
    # a parameter the stage reads re-runs it, through DVC's Hydra composition of conf/
    sh("git", "add", "-A", cwd=repo_copy)
    sh("git", "commit", "-qm", "smoke", cwd=repo_copy)
    sh("dvc", "exp", "run", "generate", "-S", "profile=smoke", "-S", "data.n_scans=2500", cwd=repo_copy)
    card = json.loads((repo_copy / "data/synthetic/card.json").read_text())
    assert card["n_scans"] == 2500
    assert "n_scans: 2500" in (repo_copy / "params.yaml").read_text()
    # the worker count is not a dependency: changing it leaves the stage up to date
    params = repo_copy / "params.yaml"
    params.write_text(params.read_text().replace("workers: 0", "workers: 1"))
    status = sh("dvc", "status", "generate", cwd=repo_copy)
    assert "up to date" in status.stdout, status.stdout
    params.write_text(params.read_text().replace("noise_sd: 0.01", "noise_sd: 0.02"))
    assert "changed" in sh("dvc", "status", "generate", cwd=repo_copy).stdout


def test_the_whole_smoke_pipeline_runs_every_stage(repo_copy):
    """`dvc repro` on the smoke profile: generate, scenes, train both nets and the one-pass
    detector, export, evaluate, legs, one_pass, sitl, package."""
    sh("ellipsemap", "params", "profile=smoke", cwd=repo_copy)
    out = sh("dvc", "repro", cwd=repo_copy).stdout
    stages = ("generate", "scenes", "train@alexnet", "train@vgg", "train_scan", "export", "evaluate", "legs")
    for name in (*stages, "one_pass", "sitl", "package"):
        assert f"Running stage '{name}'" in out, name
    train = json.loads((repo_copy / "metrics/train_vgg.json").read_text())
    assert train["params"] == 1_846_505 and set(train) >= {"train", "val", "test"}
    assert json.loads((repo_copy / "metrics/train_alexnet.json").read_text())["params"] == 1_814_105
    card = json.loads((repo_copy / "exports/vgg.json").read_text())
    assert card["parity"]["max_abs_diff"] <= 1e-5 and card["sensor"]["n_beams"] == 1081
    detectors = json.loads((repo_copy / "metrics/detectors.json").read_text())
    for name in ("least_squares", "ransac", "direct", "sensor_aware", "alexnet", "vgg"):
        assert {"train", "val", "test", "ms_per_scan"} <= set(detectors[name]), name
        assert detectors[name]["test"]["loss"] > 0
    scan = json.loads((repo_copy / "exports/scan.json").read_text())
    assert scan["kind"] == "scan" and scan["parity"]["votes"] <= 1e-3 and scan["grouping"]["min_votes"] >= 1
    assert (repo_copy / "exports/scan.int8.onnx").exists()
    one_pass = json.loads((repo_copy / "metrics/one_pass.json").read_text())
    assert {"scan", "vgg", "sensor_aware"} <= set(one_pass["multi"]) and one_pass["timing"]["scan"]
    assert one_pass["multi"]["vgg"]["overall"]["objects"] > 0
    # the apart target on more scenes than the tables, by the one-pass and reference detectors alone
    assert one_pass["n_scenes"] == 40 and one_pass["apart"]["n_scenes"] == 60
    assert set(one_pass["apart"]["by_gap"]) == {"scan", "vgg"}
    legs = json.loads((repo_copy / "metrics/legs.json").read_text())
    assert {"vgg", "vgg.int8", "alexnet", "sensor_aware"} <= set(legs) and legs["vgg"]["all"]["labels"] > 0
    sitl = json.loads((repo_copy / "metrics/sitl.json").read_text())
    assert "table6/psi=45" in sitl["tables"]["vgg"]["table6"]
    assert (repo_copy / "reports/sitl.md").exists() and (repo_copy / "reports/detectors.md").exists()
    assert list((repo_copy / "reports/figures/sitl").glob("*.gif"))
    manifest = json.loads((repo_copy / "dist/MANIFEST.json").read_text())
    assert any(name.endswith(".whl") for name in json.dumps(manifest).split('"'))
    assert "Running stage" not in sh("dvc", "repro", cwd=repo_copy).stdout  # all up to date
