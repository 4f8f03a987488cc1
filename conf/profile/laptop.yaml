# @package _global_
# The default: a 2-core CPU laptop. The full 4M-scan dataset is cheap to generate.
profile_name: laptop
train:                 # time-budgeted on 2 CPU cores; loading and the final evaluation come on top
  max_epochs: -1
  max_time:            # minutes of training per net: what keeps the default pipeline laptop-sized
    alexnet: 7         # clipped, the AlexNet-like net is within its target in fewer scans (docs/training.md)
    vgg: 21
  epoch_scans: 50000   # per-epoch curves; epochs walk on through all 2.8M training scans
  n_val: 5000          # every epoch, inside the budget: small, it is time taken from training
  n_test: 10000        # the evaluate stage scores the exported nets on 20,000 test scans
  n_eval_train: 5000
  precision: auto
  batch_size:          # more, smaller steps per minute where bf16 is not native (reports/ablation.md, fp32 rows)
    alexnet: 64
    vgg: 64
  lr:                  # peak lr halved with the batch (the linear scaling rule): at 1e-3 and batch 64 the VGG-like
    alexnet: 0.001     # net's loss climbed for most of the peak of a long run (docs/training.md)
    vgg: 0.0005
  gradient_clip_val:   # clipped: neither net's fp32 recipe at batch 64 is robust without it
    alexnet: 1.0       # (docs/training.md, reports/ablation.md)
    vgg: 1.0
  schedule:
    warmup:            # the AlexNet-like net takes off sooner with a shorter warm-up (reports/ablation.md)
      alexnet: 0.1
      vgg: 0.3
  tuned_samples:       # scans the budgets buy on a CPU with native bf16, scaled to 7 and 21 min
    alexnet: 184000
    vgg: 952000
  reference_loss:      # test eq. (1) at batch 64 in fp32 at two budgets: the budget warning's expected loss
    alexnet: {samples: [29440, 149632], loss: [0.0984, 0.0683]}
    vgg: {samples: [74560, 343168], loss: [0.0880, 0.0587]}
scan_net:              # the one-pass detector, time-budgeted like the per-segment nets
  max_time: 21         # minutes of training, as the VGG-like net's
export:
  qat:
    steps:             # fine-tune only where steps have beaten the calibrated net (docs/training.md)
      alexnet: 0
      vgg: 60
evaluate:              # the train and val rows (Table IV's "close to these") on fewer scans than the test's
  n_classical: {train: 1000, val: 1000, test: 2000}
  n_cnn: {train: 5000, val: 5000, test: 20000}
  timing_repeats: 100
legs:
  scan_limit: {least_squares: 10, ransac: 10}   # the algebraic fits find no leg; a few scans show it
sitl:
  detectors: [vgg, vgg.int8, scan, sensor_aware]   # the AlexNet-like net's minutes go elsewhere (evaluate, legs score it)
one_pass:
  n_scenes: 2000       # multi-object test scenes (thousands of touching objects)
