# Closed-form ellipse-specific direct fit (Fitzgibbon 1999, Halir & Flusser 1998).
# Keyword arguments of ellipsemap.baselines.DirectDetector: nothing to tune but the hit count.
min_hits: 5
