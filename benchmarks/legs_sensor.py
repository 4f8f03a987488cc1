"""A net trained on another LIDAR's own beams, against the UTM-30LX net resampled onto them.

    python benchmarks/legs_sensor.py

For each sensor of ``legs_sensor.yaml``: the dataset (generated for that ``sensor=`` config when
the spec gives ``n_scans``), then `python -m ellipsemap.stages.train` and `... export` of one net
at the same budget in scans seen, into ``models/legs_sensor/<sensor>/``; a sensor whose ONNX model
exists is not trained again (delete its folder to redo it). Then the `legs` stage scores the
models on the labelled recordings (``reports/legs_sensor/``: legs.md, legs.json, legs.png).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SPEC = Path(__file__).with_suffix(".yaml")
WORK = ROOT / "models" / "legs_sensor"
REPORT = ROOT / "reports" / "legs_sensor"


def run(*args: str) -> None:
    cmd = [sys.executable, "-m", *args]
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, cwd=ROOT, check=True)


def model_for(sensor: str, spec: dict) -> Path:
    s, net = spec["sensors"][sensor], spec["net"]
    work = WORK / sensor
    onnx = work / "exports" / f"{net}.onnx"
    if onnx.exists():
        seen = json.loads((work / "metrics" / f"train_{net}.json").read_text())["samples_seen"]
        if seen < int(spec["max_samples"]):
            sys.exit(
                f"{onnx} was trained on {seen:,} scans, the spec asks {spec['max_samples']:,}: delete {work}"
            )
        return onnx
    data = s.get("data") or str(work / "data")
    common = [
        f"sensor={sensor}",
        f"paths.data={data}",
        f"paths.models={work}",
        f"paths.metrics={work}/metrics",
    ]
    if "n_scans" in s and not (Path(data) / "card.json").exists():
        run("ellipsemap.stages.generate", *common, f"data.n_scans={int(s['n_scans'])}")
    run(
        "ellipsemap.stages.train",
        *common,
        f"model.name={net}",
        "train.max_time=null",
        f"train.max_samples={int(spec['max_samples'])}",
        f"paths.figures={work}/figures",
    )
    run(
        "ellipsemap.stages.export",
        *common,
        f"export.nets=[{net}]",
        "export.int8=none",
        f"paths.exports={work}/exports",
    )
    return onnx


def main() -> None:
    spec = yaml.safe_load(SPEC.read_text())
    k = int(spec["max_samples"]) // 1000
    models = {f"{spec['net']}_{sensor}_{k}k": model_for(sensor, spec) for sensor in spec["sensors"]}
    listed = "{" + ", ".join(f"{name}: {path}" for name, path in models.items()) + "}"
    REPORT.mkdir(parents=True, exist_ok=True)
    run(
        "ellipsemap.stages.legs",
        "legs.nets=[]",
        "legs.classical=[sensor_aware]",
        f"legs.models={listed}",
        f"paths.metrics={REPORT}",
        f"paths.reports={REPORT}",
        f"paths.figures={REPORT}",
    )
    legs = json.loads((REPORT / "legs.json").read_text())
    lines = [
        "# A net for the recordings' own LIDAR against the UTM-30LX net resampled onto it",
        "",
        f"`python benchmarks/legs_sensor.py` ({legs['_meta']['machine']}): one {spec['net']} per sensor, "
        f"the laptop recipe, {int(spec['max_samples']):,} scans seen each; leg recall as in "
        "`reports/legs.md` (the full table: `legs_sensor/legs.md`).",
        "",
        "| model | sensor | beams | train scans/s | test eq. (1) (m) | leg recall | map ids per leg |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for (name, path), sensor in zip(models.items(), spec["sensors"]):
        train = json.loads((WORK / sensor / "metrics" / f"train_{spec['net']}.json").read_text())
        card = json.loads(path.with_suffix(".json").read_text())
        a = legs[name]["all"]
        lines.append(
            f"| {name} | {sensor} | {card['sensor']['n_beams']} | {train['samples_per_s']:.0f} | "
            f"{train['test']['loss']:.4f} | {a['recall']:.3f} | {a['ids_per_leg_mean']:.2f} |"
        )
    (REPORT.parent / "legs_sensor.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
