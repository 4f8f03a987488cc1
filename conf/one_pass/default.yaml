# The one-pass detector beside the per-segment pipeline (DVC stage `one_pass`, reports/one_pass.md):
# every detector through SituationAwareness.detect on the same scenes and scans.
detectors: [scan, scan.int8, vgg, vgg.int8, sensor_aware]   # exported models (exports/<name>.onnx) or classical fits
reference: vgg           # the per-segment detector the targets compare with
one_pass: scan           # the one-pass detector of the targets
n_scenes: 3000           # multi-object test scenes scored (the first n of the scenes' test split)
n_single: 3000           # single-object test scans of the synthetic dataset (the first n)
timing:                  # ellipsemap bench's scenes: objects in view of a hovering LIDAR
  objects: [1, 5, 10, 20]
  scans: 200             # timed scans per scene and model
  warmup: 20
  threads: 2             # ONNX Runtime intra-op threads
  models: [scan, scan.int8, vgg, vgg.int8]
