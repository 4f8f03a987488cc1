# ellipsemap: the config every stage composes. Override anything on the command line,
# e.g. `python -m ellipsemap.stages.generate profile=smoke data.n_scans=2000`, or through DVC,
# `dvc exp run -S data.noise_sd=0.02` (DVC composes this file into params.yaml).
defaults:
  - _self_
  - sensor: utm30lx
  - data: paper
  - scenes: default
  - model: cnn        # both nets, model.name picks one (vgg by default); DVC's train@<net> sets model.name
  - train: default
  - scan_net: default   # the one-pass detector: one net over the whole scan (learn/scan_net.py)
  - detector@detectors.least_squares: least_squares
  - detector@detectors.ransac: ransac
  - detector@detectors.direct: direct
  - detector@detectors.sensor_aware: sensor_aware
  - export: default
  - evaluate: default
  - legs: default
  - one_pass: default
  - sim: default
  - sitl: default
  - package: default
  - profile: laptop
  - override hydra/job_logging: stdout

seed: 0
workers: 0   # processes for data generation, 0 = one per core; the files never depend on it

paths:
  data: data/synthetic
  scenes: data/scenes
  models: models
  exports: exports
  metrics: metrics
  reports: reports
  figures: reports/figures

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
