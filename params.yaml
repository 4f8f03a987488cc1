seed: 0
workers: 0
paths:
  data: data/synthetic
  models: models
  exports: exports
  metrics: metrics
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
profile_name: laptop
