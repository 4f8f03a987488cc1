# The ellipsemap pipeline. `dvc repro` runs it on params.yaml (the composition of conf/);
# `dvc exp run -S key=value` composes conf/ with the override first (DVC's Hydra support).
# Each stage lists exactly the code, data and params it reads.
stages:
  generate:
    cmd: python -m ellipsemap.stages.generate -cd . -cn params
    deps:
      - src/ellipsemap/__init__.py
      - src/ellipsemap/compose.py
      - src/ellipsemap/data/__init__.py
      - src/ellipsemap/data/build.py
      - src/ellipsemap/data/distribution.py
      - src/ellipsemap/data/shards.py
      - src/ellipsemap/data/store.py
      - src/ellipsemap/data/synthesize.py
      - src/ellipsemap/sensor.py
      - src/ellipsemap/stages/__init__.py
      - src/ellipsemap/stages/generate.py
    params:
      - seed
      - sensor
      - data
      - paths.data
    outs:
      - data/synthetic
  scenes:
    # multi-object scenes (ellipses, some touching, among walls and boxes) for a one-pass detector
    cmd: python -m ellipsemap.stages.scenes -cd . -cn params
    deps:
      - src/ellipsemap/__init__.py
      - src/ellipsemap/compose.py
      - src/ellipsemap/data/__init__.py
      - src/ellipsemap/data/distribution.py
      - src/ellipsemap/data/scene_build.py
      - src/ellipsemap/data/scenes.py
      - src/ellipsemap/data/shards.py
      - src/ellipsemap/data/store.py
      - src/ellipsemap/geometry.py
      - src/ellipsemap/sensor.py
      - src/ellipsemap/stages/__init__.py
      - src/ellipsemap/stages/scenes.py
    params:
      - seed
      - sensor
      - data
      - scenes
      - paths.scenes
    outs:
      - data/scenes
  train:
    # train@alexnet, train@vgg. The composed params.yaml holds one `model` node (conf/config.yaml's
    # default net, conf/model/cnn.yaml); the stage sets its name, the nets share the rest.
    # models/<net>/ persists so that a killed run resumes from last.ckpt; a run of another config
    # (fingerprint in the checkpoint) clears it and starts afresh.
    foreach:
      - alexnet
      - vgg
    do:
      cmd: python -m ellipsemap.stages.train -cd . -cn params model.name=${item}
      deps:
        - src/ellipsemap/__init__.py
        - src/ellipsemap/compose.py
        - src/ellipsemap/data/__init__.py
        - src/ellipsemap/data/store.py
        - src/ellipsemap/host.py
        - src/ellipsemap/learn/__init__.py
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
        - src/ellipsemap/sensor.py
        - src/ellipsemap/stages/__init__.py
        - src/ellipsemap/stages/train.py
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
  train_scan:
    # the one-pass detector (learn/scan_net.py) on the multi-object scenes; resumes like train@<net>
    cmd: python -m ellipsemap.stages.train_scan -cd . -cn params
    deps:
      - src/ellipsemap/__init__.py
      - src/ellipsemap/compose.py
      - src/ellipsemap/data/__init__.py
      - src/ellipsemap/data/distribution.py
      - src/ellipsemap/data/scenes.py
      - src/ellipsemap/data/store.py
      - src/ellipsemap/evaluation/__init__.py
      - src/ellipsemap/evaluation/scenes.py
      - src/ellipsemap/geometry.py
      - src/ellipsemap/grouping.py
      - src/ellipsemap/host.py
      - src/ellipsemap/learn/__init__.py
      - src/ellipsemap/learn/budget.py
      - src/ellipsemap/learn/curves.py
      - src/ellipsemap/learn/datamodule.py
      - src/ellipsemap/learn/fit.py
      - src/ellipsemap/learn/loss.py
      - src/ellipsemap/learn/models.py
      - src/ellipsemap/learn/module.py
      - src/ellipsemap/learn/normalization.py
      - src/ellipsemap/learn/precision.py
      - src/ellipsemap/learn/scan_fit.py
      - src/ellipsemap/learn/scan_loss.py
      - src/ellipsemap/learn/scan_net.py
      - src/ellipsemap/learn/schedule.py
      - src/ellipsemap/sensor.py
      - src/ellipsemap/settings.py
      - src/ellipsemap/stages/__init__.py
      - src/ellipsemap/stages/train_scan.py
      - data/scenes
    params:   # scan_net less its grouping (the export's: it changes no weight)
      - seed
      - scan_net.net
      - scan_net.loss
      - scan_net.batch_size
      - scan_net.eval_batch_size
      - scan_net.lr
      - scan_net.weight_decay
      - scan_net.schedule
      - scan_net.max_time
      - scan_net.max_samples
      - scan_net.max_epochs
      - scan_net.epoch_scenes
      - scan_net.n_train
      - scan_net.n_val
      - scan_net.n_test
      - train
      - paths.scenes
      - paths.models
      - paths.metrics
    outs:
      - models/scan:
          persist: true
    metrics:
      - metrics/train_scan.json:
          cache: false
  fig5:
    # the paper's Fig. 5 as one PNG, both nets (the `plots:` entry below draws it in `dvc plots show`)
    cmd: python -m ellipsemap.stages.fig5
    deps:
      - src/ellipsemap/__init__.py
      - src/ellipsemap/data/__init__.py
      - src/ellipsemap/data/store.py
      - src/ellipsemap/learn/__init__.py
      - src/ellipsemap/learn/curves.py
      - src/ellipsemap/learn/loss.py
      - src/ellipsemap/learn/models.py
      - src/ellipsemap/sensor.py
      - src/ellipsemap/stages/__init__.py
      - src/ellipsemap/stages/fig5.py
      - metrics/train_alexnet_curves.csv
      - metrics/train_vgg_curves.csv
    plots:
      - reports/figures/loss_curves.png:
          cache: false
  export:
    cmd: python -m ellipsemap.stages.export -cd . -cn params
    deps:
      - src/ellipsemap/__init__.py
      - src/ellipsemap/compose.py
      - src/ellipsemap/data/__init__.py
      - src/ellipsemap/data/distribution.py
      - src/ellipsemap/data/scenes.py
      - src/ellipsemap/data/store.py
      - src/ellipsemap/evaluation/__init__.py
      - src/ellipsemap/evaluation/errors.py
      - src/ellipsemap/evaluation/scenes.py
      - src/ellipsemap/geometry.py
      - src/ellipsemap/grouping.py
      - src/ellipsemap/host.py
      - src/ellipsemap/learn/__init__.py
      - src/ellipsemap/learn/budget.py
      - src/ellipsemap/learn/curves.py
      - src/ellipsemap/learn/datamodule.py
      - src/ellipsemap/learn/export.py
      - src/ellipsemap/learn/fit.py
      - src/ellipsemap/learn/int8.py
      - src/ellipsemap/learn/loss.py
      - src/ellipsemap/learn/models.py
      - src/ellipsemap/learn/module.py
      - src/ellipsemap/learn/normalization.py
      - src/ellipsemap/learn/precision.py
      - src/ellipsemap/learn/qat.py
      - src/ellipsemap/learn/scan_export.py
      - src/ellipsemap/learn/scan_fit.py
      - src/ellipsemap/learn/scan_loss.py
      - src/ellipsemap/learn/scan_net.py
      - src/ellipsemap/learn/schedule.py
      - src/ellipsemap/sensor.py
      - src/ellipsemap/settings.py
      - src/ellipsemap/stages/__init__.py
      - src/ellipsemap/stages/export.py
      - models/alexnet
      - models/vgg
      - metrics/train_alexnet.json
      - metrics/train_vgg.json
      - data/synthetic
      - data/scenes
      - models/scan
      - metrics/train_scan.json
    params:
      - export
      - scan_net.grouping
      - paths.data
      - paths.scenes
      - paths.models
      - paths.exports
      - paths.metrics
    outs:
      - exports
  evaluate:
    cmd: python -m ellipsemap.stages.evaluate -cd . -cn params
    deps:
      - src/ellipsemap/__init__.py
      - src/ellipsemap/baselines/__init__.py
      - src/ellipsemap/baselines/_common.py
      - src/ellipsemap/baselines/direct.py
      - src/ellipsemap/baselines/least_squares.py
      - src/ellipsemap/baselines/ransac.py
      - src/ellipsemap/baselines/sensor_aware.py
      - src/ellipsemap/compose.py
      - src/ellipsemap/data/__init__.py
      - src/ellipsemap/data/store.py
      - src/ellipsemap/evaluation/__init__.py
      - src/ellipsemap/evaluation/compare.py
      - src/ellipsemap/evaluation/errors.py
      - src/ellipsemap/evaluation/report.py
      - src/ellipsemap/geometry.py
      - src/ellipsemap/grouping.py
      - src/ellipsemap/mapping
      - src/ellipsemap/perception
      - src/ellipsemap/runtime/__init__.py
      - src/ellipsemap/runtime/clock.py
      - src/ellipsemap/runtime/config.py
      - src/ellipsemap/runtime/detector.py
      - src/ellipsemap/runtime/inputs.py
      - src/ellipsemap/runtime/one_pass.py
      - src/ellipsemap/runtime/resample.py
      - src/ellipsemap/runtime/situation_awareness.py
      - src/ellipsemap/sensor.py
      - src/ellipsemap/settings.py
      - src/ellipsemap/stages/__init__.py
      - src/ellipsemap/stages/evaluate.py
      - data/synthetic
      - exports
    params:
      - evaluate
      - detectors
      - paths.data
      - paths.exports
      - paths.metrics
      - paths.reports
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
  legs:
    # leg recall on the labelled real recordings, every detector through the runtime (reports/legs.md)
    cmd: python -m ellipsemap.stages.legs -cd . -cn params
    deps:
      - src/ellipsemap/__init__.py
      - src/ellipsemap/baselines/__init__.py
      - src/ellipsemap/baselines/_common.py
      - src/ellipsemap/baselines/direct.py
      - src/ellipsemap/baselines/least_squares.py
      - src/ellipsemap/baselines/ransac.py
      - src/ellipsemap/baselines/sensor_aware.py
      - src/ellipsemap/compose.py
      - src/ellipsemap/data/__init__.py
      - src/ellipsemap/data/store.py
      - src/ellipsemap/evaluation/__init__.py
      - src/ellipsemap/evaluation/labelled.py
      - src/ellipsemap/evaluation/legs.py
      - src/ellipsemap/evaluation/legs_report.py
      - src/ellipsemap/geometry.py
      - src/ellipsemap/grouping.py
      - src/ellipsemap/host.py
      - src/ellipsemap/mapping
      - src/ellipsemap/perception
      - src/ellipsemap/runtime/__init__.py
      - src/ellipsemap/runtime/clock.py
      - src/ellipsemap/runtime/config.py
      - src/ellipsemap/runtime/detector.py
      - src/ellipsemap/runtime/frames.py
      - src/ellipsemap/runtime/inputs.py
      - src/ellipsemap/runtime/one_pass.py
      - src/ellipsemap/runtime/poses.py
      - src/ellipsemap/runtime/resample.py
      - src/ellipsemap/runtime/ros/__init__.py
      - src/ellipsemap/runtime/ros/messages.py
      - src/ellipsemap/runtime/ros/node.py
      - src/ellipsemap/runtime/ros/serialise.py
      - src/ellipsemap/runtime/situation_awareness.py
      - src/ellipsemap/sensor.py
      - src/ellipsemap/settings.py
      - src/ellipsemap/stages/__init__.py
      - src/ellipsemap/stages/legs.py
      - data/real/labelled
      - conf/runtime
      - exports
    params:
      - sensor
      - legs
      - detectors
      - paths.exports
      - paths.metrics
      - paths.reports
      - paths.figures
    metrics:
      - metrics/legs.json:
          cache: false
    outs:
      - reports/legs.md:
          cache: false
      - reports/figures/legs.png:
          cache: false
  one_pass:
    # the one-pass detector beside the per-segment VGG and the classical fit (reports/one_pass.md)
    cmd: python -m ellipsemap.stages.one_pass -cd . -cn params
    deps:
      - src/ellipsemap/__init__.py
      - src/ellipsemap/baselines/__init__.py
      - src/ellipsemap/baselines/_common.py
      - src/ellipsemap/baselines/direct.py
      - src/ellipsemap/baselines/least_squares.py
      - src/ellipsemap/baselines/ransac.py
      - src/ellipsemap/baselines/sensor_aware.py
      - src/ellipsemap/compose.py
      - src/ellipsemap/data/__init__.py
      - src/ellipsemap/data/distribution.py
      - src/ellipsemap/data/scenes.py
      - src/ellipsemap/data/store.py
      - src/ellipsemap/evaluation/__init__.py
      - src/ellipsemap/evaluation/one_pass.py
      - src/ellipsemap/evaluation/one_pass_report.py
      - src/ellipsemap/evaluation/scenes.py
      - src/ellipsemap/geometry.py
      - src/ellipsemap/grouping.py
      - src/ellipsemap/host.py
      - src/ellipsemap/learn/__init__.py
      - src/ellipsemap/learn/export.py
      - src/ellipsemap/learn/loss.py
      - src/ellipsemap/learn/models.py
      - src/ellipsemap/mapping
      - src/ellipsemap/perception
      - src/ellipsemap/runtime/__init__.py
      - src/ellipsemap/runtime/clock.py
      - src/ellipsemap/runtime/config.py
      - src/ellipsemap/runtime/detector.py
      - src/ellipsemap/runtime/inputs.py
      - src/ellipsemap/runtime/one_pass.py
      - src/ellipsemap/runtime/resample.py
      - src/ellipsemap/runtime/situation_awareness.py
      - src/ellipsemap/sensor.py
      - src/ellipsemap/settings.py
      - src/ellipsemap/sim
      - src/ellipsemap/stages/__init__.py
      - src/ellipsemap/stages/one_pass.py
      - data/scenes
      - data/synthetic
      - conf/runtime
      - exports
    params:
      - one_pass
      - detectors
      - paths.scenes
      - paths.data
      - paths.exports
      - paths.metrics
      - paths.reports
      - paths.figures
    metrics:
      - metrics/one_pass.json:
          cache: false
    outs:
      - reports/one_pass.md:
          cache: false
      - reports/figures/one_pass.png:
          cache: false
  sitl:
    cmd: python -m ellipsemap.stages.sitl -cd . -cn params
    deps:
      - src/ellipsemap/__init__.py
      - src/ellipsemap/baselines/__init__.py
      - src/ellipsemap/baselines/_common.py
      - src/ellipsemap/baselines/direct.py
      - src/ellipsemap/baselines/least_squares.py
      - src/ellipsemap/baselines/ransac.py
      - src/ellipsemap/baselines/sensor_aware.py
      - src/ellipsemap/compose.py
      - src/ellipsemap/data/__init__.py
      - src/ellipsemap/data/store.py
      - src/ellipsemap/geometry.py
      - src/ellipsemap/grouping.py
      - src/ellipsemap/mapping
      - src/ellipsemap/perception
      - src/ellipsemap/runtime/__init__.py
      - src/ellipsemap/runtime/clock.py
      - src/ellipsemap/runtime/config.py
      - src/ellipsemap/runtime/detector.py
      - src/ellipsemap/runtime/inputs.py
      - src/ellipsemap/runtime/one_pass.py
      - src/ellipsemap/runtime/resample.py
      - src/ellipsemap/runtime/situation_awareness.py
      - src/ellipsemap/sensor.py
      - src/ellipsemap/settings.py
      - src/ellipsemap/sim/__init__.py
      - src/ellipsemap/sim/campaign.py
      - src/ellipsemap/sim/metrics.py
      - src/ellipsemap/sim/raycast.py
      - src/ellipsemap/sim/report.py
      - src/ellipsemap/sim/scenario.py
      - src/ellipsemap/sim/simulate.py
      - src/ellipsemap/sim/sitl.py
      - src/ellipsemap/sim/trajectory.py
      - src/ellipsemap/sim/world.py
      - src/ellipsemap/stages/__init__.py
      - src/ellipsemap/stages/sitl.py
      - conf/sim/scenario
      - conf/runtime
      - exports
    params:
      - seed
      - sitl
      - detectors
      - paths.exports
      - paths.metrics
      - paths.reports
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
    cmd: python -m ellipsemap.stages.package -cd . -cn params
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
