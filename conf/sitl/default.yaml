# Simulation in the loop (DVC stage `sitl`): every scenario through SituationAwareness.
detectors: [vgg, vgg.int8, alexnet, scan, sensor_aware]   # exported CNNs (exports/<net>.onnx) or classical fits (conf/detector)
families: [table6, table7, table8, table9]  # the paper's sweeps (conf/sim/scenario/paper.yaml)
scenes: [multi, multi_moving, half_hidden, crowded]   # multi-object scenes, scored with CLEAR-MOT and GOSPA
duration: null       # s per scenario; null: the scenario's own (60 s, three laps of the paper's circle)
seed: 0
workers: 2           # processes running scenarios at once; the results do not depend on it, ms/scan does
threads: 1           # ONNX Runtime threads per worker (null: conf/runtime/detector.yaml's)
gate: 1.0            # m: an object's estimate is the nearest confirmed element within this
mot_distance: 0.5    # m: CLEAR-MOT match threshold on the centre distance
gospa_c: 1.0         # m: GOSPA cut-off
gospa_p: 2.0         # GOSPA order (alpha = 2)
visible_hits: 5      # returns that make an object seen
memory: 5.0          # s: an object seen this recently and still in view belongs to the truth (visible or hidden)
figures: true        # per scenario, estimate vs truth over time (first detector)
animation:           # GIF of a multi-object scene: scan, detections, map
  scene: multi
  seconds: 20.0
  every: 2           # every n-th scan
  fps: 10
