seed: 0
workers: 0
paths:
  data: data/synthetic
  scenes: data/scenes
  models: models
  exports: exports
  metrics: metrics
  reports: reports
  figures: reports/figures
sensor:
  name: hokuyo_utm30lx
  angle_min_deg: -135.0
  angle_increment_deg: 0.25
  n_beams: 1081
  range_min: 0.1
  range_max: 10.0
  rate_hz: 20.0
data:
  n_scans: 4000000
  split:
    train: 0.7
    val: 0.15
    test: 0.15
  centre: area
  rx_min: 0.05
  rx_max: 0.5
  ry_min: 0.05
  psi_min_deg: -90.0
  psi_max_deg: 90.0
  noise_sd: 0.01
  min_hits: 5
  shard_size: 100000
scenes:
  n_scenes: 150000
  split:
    train: 0.8
    val: 0.1
    test: 0.1
  shard_size: 10000
  n_min: 0
  n_max: 12
  p_touch: 0.4
  gap_min: 0.005
  gap_max: 0.1
  p_wall: 0.5
  max_walls: 3
  wall_length:
  - 1.0
  - 8.0
  max_boxes: 4
  box_side:
  - 0.1
  - 1.0
  max_attempts: 50
  touching: 0.05
model:
  _target_: ellipsemap.learn.models.build_model
  name: vgg
  n_beams: 1081
  angle_min_deg: -135.0
  angle_increment_deg: 0.25
  head: log_shape
  init: kaiming
  psi_frame: world
  frame: scaled
  norm: none
  normalization: scaled
  relative:
    offset: 0.1
    span: 1.0
  miss: zero
train:
  batch_size:
    alexnet: 64
    vgg: 64
  lr:
    alexnet: 0.001
    vgg: 0.0005
  weight_decay: 0.0
  gradient_clip_val:
    alexnet: 1.0
    vgg: 1.0
  schedule:
    name: onecycle
    warmup:
      alexnet: 0.1
      vgg: 0.3
    div_start: 25.0
    div_final: 10000.0
  loss: symmetric
  aux:
    radii: 1.0
    orientation: 1.0
  precision: auto
  max_epochs: -1
  max_steps: -1
  max_time:
    alexnet: 7
    vgg: 21
  max_samples: null
  tuned_samples:
    alexnet: 184000
    vgg: 952000
  budget_warning: 0.5
  reference_loss:
    alexnet:
      samples:
      - 29440
      - 149632
      loss:
      - 0.0984
      - 0.0683
    vgg:
      samples:
      - 74560
      - 343168
      loss:
      - 0.088
      - 0.0587
  n_train: null
  epoch_scans: 50000
  n_val: 5000
  n_test: 10000
  n_eval_train: 5000
  eval_batch_size: 1024
  num_workers: 0
  accelerator: auto
  devices: auto
  strategy: auto
  num_nodes: 1
  threads: null
  compile: false
  monitor: val/loss
  checkpoint_every_steps: null
  resume: true
  log_every_steps: 50
  progress_bar: 10
scan_net:
  net:
    channels:
    - 16
    - 24
    - 32
    - 48
    - 64
    - 96
    step_clip: 0.5
    radius_init: 0.2
  loss:
    objectness: 1.0
    objectness_objects: 1.0
    aux_radii: 1.0
  grouping:
    threshold: 0.3
    radius: 1.3
    min_reach: 0.04
    min_votes: 3
    max_objects: 32
    occlusion_beams: 1
  batch_size: 32
  eval_batch_size: 256
  lr: 0.002
  weight_decay: 0.0
  schedule:
    name: onecycle
    warmup: 0.1
    div_start: 25.0
    div_final: 10000.0
  max_time: 21
  max_samples: null
  max_epochs: -1
  epoch_scenes: 10000
  n_train: null
  n_val: 1000
  n_test: null
detectors:
  least_squares:
    min_hits: 5
    radius_min: 0.01
    radius_max: 0.5
    method: dogbox
    max_nfev: 200
    tol: 1.0e-08
  ransac:
    min_hits: 5
    n_iterations: 100
    inlier_threshold: 0.03
    seed: 0
    radius_min: 0.01
    radius_max: 0.5
    method: dogbox
    max_nfev: 200
    tol: 1.0e-08
  direct:
    min_hits: 5
  sensor_aware:
    min_hits: 5
    sigma: 0.01
    radius_min: 0.05
    radius_max: 0.5
    radius_prior_mean: 0.2
    radius_prior_sd: 0.2
    free_beams: 2
    free_weight: 1.0
    grid_angles: 12
    grid_aspects:
    - 0.1
    - 0.2
    - 0.35
    - 0.5
    - 0.7
    - 0.9
    n_starts: 4
    direct_start: true
    refine_scales:
    - 1.05
    - 1.1
    - 1.2
    - 1.35
    - 1.5
    max_iterations: 15
    lm_lambda0: 0.001
    fd_step: 1.0e-07
    xtol: 0.0001
    ftol: 0.0001
    batch_beams: 1024
export:
  nets:
  - alexnet
  - vgg
  opset: 17
  parity_tol: 0.0001
  n_check: 4000
  noise_ranges:
  - 0
  - 2
  - 4
  - 6
  - 8
  - 10.5
  int8: qat
  int8_max_ratio: 1.5
  qat:
    steps:
      alexnet: 0
      vgg: 60
    lr: 2.0e-05
    batch_size: 128
    calibration_batches: 50
    range_quantile:
    - 0.25
    - 0.5
    - 0.75
    float_first_conv: true
    weight_bits: 7
    loss: symmetric
    n_train: 400000
    seed: 0
    threads: null
    n_val: 2000
    eval_every: 20
  n_calibration: 512
  static_weight_bits: 7
  one_pass: scan
  one_pass_check: 2000
  one_pass_parity: 64
  one_pass_sigma_hidden: 0.01
evaluate:
  classical:
  - least_squares
  - ransac
  - direct
  - sensor_aware
  nets:
  - alexnet
  - vgg
  splits:
  - train
  - val
  - test
  n_classical:
    train: 1000
    val: 1000
    test: 2000
  n_cnn:
    train: 5000
    val: 5000
    test: 20000
  timing_repeats: 100
  n_mean_radii: 100000
  threads: 2
legs:
  recordings:
  - data/real/labelled/legs_positive_1_extracted.bag
  - data/real/labelled/legs_positive_3_extracted.bag
  scan_topic: /training_scan
  label_topic: /leg_cluster_positions
  nets:
  - alexnet
  - vgg
  - scan
  int8: true
  classical:
  - least_squares
  - ransac
  - direct
  - sensor_aware
  max_scans: null
  scan_limit:
    least_squares: 10
    ransac: 10
  models: null
  runtime: null
  resampled_runtime:
    min_hits: 4
  threads: 2
  max_offset: 0.12
  radius_min: 0.02
  radius_max: 0.15
  label_surface: 0.03
  track_gate: 0.3
  track_max_gap: 1.0
  min_leg_scans: 5
  example_scan: 40
  figure_detectors:
  - vgg
  - sensor_aware
  figure_near: 0.5
  figure_margin: 0.6
one_pass:
  detectors:
  - scan
  - scan.int8
  - vgg
  - vgg.int8
  - sensor_aware
  reference: vgg
  one_pass: scan
  n_scenes: 2000
  apart_scenes: null
  n_single: 3000
  min_visible: 5
  gate_min: 0.1
  targets:
    single_ratio: 1.1
    touching_gap: 0.05
    touching_recall: 0.95
    apart_gap: 0.3
    growth: 1.3
    share: 0.25
    scans_per_s: 200
  timing:
    objects:
    - 1
    - 5
    - 10
    - 20
    scans: 600
    block: 25
    warmup: 20
    threads: 2
    models:
    - scan
    - scan.int8
    - vgg
    - vgg.int8
sim:
  scenario: paper
  duration: null
  rate_hz: null
  noise_sd: null
  seed: null
  batch: 128
sitl:
  detectors:
  - vgg
  - vgg.int8
  - scan
  - sensor_aware
  families:
  - table6
  - table7
  - table8
  - table9
  scenes:
  - multi
  - multi_moving
  - half_hidden
  - crowded
  duration: null
  seed: 0
  workers: 2
  threads: 1
  gate: 1.0
  mot_distance: 0.5
  gospa_c: 1.0
  gospa_p: 2.0
  visible_hits: 5
  memory: 5.0
  figures: true
  animation:
    scene: multi
    seconds: 20.0
    every: 2
    fps: 10
package:
  nets:
  - vgg.int8
  - vgg
  default_net: null
  runtime_config: null
  deploy: null
  out: dist
profile_name: laptop
