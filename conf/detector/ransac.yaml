# The paper's RANSAC baseline (Table V): 3-point circle candidates, inlier count, least-squares
# refit of the best candidate's inliers. Keyword arguments of ellipsemap.baselines.RansacDetector.
min_hits: 5
n_iterations: 100        # random 3-point candidates per scan
inlier_threshold: 0.03   # m, distance to the candidate circle (3 sd of the range noise)
seed: 0                  # the RNG is re-seeded with this for every scan (reproducible)
radius_min: 0.01         # m, candidates outside are dropped; bounds of the refit
radius_max: 0.5
method: dogbox           # the refit, as in least_squares.yaml
max_nfev: 200
tol: 1.0e-8
