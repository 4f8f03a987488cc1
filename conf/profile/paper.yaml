# @package _global_
# The paper's recipe: 4,000,000 scans; training on a GPU.
profile_name: paper
data:
  n_scans: 4000000
