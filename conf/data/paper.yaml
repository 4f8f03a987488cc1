# The paper's synthetic dataset: one elliptical cylinder per scan (docs/paper.md, "Dataset").
n_scans: 4000000        # after rejection, all splits together
split:                  # fractions of n_scans, summing to 1
  train: 0.70
  val: 0.15
  test: 0.15
centre: area            # centre uniform over the field of view's area ("area") or over range ("radius")
rx_min: 0.05            # rx ~ U[rx_min, rx_max] m
rx_max: 0.5
ry_min: 0.05            # ry ~ U[ry_min, rx] m
psi_min_deg: -90.0      # psi ~ U[psi_min, psi_max)
psi_max_deg: 90.0
noise_sd: 0.01          # Gaussian range noise (m) on every hit
min_hits: 5             # scans with fewer hits are rejected
shard_size: 100000      # scans per shard file
