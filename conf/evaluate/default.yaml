# Every detector on the same scans (DVC stage `evaluate`; the paper's Table V).
classical: [least_squares, ransac, direct, sensor_aware]   # configured in conf/detector/
nets: [alexnet, vgg]          # exported CNNs, run through the runtime detector (exports/<net>.onnx)
splits: [train, val, test]
n_classical: 2000             # first scans of each split for the classical fits (slow)
n_cnn: 20000                  # first scans of each split for the CNNs
timing_repeats: 200           # calls timed for ms per scan (batch 1) and per 10 segments
n_mean_radii: 100000         # training labels whose mean radii stand in for a fit that gives none
threads: 2                    # ONNX Runtime intra-op threads (0 = its default)
