# The one-pass detector beside the per-segment pipeline (DVC stage `one_pass`, reports/one_pass.md):
# every detector through SituationAwareness.detect on the same scenes and scans.
detectors: [scan, scan.int8, vgg, vgg.int8, sensor_aware]   # exported models (exports/<name>.onnx) or classical fits
reference: vgg           # the per-segment detector the targets compare with
one_pass: scan           # the one-pass detector of the targets
n_scenes: 3000           # multi-object test scenes scored (the first n of the scenes' test split)
apart_scenes: null       # the apart target's scenes, scored by the one-pass and reference detectors alone
                         # (the first n, at least the tables' n_scenes; null: the whole test split):
                         # misses where nothing is near are rare, and n_scenes hold too few of them
                         # to tell two detectors apart
n_single: 3000           # single-object test scans of the synthetic dataset (the first n)
min_visible: 5           # returns that make an object one a detector is asked to find (the front end's min_hits)
gate_min: 0.1            # m: a detection finds an object within its major radius, at least this
targets:                 # what the report checks the one-pass detector against
  single_ratio: 1.1      # single-object eq. (1) at most this times the reference's
  touching_gap: 0.05     # m: objects with a neighbour closer than this ...
  touching_recall: 0.95  # ... found at least this often
  apart_gap: 0.3         # m: objects with nothing closer: missed no more often than by the reference
  growth: 1.3            # detector time at 10 objects at most this times at 1
  share: 0.25            # and at most this share of the reference's at 10 objects
  scans_per_s: 200       # end to end at 10 objects, int8
timing:                  # ellipsemap bench's scenes: objects in view of a hovering LIDAR
  objects: [1, 5, 10, 20]
  scans: 600             # timed scans per scene and model
  block: 25              # scans per model and scene in turn: each takes its turn, a block at a time
  warmup: 20
  threads: 2             # ONNX Runtime intra-op threads
  models: [scan, scan.int8, vgg, vgg.int8]
