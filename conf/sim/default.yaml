# The simulator (ellipsemap.sim): which scenario, and what to override in it.
# Scenarios live in conf/sim/scenario/ (one file each, or a family with sweeps);
# `ellipsemap.sim.list_scenarios()` names them all, e.g. paper, multi, multi_moving, room,
# table6/psi=45, table7/rx=0.1, table8/ratio=5, table9/trajectory=2. On a Hydra / DVC command
# line write `:` for `=` (sim.scenario=table6/psi:45) or quote the value.
# Read by `ellipsemap.sim.Simulation.from_config(cfg)` (with the `sensor` group and `seed`).
scenario: paper
duration: null     # s; null: the scenario's own (60 s for every shipped scenario)
rate_hz: null      # Hz; null: the scenario's own (the sensor's 20 Hz)
noise_sd: null     # m, Gaussian range noise; null: the scenario's own (0.01 m)
seed: null         # null: the top-level `seed`
batch: 128         # scans cast at once (memory, not results: any batch gives the same scans)
