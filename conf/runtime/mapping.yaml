# Semantic mapping (error-state EKF per element, association, life cycle): every number the
# mapping code uses. Loaded into `ellipsemap.mapping.MappingConfig` (whose defaults equal this
# file; tests/test_mapping_map.py checks that they agree). Units: m, s, rad.
# In Hydra: a defaults entry `- runtime/mapping@runtime.mapping` puts these keys under
# `runtime.mapping`; `MappingConfig.from_dict(cfg.runtime.mapping)` reads them. Each number's range is
# declared with its field there: a value outside it stops the load (the sds at most 1e3, whose squares
# the filter multiplies by dt^3).

# --- process model (eqs. 8-12): continuous white noise, Q = integral over dt -------------
sigma_a: 0.5          # white acceleration on v, sqrt of its spectral density: m/s^2 per sqrt(Hz)
sigma_alpha: 1.0      # white angular acceleration on w: rad/s^2 per sqrt(Hz)
sigma_r: 0.005        # random walk of the radii: m per sqrt(s)
coast_decay_after: 0.3  # s without a whole or partial view, after which an element's mean velocity
                        # decays (Singer's model): a person hidden behind an obstacle may stop or turn
coast_decay_time: 1.0   # s: the decay's time constant, v exp(-t / this) (.inf = constant velocity, eqs.
                        # 8-9); the covariance stays constant velocity's (for one who kept on), so the
                        # gates' size and max_position_trace are as without the decay

# --- detections (eqs. 13-15): default R when the caller gives none ---------------------
detection_sigma: [0.03, 0.03, 0.05, 0.02, 0.02]  # sd of [tx, ty, psi, rx, ry] (m, m, rad, m, m)
detection_sigma_contour: 0.02  # psi sd grows as this / (rx - ry): a circle has no orientation
detection_sigma_psi_max: 1.5708  # cap of the psi sd (rad), pi/2: no orientation information
detection_frame: sensor   # sensor: detection_sigma's first two are the sd of tx, ty | polar: of the range
                          # and cross-range of the centre, about the detection's bearing (a model card's
                          # detection_sigma_polar: a scan's centre error is mostly in depth)
detection_sigma_range: [] # ranges (m): detection_sigma is then one row per range, interpolated at each
                          # detection's range (a model card's table; [] = one row for every range)

# --- association ------------------------------------------------------------------------
gate_probability: 0.999   # chi-square gate on d^2 = y^T S^-1 y, 5 degrees of freedom
axis_swap: true           # also try [psi + pi/2, ry, rx] (same ellipse, other axis first)
assignment_cost: likelihood  # likelihood: d^2 + ln det S; mahalanobis: d^2 alone
reach_speed: 1.5          # m/s: an element takes only detections centred within where its object could have
                          # strayed from its prediction since it was last seen, at this speed (a walking pace;
                          # raise it for objects that change course faster) ...
reach_margin: 1.0         # ... plus this (m) and its major radius: the gate of an element long unseen grows
                          # with its covariance and would hand its id to another object far away

# --- initiation (eqs. 16-20) ----------------------------------------------------------
init_sigma_v: 1.0     # sd of the initial velocity (m/s) around v = 0
init_sigma_w: 1.0     # sd of the initial turn rate (rad/s) around w = 0
min_radius: 0.01      # radii are kept at or above this (m) after initiation and updates

# --- life cycle -------------------------------------------------------------------------
confirm_hits: 3           # tentative -> confirmed after this many hits ...
confirm_window: 5         # ... within this many scans (occluded scans do not count; confirm_hits <= this <= 64)
max_age: 1.0              # delete when neither updated nor predictably occluded for this long (s)
max_position_trace: 16.0  # delete when trace of the position covariance exceeds this (m^2): ~4-5 s of coasting a static object
max_tentative_misses: 3   # delete a tentative element after this many consecutive misses (>= 1)
occlusion_margin: 0.1     # a return nearer than the element's near side by this much blocks it (m)
occlusion_fraction: 0.5   # occluded when at least this fraction of its beams is blocked
duplicate_fraction: 0.5   # two elements closer than this times the larger major radius are one: the one with fewer hits goes
initiation_clearance: 1.0 # a detection centred inside an element (its ellipse, radii times this; 0 = no
                          # test) starts no element: solid objects do not overlap, it is that element
                          # badly seen: without it a noisy object starts many elements and its id changes (sitl)
partial_inflation: [4.0, 4.0, 100.0, 100.0, 100.0]  # a partial view (cut off by a nearer object) is gated
                          # with the variances of R times these ([tx, ty, psi, rx, ry]); it keeps the
                          # element it matches alive, updates only its centre, and starts no element
partial_position_sigma: 1.0  # sd of the centre of a partial view (m) in that centre-only update: it
                          # bounds the position covariance of a half-hidden object (0 = no update)
partial_reach: 4.0        # a partial view may match an element only when its centre lies within this
                          # times the element's major radius of the predicted centre (tested before the
                          # assignment; .inf = no test): a coasting element's wide gate must not take a
                          # cut-off view of another object; a sliver's centre scatters widely (sitl's multi scenes
                          # score a range of reaches alike, no test worse)
partial_hidden_fraction: 0.0   # a partial view updates its element whole (with the inflated R) when the scan
                          # hides less than this share of the beams the element's ellipse would cover (0 =
                          # only an element never seen whole: a partial view is all that is known of it)
partial_initiation_scans: 5   # a partial view clear of every element's reach that recurs in this many
                          # consecutive scans starts an element (an object that stays half-hidden is mapped;
                          # 0 = a partial view never starts one)
partial_initiation_radius: 0.3  # m: how far in the world its centre may move from one of those scans to the next

# --- manoeuvres ---------------------------------------------------------------------------
manoeuvre_sigma_v: 1.0    # sd of an unmodelled change of velocity (m/s; 0 = off): a confirmed element
                          # left unmatched, updated within manoeuvre_max_gap, is gated again against the
                          # detections left over with this change added to its covariance, made at its
                          # last update or manoeuvre_horizon ago, whichever is longer; matched, it is
                          # updated with that covariance (a walker turning back keeps its id instead of
                          # losing its gate to a new element)
manoeuvre_horizon: 0.2    # s: the least time since the change (a turn within the last scan)
manoeuvre_max_gap: 1.0    # s: elements unseen longer are not re-gated (a walker that turns while hidden
                          # behind an obstacle comes out far from its prediction: sitl's multi_moving)
