# Leg recall on labelled real scans (DVC stage `legs`, data/real/labelled/): every detector through
# the runtime's own path (resampling onto the model's beams, front end, detector), then the map.
recordings:
  - data/real/labelled/legs_positive_1_extracted.bag
  - data/real/labelled/legs_positive_3_extracted.bag
scan_topic: /training_scan
label_topic: /leg_cluster_positions
nets: [alexnet, vgg, scan]      # exported CNNs, the one-pass one too (exports/<net>.onnx) ...
int8: true                      # ... and their int8 graphs (exports/<net>.int8.onnx)
classical: [least_squares, ransac, direct, sensor_aware]   # configured in conf/detector/
max_scans: null                 # the first scans of each recording that every detector sees (null: all)
scan_limit:                     # fewer for the slow fits (the first scans of each recording)
  least_squares: 20
  ransac: 20
models: null                    # more ONNX models to score, name: path (another sensor's net)
runtime: null                   # runtime overrides for every detector on these recordings, as from_model takes
resampled_runtime:              # and for those of other beams than the recordings' (resampled onto the model's)
  min_hits: 4                   # a far leg's few returns of this coarser LIDAR fill 4 model beams: one below
                                # the nets' training minimum, kept (docs/design.md)
threads: 2                      # ONNX Runtime intra-op threads
# a label is found by a detection whose centre lies within max_offset of it (the label is on the
# leg's surface, its centre about one radius behind) and whose major radius is leg-sized
max_offset: 0.12                # m
radius_min: 0.02                # m: a person's leg is 5-8 cm in radius; twice the largest is ...
radius_max: 0.15                # ... no longer a leg (two legs seen as one, a body)
label_surface: 0.03             # m: a label farther than this from every return is off the leg's surface (counted)
# a label is the leg last labelled within track_gate of it, at most track_max_gap before
track_gate: 0.3                 # m: a walking leg moves up to ~0.3 m in one scan at 7.5 Hz
track_max_gap: 1.0              # s: a leg unlabelled for longer has ended (a pause in the recording too)
min_leg_scans: 5                # legs labelled in fewer scans are left out of the id count
example_scan: 40                # the figure draws this scan of the first recording (or the next with labels) ...
figure_detectors: [vgg, sensor_aware]   # ... with these detectors' ellipses ...
figure_near: 0.5                # ... within this of a label (m), in a window this much
figure_margin: 0.6              # around the labels (m)
