# The ellipsemap pipeline. `dvc repro` runs it on params.yaml (the composition of conf/);
# `dvc exp run -S key=value` composes conf/ with the override first (DVC's Hydra support).
# Each stage lists exactly the code, data and params it reads.
stages:
  generate:
    cmd: python -m ellipsemap.generate -cd . -cn params
    deps:
      - src/ellipsemap/generate.py
      - src/ellipsemap/config.py
      - src/ellipsemap/sensor.py
      - src/ellipsemap/data/distribution.py
      - src/ellipsemap/data/synthesize.py
      - src/ellipsemap/data/store.py
      - src/ellipsemap/data/build.py
    params:
      - seed
      - sensor
      - data
      - paths.data
    outs:
      - data/synthetic
