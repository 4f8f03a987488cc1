# The paper's least-squares baseline (Table V): bounded trust-region least squares of the
# algebraic ellipse residual on the Cartesian hit points. Keyword arguments of
# ellipsemap.baselines.LeastSquaresDetector (the same values are its defaults).
min_hits: 5          # fewer hits: NoFit
radius_min: 0.01     # m, bounds on rx, ry (the paper's are not given; 0.5 = the dataset's largest)
radius_max: 0.5
method: dogbox       # scipy.optimize.least_squares: dogleg in a box ("trf" also takes bounds)
max_nfev: 200
tol: 1.0e-8          # ftol = xtol = gtol
