# The ONNX detector at run time.
threads: 2              # intra-op threads (0 = ONNX Runtime's default; at most 256)
providers: [CPUExecutionProvider]   # in order of preference, e.g. [CUDAExecutionProvider, CPUExecutionProvider]
optimization: all       # graph optimisation: disable | basic | extended | all
min_radius: 0.001       # m: a detected radius is never below this (the ReLU head can give 0)
max_batch: 256         # segments per ONNX Runtime call; a larger batch is split (bounded memory)
log_severity: 3         # ONNX Runtime's own log level: 0 verbose, 1 info, 2 warnings, 3 errors. Loading a QDQ
                        # (int8) graph warns about shapes the exporter wrote: nothing for an operator to act on
noise: card            # the detection noise R of the map: card (the sd of each output measured on test
                       # scans at export, `detection_sigma` in the model card) | card_polar (the card's
                       # table per range, along / across the line of sight: `detection_sigma_polar`; sitl
                       # tracks slightly worse with it than with card) | mapping (mapping.yaml's)
