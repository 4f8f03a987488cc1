# ONNX export (DVC stage `export`).
nets: [alexnet, vgg]
opset: 17
parity_tol: 1.0e-4   # max abs difference (m; psi as the turn (rx - ry) |sin dpsi| it gives the shape), ONNX Runtime vs a float64 torch run, on n_check test
                     # scans: far above float32's own rounding (the model card records the parity), far below an export bug
n_check: 4000        # test scans for the parity check, the accuracy check, the detection noise and the latency
noise_ranges: [0, 2, 4, 6, 8, 10.5]   # m: bins of the card's detection noise per range (detection_sigma_polar)
int8: qat            # also write exports/<net>.int8.onnx and measure its cost: qat (fine-tuned with fake
                     # quantisation, learn/qat.py) | static (post-training, calibrated: the deep convs lose the
                     # shape; the int8 card's `check` says how much) | none
int8_max_ratio: 1.5  # warn when an int8 model's eq. (1) on the check scans is above this times its fp32 model's
qat:                 # quantisation-aware fine-tuning of each net (export.int8=qat), fp32 on the CPU
  steps: 120         # per net: a budget in steps, the same int8 model on any machine (a count, or one per net;
                     # 0: the calibrated net as it is)
  lr: 2.0e-5         # Adam, constant: a nudge of the trained weights
  batch_size: 128
  calibration_batches: 50   # training batches whose per-batch min / max fix the activation ranges
                            # before the first step (then only the weights move)
  range_quantile: [0.25, 0.5, 0.75]   # which per-batch maximum fixes a range (its complement: the minimum);
                            # several: the one whose fake-quantised validation loss is lowest (a net's loss at
                            # a given quantile is known only once measured); a value, a list, or either per net
  float_first_conv: true    # the first conv (it sees the raw, heavy-tailed depth) stays float
  weight_bits: 7     # 7 | 8: the weights scaled to [-64, 64] (exported as int8): ONNX Runtime's u8s8 kernels on
                     # AVX2 sum uint8 x int8 pairs in int16, which saturates with full 8-bit weights (learn/qat.py)
  loss: ${train.loss}   # eq1 | symmetric: as in training (a log_shape head needs symmetric)
  n_train: 400000    # the first n training scans it draws batches from
  seed: 0
  threads: null      # torch threads (null: torch's default)
  n_val: 2000        # validation scans on which the fake-quantised loss is measured every eval_every steps:
  eval_every: 20     # the int8 model is the best of those states, the calibrated net before the first step included
n_calibration: 512   # validation scans that calibrate the int8 activations
static_weight_bits: 7   # 7 | 8: static int8's weights scaled to [-64, 64], as qat.weight_bits and for its reason
one_pass: scan       # also export the one-pass detector (models/scan, `train_scan`) as exports/<this>.onnx, with
                     # an int8 model unless int8=none (static: calibrated on validation scenes); null: not
one_pass_check: 2000 # test scenes for its accuracy check and detection noise, validation scenes for int8 calibration
one_pass_parity: 64  # validation scenes for its parity check (votes against 10 x parity_tol, objectness parity_tol)
one_pass_sigma_hidden: 0.01  # its detection noise R: on the found objects hidden less than this share
                     # (whole views, as the per-segment nets' single-object scans; the map widens R
                     # for a cut-off view)
