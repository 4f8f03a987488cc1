# @package _global_
# Seconds, for tests: a few thousand scans.
profile_name: smoke
data:
  n_scans: 6000
  shard_size: 1000
scenes:                # a few hundred multi-object scenes
  n_scenes: 600
  shard_size: 200
train:                 # a few batches of the real nets, fp32, in seconds
  batch_size: 32
  eval_batch_size: 256
  precision: 32-true
  max_epochs: 1
  max_time: null
  epoch_scans: 128
  n_val: 128
  n_test: 128
  n_eval_train: 128
  log_every_steps: 1
  progress_bar: 0
evaluate:              # every detector on a few scans
  n_classical: 40
  n_cnn: 200
  timing_repeats: 5
export:
  one_pass_check: 64
  n_check: 64
  qat: {steps: 3, n_train: 2000, calibration_batches: 2, n_val: 200}
legs:                  # every detector on a few real scans
  max_scans: 8
sitl:                  # one sweep and one scene, a few seconds each
  detectors: [vgg, direct]
  families: [table6]
  scenes: [multi]
  duration: 3.0
  animation:
    seconds: 2.0
scan_net:              # a few batches of the one-pass net
  batch_size: 16
  eval_batch_size: 64
  max_epochs: 1
  max_time: null
  epoch_scenes: 64
  n_val: 32
  n_test: 32
one_pass:              # every detector on a few scenes and scans
  detectors: [scan, vgg, sensor_aware]
  n_scenes: 40
  apart_scenes: 60
  n_single: 40
  timing: {objects: [1, 10], scans: 20, block: 10, warmup: 5, models: [scan, vgg]}
