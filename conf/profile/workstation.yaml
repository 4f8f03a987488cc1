# @package _global_
# For users who can wait: a budget in scans seen (the same model on any machine), hours on a
# many-core CPU or a GPU. The dataset and recipe are the laptop's; only the budget grows.
profile_name: workstation
train:
  max_epochs: -1
  max_time: null
  max_samples:         # scans seen per net, all ranks together
    alexnet: 8000000
    vgg: 12000000
  batch_size: 256
  epoch_scans: 500000  # per-epoch curves
  n_val: 20000
  n_test: null         # the whole test split
  n_eval_train: 100000
  precision: auto
  num_workers: 2
scan_net:              # the one-pass detector, a budget in scenes seen
  max_time: null
  max_samples: 3000000
