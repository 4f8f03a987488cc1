# @package _global_
# The paper's recipe: 4,000,000 scans; training on a GPU.
profile_name: paper
data:
  n_scans: 4000000
train:                 # the paper's recipe: Adam at 1e-4 for 200 epochs; a GPU, DDP over its devices
  lr: 1.0e-4
  schedule:
    name: constant
  batch_size: 256
  max_epochs: 200
  max_time: null
  precision: auto
  accelerator: gpu
  devices: auto
  strategy: ddp
  num_workers: 4
  eval_batch_size: 4096
  log_every_steps: 200
scan_net:              # the one-pass detector, a budget in scenes seen
  max_time: null
  max_samples: 10000000
