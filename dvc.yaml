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
  train:
    # train@alexnet, train@vgg. The composed params.yaml holds one `model` node (conf/config.yaml's
    # default net); the stage sets its name, the nets share the rest (a test checks conf/model/).
    # models/<net>/ persists so that a killed run resumes from last.ckpt; a run of another config
    # (fingerprint in the checkpoint) clears it and starts afresh.
    foreach:
      - alexnet
      - vgg
    do:
      cmd: python -m ellipsemap.train -cd . -cn params model.name=${item}
      deps:
        - src/ellipsemap/train.py
        - src/ellipsemap/config.py
        - src/ellipsemap/sensor.py
        - src/ellipsemap/data/store.py
        - src/ellipsemap/learn/budget.py
        - src/ellipsemap/learn/curves.py
        - src/ellipsemap/learn/datamodule.py
        - src/ellipsemap/learn/fit.py
        - src/ellipsemap/learn/loss.py
        - src/ellipsemap/learn/models.py
        - src/ellipsemap/learn/module.py
        - src/ellipsemap/learn/normalization.py
        - src/ellipsemap/learn/precision.py
        - src/ellipsemap/learn/schedule.py
        - data/synthetic
      params:
        - seed
        - model
        - train
        - paths.data
        - paths.models
        - paths.metrics
        - paths.figures
      outs:
        - models/${item}:
            persist: true
      metrics:
        - metrics/train_${item}.json:
            cache: false
      plots:
        - metrics/train_${item}_curves.csv:   # per-epoch rows; drawn by `plots:` below
            cache: false
        - reports/figures/loss_curves_${item}.png:
            cache: false
  fig5:
    # the paper's Fig. 5 as one PNG, both nets (the `plots:` entry below draws it in `dvc plots show`)
    cmd: python -m ellipsemap.fig5
    deps:
      - src/ellipsemap/fig5.py
      - src/ellipsemap/learn/curves.py
      - metrics/train_alexnet_curves.csv
      - metrics/train_vgg_curves.csv
    plots:
      - reports/figures/loss_curves.png:
          cache: false
  export:
    cmd: python -m ellipsemap.export -cd . -cn params
    deps:
      - src/ellipsemap/export.py
      - src/ellipsemap/learn/export.py
      - src/ellipsemap/learn/loss.py
      - src/ellipsemap/learn/models.py
      - src/ellipsemap/learn/module.py
      - src/ellipsemap/learn/qat.py
      - src/ellipsemap/data/store.py
      - src/ellipsemap/metrics.py
      - models/alexnet
      - models/vgg
      - metrics/train_alexnet.json
      - metrics/train_vgg.json
      - data/synthetic
    params:
      - export
      - paths.data
      - paths.models
      - paths.exports
      - paths.metrics
    outs:
      - exports
  evaluate:
    cmd: python -m ellipsemap.evaluate -cd . -cn params
    deps:
      - src/ellipsemap/evaluate.py
      - src/ellipsemap/evaluation.py
      - src/ellipsemap/metrics.py
      - src/ellipsemap/geometry.py
      - src/ellipsemap/baselines
      - src/ellipsemap/runtime/detector.py
      - data/synthetic
      - exports
    params:
      - evaluate
      - detectors
      - paths.data
      - paths.exports
      - paths.metrics
      - paths.figures
    metrics:
      - metrics/detectors.json:
          cache: false
    outs:
      - reports/detectors.md:
          cache: false
      - reports/figures/detectors_examples.png:
          cache: false
      - reports/figures/detectors_breakdown.png:
          cache: false
  sitl:
    cmd: python -m ellipsemap.sitl -cd . -cn params
    deps:
      - src/ellipsemap/sitl.py
      - src/ellipsemap/sim
      - src/ellipsemap/runtime
      - src/ellipsemap/mapping
      - src/ellipsemap/perception
      - src/ellipsemap/baselines
      - src/ellipsemap/geometry.py
      - src/ellipsemap/sensor.py
      - conf/sim/scenario
      - conf/runtime
      - exports
    params:
      - seed
      - sitl
      - detectors
      - paths.exports
      - paths.metrics
      - paths.figures
    metrics:
      - metrics/sitl.json:
          cache: false
    outs:
      - reports/sitl.md:
          cache: false
      - reports/figures/sitl:
          cache: false
  package:
    cmd: python -m ellipsemap.package -cd . -cn params
    deps:
      - src/ellipsemap
      - pyproject.toml
      - README.md
      - deploy
      - conf/runtime
      - exports
    params:
      - package
      - paths.exports
    outs:
      - dist

# Fig. 5 of the paper: both nets' train and val eq. (1) loss per epoch on one chart
# (`dvc plots show`); each train stage also draws its own reports/figures/loss_curves_<net>.png.
plots:
  - loss_curves:
      title: "Fig. 5: eq. (1) loss per epoch (m)"
      x: epoch
      y:
        metrics/train_alexnet_curves.csv: [train_loss, val_loss]
        metrics/train_vgg_curves.csv: [train_loss, val_loss]
      y_label: eq. (1) loss (m)
