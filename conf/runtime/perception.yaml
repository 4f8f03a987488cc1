# The scan front end (docs/paper.md Fig. 3, components 1-3). The paper gives none of these numbers. Each
# number's range is declared in perception/front_end.py (FrontEndConfig): a value outside it stops the load.
range_min: 0.1        # m: the range limiter's window (the paper limits the UTM-30LX's 30 m to 10 m)
range_max: 10.0       # m: > range_min
arena_x: null         # [min, max] m in the world: drop returns outside a flight-arena box
arena_y: null         # (walls, floor, ceiling); null = unbounded
arena_z: null
lambda_deg: 20.0      # adaptive breakpoint incidence angle (Borges and Aldon): splits objects a few cm apart
lambda_join_deg: 8.0  # a fragment of under min_hits returns rejoins its neighbour across this looser angle
                      # (an object's grazing edge); null: fragments never rejoin
sigma_r: 0.01         # m: range noise sd in the breakpoint threshold
max_gap: 2            # misses allowed inside one cluster (beams)
near_breaks: true     # a beam nearer than range_min (a sensor's error code at an edge, REP 117's -inf) ends
                      # a cluster: it is no miss to bridge (false: bridged like one, up to max_gap; set it
                      # for a driver that reports no return as 0)
min_hits: 5           # fewer returns: refused (the detector was trained on >= 5)
max_extent: 1.2       # m: larger clusters (walls) are refused; the largest ellipse is 1 m across
drop_fov_edge: true   # refuse clusters cut by the edge of the field of view
max_segments: 32      # keep the nearest clusters
