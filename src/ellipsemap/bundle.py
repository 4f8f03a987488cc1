"""The deployable runtime bundle: a wheel, the exported models, the runtime config, the deploy
files and a manifest (built by the DVC stage `package`, ``ellipsemap.stages.package``).

What goes in (``dist/``)::

    ellipsemap-<version>-py3-none-any.whl    the package (`pip wheel --no-deps` of this checkout)
    models/<net>.onnx, models/<net>.json     the exported models and their cards
    config/runtime/*.yaml                    the runtime config (conf/runtime/)
    install.sh, RUNBOOK.md                   install on the robot; operate it
    deploy/                                  systemd unit, node wrapper, env file, launch file,
                                             verify_manifest.py
    MANIFEST.json                            sha256 and size of every other file, the models,
                                             the wheel's run-time requirements, the source commit

The wheel's run-time requirements are checked: numpy, scipy, onnxruntime, rich, pyyaml (and
rosbags with the `replay` extra, rclpy's wheels with `ros2`: install.sh --ros2), never torch,
Lightning or Hydra. The bundle is built in a
folder beside `out` and renamed into place, so `out` is always a whole bundle or absent.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from ellipsemap import __version__
from ellipsemap.compose import ConfigError, conf_dir

log = logging.getLogger("ellipsemap.bundle")

MANIFEST = "MANIFEST.json"
MANIFEST_FORMAT = 1
# never a run-time requirement of the robot's install (the `train` extra may have them)
FORBIDDEN = {"torch", "lightning", "pytorch-lightning", "hydra-core", "omegaconf", "tensorboard", "dvc"}
# deploy/ files that go to the top of the bundle; the rest go to dist/deploy/
TOP_LEVEL = ("install.sh", "RUNBOOK.md")
EXECUTABLE = {"install.sh", "ellipsemap-node.sh", "verify_manifest.py"}


def source_root() -> Path:
    """The checkout this module runs from (pyproject.toml beside src/), else the working directory."""
    root = Path(__file__).resolve().parents[2]
    return (
        root if (root / "pyproject.toml").exists() and (root / "src" / "ellipsemap").is_dir() else Path.cwd()
    )


def sha256_file(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# --- the wheel ---------------------------------------------------------------------------------


def _git(root: Path, *args) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def source_info(root: Path) -> dict:
    commit = _git(root, "rev-parse", "HEAD")
    status = _git(root, "status", "--porcelain", "--untracked-files=no")
    return {
        "git_commit": commit,
        "dirty": bool(status) if status is not None else None,
        "commit_time": int(_git(root, "log", "-1", "--format=%ct") or 0) or None,
    }


def build_wheel(root: Path, out_dir: Path, *, epoch: int | None = None) -> Path:
    """``pip wheel --no-deps`` of a clean copy of ``root`` (pyproject.toml, README, src/) into
    ``out_dir``: no stale ``build/`` or egg-info of the checkout gets in, and none is left there."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="ellipsemap-wheel-") as tmp:
        src = Path(tmp) / "src-tree"
        src.mkdir()
        for name in ("pyproject.toml", "README.md", "LICENSE", "LICENSE.txt", "setup.cfg", "MANIFEST.in"):
            if (root / name).exists():
                shutil.copy2(root / name, src / name)
        shutil.copytree(
            root / "src",
            src / "src",
            ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", ".*"),
        )
        cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "--wheel-dir", str(out_dir)]
        try:  # build with this interpreter's setuptools (offline); else pip's isolated build env
            import setuptools  # noqa: F401

            cmd.append("--no-build-isolation")
        except ImportError:
            pass
        env = dict(os.environ, SOURCE_DATE_EPOCH=str(epoch or 315532800), PIP_NO_INPUT="1")
        proc = subprocess.run([*cmd, str(src)], capture_output=True, text=True, env=env, timeout=600)
        if proc.returncode != 0:
            raise RuntimeError(
                f"pip wheel failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
            )
    wheels = sorted(out_dir.glob("ellipsemap-*.whl"))
    if len(wheels) != 1:
        raise RuntimeError(
            f"pip wheel left {len(wheels)} ellipsemap wheels in {out_dir}: {[w.name for w in wheels]}"
        )
    return wheels[0]


def wheel_requirements(wheel: Path) -> dict:
    """``{"core": [...], "extras": {extra: [...]}, "python": ">=3.10"}`` from the wheel's METADATA."""
    with zipfile.ZipFile(wheel) as z:
        name = next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))
        text = z.read(name).decode()
    core, extras, python = [], {}, None
    for line in text.splitlines():
        if line.startswith("Requires-Python:"):
            python = line.split(":", 1)[1].strip()
        if not line.startswith("Requires-Dist:"):
            continue
        req = line.split(":", 1)[1].strip()
        spec, _, marker = req.partition(";")
        if "extra ==" in marker:
            extra = marker.split("extra ==", 1)[1].strip().strip("'\"")
            extras.setdefault(extra, []).append(spec.strip())
        else:
            core.append(spec.strip())
    return {"core": core, "extras": extras, "python": python}


def requirement_name(spec: str) -> str:
    for i, ch in enumerate(spec):
        if not (ch.isalnum() or ch in "-_."):
            return spec[:i].lower().replace("_", "-")
    return spec.lower().replace("_", "-")


def check_runtime_requirements(reqs: dict, extras=("replay",)) -> None:
    """The robot's install (core + ``extras``) must not pull torch, Lightning or Hydra."""
    pulled = list(reqs["core"]) + [r for e in extras for r in reqs["extras"].get(e, [])]
    bad = sorted({requirement_name(r) for r in pulled} & FORBIDDEN)
    if bad:
        raise RuntimeError(
            f"the runtime's requirements (core + {list(extras)}) include {bad}: "
            "move them to the `train` extra in pyproject.toml"
        )


# --- the bundle --------------------------------------------------------------------------------


def _copy_model(exports: Path, net: str, dst: Path) -> dict:
    onnx, card_path = exports / f"{net}.onnx", exports / f"{net}.json"
    if not onnx.exists() or not card_path.exists():
        raise ConfigError(
            f"package.nets lists {net!r}, but {onnx} or its card {card_path.name} is missing: "
            f"run `dvc repro export` (or python -m ellipsemap.stages.export export.nets=[{net}]) first"
        )
    card = json.loads(card_path.read_text())
    digest = sha256_file(onnx)
    if card.get("sha256") and card["sha256"] != digest:
        raise ConfigError(
            f"{onnx} does not match the sha256 in {card_path.name}: the model and its card "
            "come from different exports; re-run the export stage"
        )
    if "parity" not in card:
        log.warning(
            "%s: the card has no parity check: not written by the export stage (an untrained or "
            "hand-made export?)",
            card_path,
        )
    dst.mkdir(parents=True, exist_ok=True)
    shutil.copy2(onnx, dst / onnx.name)
    shutil.copy2(card_path, dst / card_path.name)
    return {
        "onnx": f"models/{onnx.name}",
        "card": f"models/{card_path.name}",
        "sha256": digest,
        "net": card.get("architecture", {}).get("net", net),
        "params": card.get("architecture", {}).get("params"),
        "sensor": card.get("sensor"),
        "dataset_checksum": card.get("dataset_checksum"),
        "test_loss": (card.get("check") or {}).get("loss"),
        "trained": "parity" in card,
    }


def file_table(root: Path) -> dict:
    """``{relative path: {"sha256", "bytes"}}`` of every file under ``root`` except the manifest."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.relative_to(root).as_posix() != MANIFEST:
            out[p.relative_to(root).as_posix()] = {"sha256": sha256_file(p), "bytes": p.stat().st_size}
    return out


def verify_manifest(root, manifest: dict | None = None, only=()) -> list[str]:
    """Problems of the files under ``root`` against the manifest (empty: all good). ``only``:
    check just the paths under these prefixes (an installed prefix holds models/ and config/)."""
    root = Path(root)
    manifest = manifest or json.loads((root / MANIFEST).read_text())
    problems = []
    for rel, entry in manifest["files"].items():
        if only and not any(rel.startswith(p) for p in only):
            continue
        p = root / rel
        if not p.is_file():
            problems.append(f"{rel}: missing")
        elif sha256_file(p) != entry["sha256"]:
            problems.append(f"{rel}: sha256 differs from the manifest")
    return problems


def build_bundle(
    out, *, exports, nets, runtime_config=None, deploy=None, root=None, default_net: str | None = None
) -> dict:
    """Write the bundle to ``out`` atomically; returns its manifest."""
    out = Path(out).resolve()
    root = Path(root) if root else source_root()
    runtime_config = Path(runtime_config) if runtime_config else conf_dir() / "runtime"
    deploy = Path(deploy) if deploy else root / "deploy"
    nets = list(nets)
    if not nets:
        raise ConfigError("package.nets is empty: name at least one exported model (e.g. [vgg])")
    default_net = default_net or nets[0]
    if default_net not in nets:
        raise ConfigError(f"package.default_net={default_net!r} is not in package.nets={nets}")
    configs = sorted(runtime_config.glob("*.yaml"))
    if not configs:
        raise ConfigError(f"no runtime config (*.yaml) in {runtime_config}")
    missing = [n for n in ("install.sh", "ellipsemap.service", "RUNBOOK.md") if not (deploy / n).exists()]
    if missing:
        raise ConfigError(f"the deploy folder {deploy} lacks {missing}")

    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        info = source_info(root)
        wheel = build_wheel(root, staging, epoch=info.get("commit_time"))
        reqs = wheel_requirements(wheel)
        check_runtime_requirements(reqs, extras=("replay", "ros2"))
        models = {net: _copy_model(Path(exports), net, staging / "models") for net in nets}
        (staging / "config" / "runtime").mkdir(parents=True)
        for c in configs:
            shutil.copy2(c, staging / "config" / "runtime" / c.name)
        (staging / "deploy").mkdir()
        for f in sorted(deploy.iterdir()):
            if f.is_file() and not f.name.startswith(".") and f.suffix not in (".pyc",):
                dst = staging / (f.name if f.name in TOP_LEVEL else f"deploy/{f.name}")
                shutil.copy2(f, dst)
                if f.name in EXECUTABLE:
                    dst.chmod(0o755)
        manifest = {
            "format": MANIFEST_FORMAT,
            "name": "ellipsemap",
            "version": __version__,
            "wheel": wheel.name,
            "python_requires": reqs["python"],
            "requires": reqs["core"],
            "extras": {e: reqs["extras"].get(e, []) for e in ("replay", "ros2")},
            "install_extras": ["replay"],
            "models": models,
            "default_model": models[default_net]["onnx"],
            "config_dir": "config/runtime",
            "source": info,
            "files": file_table(staging),
        }
        (staging / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
        problems = verify_manifest(staging, manifest)
        if problems:  # pragma: no cover - a file changed under us
            raise RuntimeError("the bundle does not match its own manifest: " + "; ".join(problems))
        os.chmod(staging, 0o755)
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            os.replace(out, old / out.name)
            os.replace(staging, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return manifest
