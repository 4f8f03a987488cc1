# Geometric fit in range space that knows the sensor: measured vs ray-cast ranges of the hit
# beams, free beams beside the segment must miss, size prior, grid + multi-start
# Levenberg-Marquardt. Keyword arguments of ellipsemap.baselines.SensorAwareDetector.
min_hits: 5
sigma: 0.01                # m, range noise sd (the dataset's)
radius_min: 0.05           # m, hard bounds on rx, ry: the dataset's size prior
radius_max: 0.5
radius_prior_mean: 0.2     # m, weak Gaussian prior on each radius; sd 0 disables it
radius_prior_sd: 0.2
free_beams: 2              # free beams checked on each side of the segment
free_weight: 1.0           # weight of their penetration (half chord / sigma)
grid_angles: 12            # orientations of the start grid over 180 deg
grid_aspects: [0.1, 0.2, 0.35, 0.5, 0.7, 0.9]   # ry / rx of the start grid
n_starts: 4                # orientation sectors: the best grid shape of each starts an LM
direct_start: true         # the direct fit of the points as one more start
refine_scales: [1.05, 1.1, 1.2, 1.35, 1.5]   # valley restarts: the winner grown by these (radii x scale, centre
                           # pushed back along the bearing) and solved again; [] = none
max_iterations: 15         # LM iterations per start
lm_lambda0: 1.0e-3         # initial Marquardt damping
fd_step: 1.0e-7            # relative step of the forward-difference Jacobian
xtol: 1.0e-4               # a start stops when its step is below this (m, rad) ...
ftol: 1.0e-4               # ... or its cost falls by less than this, relative
batch_beams: 1024          # fit_batch: scans solved together up to this many padded hits
