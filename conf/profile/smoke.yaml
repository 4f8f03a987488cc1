# @package _global_
# Seconds, for tests: a few thousand scans.
profile_name: smoke
data:
  n_scans: 6000
  shard_size: 1000
