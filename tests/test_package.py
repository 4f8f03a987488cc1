"""The deployable bundle (`python -m ellipsemap.stages.package`) and the deploy files.

The slow tests build a bundle around an untrained exported VGG, install it with its own
install.sh into a fresh virtual environment (dependencies from the package index: about a
minute), and replay a real recording there, where torch cannot be imported.
"""

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import types
from pathlib import Path

import pytest
from conftest import REPO, run_stage

DEPLOY = REPO / "deploy"


def real_data_dir() -> Path | None:
    for d in (Path(__file__).resolve().parents[2] / "shared/data/real", Path("/work/shared/data/real")):
        if d.is_dir():
            return d
    return None


def clean_env(**extra) -> dict:
    """The environment without this venv's traces (a fresh venv must find nothing of it)."""
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME", "ELLIPSEMAP_CONF", "ELLIPSEMAP_SCENARIOS")
    }
    env["PATH"] = os.pathsep.join(
        p for p in env.get("PATH", "").split(os.pathsep) if not p.startswith(str(REPO / ".venv"))
    )
    env.update(PIP_DISABLE_PIP_VERSION_CHECK="1", **extra)
    return env


# --- the deploy files (fast) ---------------------------------------------------------------------


def test_deploy_scripts_parse():
    for script in ("install.sh", "ellipsemap-node.sh"):
        subprocess.run(["bash", "-n", str(DEPLOY / script)], check=True)
    for script in ("ellipsemap.launch.py", "verify_manifest.py"):
        compile((DEPLOY / script).read_text(), str(DEPLOY / script), "exec")


def test_service_restarts_on_failure_and_runs_the_node_wrapper():
    unit = (DEPLOY / "ellipsemap.service").read_text()
    lines = {
        line.split("=", 1)[0]: line.split("=", 1)[1]
        for line in unit.splitlines()
        if "=" in line and not line.startswith("#")
    }
    assert lines["Restart"] == "on-failure"
    assert lines["ExecStart"] == "@PREFIX@/bin/ellipsemap-node"
    assert lines["EnvironmentFile"] == "-/etc/default/ellipsemap"
    assert lines["RestartPreventExitStatus"] == "2"
    node = (DEPLOY / "ellipsemap-node.sh").read_text()
    assert "-m ellipsemap.runtime.ros" in node and "model:=" in node and "config_dir:=" in node


def test_env_file_is_valid_for_systemd():
    """systemd's EnvironmentFile has no trailing comments: every setting is a bare KEY=value."""
    for line in (DEPLOY / "ellipsemap.env").read_text().splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            key, sep, value = line.partition("=")
            assert sep and key.isidentifier() and "#" not in value, line


def _fake_launch(monkeypatch):
    """Just enough of ROS 2's `launch` package to build the launch description."""
    launch = types.ModuleType("launch")
    actions = types.ModuleType("launch.actions")
    subs = types.ModuleType("launch.substitutions")

    class Action:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context.launch_configurations[self.name]

    launch.LaunchDescription = lambda entities: list(entities)
    for name in ("DeclareLaunchArgument", "ExecuteProcess", "LogInfo", "OpaqueFunction"):
        setattr(actions, name, type(name, (Action,), {}))
    subs.LaunchConfiguration = LaunchConfiguration
    for name, mod in (("launch", launch), ("launch.actions", actions), ("launch.substitutions", subs)):
        monkeypatch.setitem(sys.modules, name, mod)


def test_launch_file_starts_the_node_from_the_install(monkeypatch, tmp_path):
    _fake_launch(monkeypatch)
    monkeypatch.setattr(sys, "dont_write_bytecode", True)  # no __pycache__ in deploy/
    spec = importlib.util.spec_from_file_location("ellipsemap_launch", DEPLOY / "ellipsemap.launch.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    entities = mod.generate_launch_description()
    declared = {e.args[0] for e in entities[:-1]}
    assert {"model", "scan_topic", "pose_type", "pose_topic", "config_dir"} <= declared
    values = {a.args[0]: a.kwargs["default_value"] for a in entities[:-1]}
    values.update(prefix="/opt/x", pose_topic="/pose", ros_args="-p mapping.confirm_hits:=4")
    context = types.SimpleNamespace(launch_configurations=values)
    log, proc = entities[-1].kwargs["function"](context)
    cmd = proc.kwargs["cmd"]
    assert cmd[:4] == ["/opt/x/venv/bin/python", "-m", "ellipsemap.runtime.ros", "--ros-args"]
    pairs = [cmd[i + 1] for i, a in enumerate(cmd) if a == "-p"]
    assert "model:=/opt/x/models/vgg.onnx" in pairs and "config_dir:=/opt/x/config/runtime" in pairs
    assert "pose_topic:=/pose" in pairs and "mapping.confirm_hits:=4" in pairs
    assert not any(p.startswith(("world_frame:=", "classical:=")) for p in pairs)  # empty: not passed
    assert proc.kwargs["respawn"] is True and proc.kwargs["env"]["ELLIPSEMAP_CONF"] == "/opt/x/config"
    # a classical fit instead of the CNN: no model parameter
    values.update(classical="sensor_aware")
    assert not any(a.startswith("model:=") for a in mod.node_command(values))
    # an installed bundle: the model its manifest names
    (tmp_path / "MANIFEST.json").write_text(json.dumps({"default_model": "models/vgg.int8.onnx"}))
    values.update(classical="", prefix=str(tmp_path))
    assert f"model:={tmp_path}/models/vgg.int8.onnx" in mod.node_command(values)


def test_runtime_requirements_refuse_torch():
    from ellipsemap.bundle import check_runtime_requirements

    check_runtime_requirements(
        {"core": ["numpy>=1.24", "onnxruntime>=1.17"], "extras": {"replay": ["rosbags"]}}
    )
    for bad in (
        {"core": ["torch>=2.2"], "extras": {}},
        {"core": [], "extras": {"replay": ["hydra-core>=1.3"]}},
    ):
        with pytest.raises(RuntimeError, match="include"):
            check_runtime_requirements(bad)


# --- the bundle (slow) ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    """An untrained VGG exported to a temporary exports dir, packaged by the real stage."""
    import torch

    from ellipsemap.learn.export import export_onnx
    from ellipsemap.learn.models import build_model
    from ellipsemap.sensor import LidarGeometry

    torch.manual_seed(0)
    tmp = tmp_path_factory.mktemp("package")
    exports = tmp / "exports"
    g = LidarGeometry()
    export_onnx(
        build_model("vgg", head="log_radii", init="kaiming"),
        g.range_min,
        g.range_max,
        exports / "vgg.onnx",
        g,
        name="vgg",
        extra={"untrained": True},
    )
    dist = tmp / "dist"
    proc = run_stage(
        "ellipsemap.stages.package",
        "profile=smoke",
        f"paths.exports={exports}",
        f"package.out={dist}",
        "package.nets=[vgg]",
    )
    return types.SimpleNamespace(tmp=tmp, exports=exports, dist=dist, log=proc.stdout + proc.stderr)


@pytest.mark.slow
def test_bundle_holds_everything_with_checksums(bundle):
    from ellipsemap.bundle import sha256_file, verify_manifest

    dist = bundle.dist
    m = json.loads((dist / "MANIFEST.json").read_text())
    on_disk = {p.relative_to(dist).as_posix() for p in dist.rglob("*") if p.is_file()} - {"MANIFEST.json"}
    assert set(m["files"]) == on_disk
    for rel, entry in m["files"].items():
        assert sha256_file(dist / rel) == entry["sha256"] and (dist / rel).stat().st_size == entry["bytes"], (
            rel
        )
    assert {
        "install.sh",
        "RUNBOOK.md",
        m["wheel"],
        "models/vgg.onnx",
        "models/vgg.json",
        "deploy/ellipsemap.service",
        "deploy/ellipsemap.launch.py",
    } <= on_disk
    assert {f"config/runtime/{p.name}" for p in (REPO / "conf/runtime").glob("*.yaml")} <= on_disk
    assert m["default_model"] == "models/vgg.onnx"
    assert m["models"]["vgg"]["sha256"] == json.loads((bundle.exports / "vgg.json").read_text())["sha256"]
    assert os.access(dist / "install.sh", os.X_OK)
    from ellipsemap.bundle import FORBIDDEN, requirement_name

    names = {requirement_name(r) for r in m["requires"] + m["extras"]["replay"]}
    assert {"numpy", "scipy", "onnxruntime", "rosbags"} <= names and not names & FORBIDDEN, names
    assert verify_manifest(dist) == []
    assert not list(bundle.tmp.glob(".dist.*")), "the staging folder was left behind"
    # the stand-alone checker (what install.sh runs) agrees, and catches a changed file
    ok = subprocess.run(
        [sys.executable, str(dist / "deploy/verify_manifest.py"), str(dist)], capture_output=True, text=True
    )
    assert ok.returncode == 0, ok.stderr
    bad = bundle.tmp / "tampered"
    shutil.copytree(dist, bad)
    with open(bad / "config/runtime/mapping.yaml", "a") as f:
        f.write("\n# edited\n")
    out = subprocess.run(
        [sys.executable, str(bad / "deploy/verify_manifest.py"), str(bad)], capture_output=True, text=True
    )
    assert out.returncode == 1 and "config/runtime/mapping.yaml" in out.stderr


@pytest.mark.slow
def test_a_failed_package_run_leaves_the_old_bundle(bundle):
    from ellipsemap.bundle import build_bundle
    from ellipsemap.compose import ConfigError

    before = (bundle.dist / "MANIFEST.json").read_bytes()
    with pytest.raises(ConfigError, match="alexnet"):
        build_bundle(bundle.dist, exports=bundle.exports, nets=["vgg", "alexnet"])
    assert (bundle.dist / "MANIFEST.json").read_bytes() == before
    assert not list(bundle.tmp.glob(".dist.*"))


@pytest.mark.slow
def test_installed_bundle_replays_a_recording_without_torch(bundle):
    real = real_data_dir()
    if real is None or not (real / "ccny_demo.bag").exists():
        pytest.skip("the real recordings (shared/data/real/ccny_demo.bag) are not on this machine")
    tmp, dist = bundle.tmp, bundle.dist
    prefix = tmp / "opt" / "ellipsemap"
    env = clean_env()
    inst = subprocess.run(
        [
            "bash",
            str(dist / "install.sh"),
            "--prefix",
            str(prefix),
            "--no-systemd",
            "--no-system-site-packages",
            "--python",
            sys.executable,
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp,
        timeout=900,
    )
    assert inst.returncode == 0, f"install.sh failed:\n{inst.stdout}\n{inst.stderr}"
    assert "runtime ok" in inst.stdout
    vpy = prefix / "venv" / "bin" / "python"
    assert vpy.exists() and Path(sys.prefix) not in vpy.resolve().parents
    for rel in (
        "models/vgg.onnx",
        "config/runtime/mapping.yaml",
        "bin/ellipsemap-node",
        "MANIFEST.json",
        "share/ellipsemap/ellipsemap.launch.py",
        "share/ellipsemap/RUNBOOK.md",
    ):
        assert (prefix / rel).is_file(), rel

    # the robot's environment: no torch, Lightning or Hydra, the runtime from the wheel
    probe = subprocess.run(
        [
            str(vpy),
            "-c",
            "import importlib.util as u, ellipsemap, sys; "
            "print(ellipsemap.__file__); "
            "sys.exit(any(u.find_spec(m) for m in ('torch', 'lightning', 'hydra')))",
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp,
    )
    assert probe.returncode == 0, f"torch, lightning or hydra is importable:\n{probe.stdout}{probe.stderr}"
    assert str(prefix / "venv") in probe.stdout and str(REPO / "src") not in probe.stdout
    no_torch = subprocess.run(
        [str(vpy), "-c", "import torch"], capture_output=True, text=True, env=env, cwd=tmp
    )
    assert no_torch.returncode != 0 and "No module named 'torch'" in no_torch.stderr

    out = tmp / "map.jsonl"
    rep = subprocess.run(
        [
            str(prefix / "bin" / "ellipsemap"),
            "replay",
            str(real / "ccny_demo.bag"),
            "--model",
            str(prefix / "models" / "vgg.onnx"),
            "--max-scans",
            "50",
            "--out-jsonl",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp,
        timeout=300,
    )
    assert rep.returncode == 0, f"replay failed:\n{rep.stdout}\n{rep.stderr}"
    summary = json.loads(rep.stdout)
    assert summary["scans_read"] == 50
    assert summary["scans_read"] == summary["scans_processed"] + sum(summary["scans_skipped"].values())
    assert summary["notices"][0] == f"detector: model {prefix / 'models' / 'vgg.onnx'}"
    lines = out.read_text().splitlines()
    assert len(lines) == summary["scans_processed"] > 0
    first = json.loads(lines[0])
    assert {"stamp", "n", "n_confirmed", "elements"} <= set(first)

    # the benchmark runs there too, on the installed model (simulated scans, no torch)
    bench = subprocess.run(
        [
            str(vpy),
            "-m",
            "ellipsemap.sim.throughput",
            "--model",
            str(prefix / "models" / "vgg.onnx"),
            "--objects",
            "1",
            "--scans",
            "20",
            "--warmup",
            "5",
            "--threads",
            "1",
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp,
        timeout=300,
    )
    assert bench.returncode == 0 and "end to end" in bench.stdout, bench.stdout + bench.stderr

    # the service's wrapper gets as far as rclpy, which this install lacks (no --ros2, an isolated
    # venv): exit 2, said why
    ros_setup = tmp / "fake_ros_setup.bash"
    ros_setup.write_text("export FAKE_ROS=1\n")
    node = subprocess.run(
        [str(prefix / "bin" / "ellipsemap-node")],
        capture_output=True,
        text=True,
        timeout=120,
        env=clean_env(ELLIPSEMAP_ROS_SETUP=str(ros_setup), ELLIPSEMAP_POSE_TYPE="none"),
        cwd=tmp,
    )
    assert node.returncode == 2 and "rclpy not found" in node.stderr, node.stderr
    assert f"model:={prefix}/models/vgg.onnx" in node.stderr and "pose_type:=none" in node.stderr
