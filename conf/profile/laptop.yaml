# @package _global_
# The default: a 2-core CPU laptop. The full 4M-scan dataset is cheap to generate.
profile_name: laptop
