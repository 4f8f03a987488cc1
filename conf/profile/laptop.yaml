# @package _global_
# The default: a 2-core CPU laptop. The full 4M-scan dataset is cheap to generate.
profile_name: laptop
train:                 # time-budgeted on 2 CPU cores; loading and the final evaluation come on top
  max_epochs: -1
  max_time:            # minutes of training per net: what keeps the default pipeline laptop-sized
    alexnet: 17.5
    vgg: 22.5
  epoch_scans: 50000   # per-epoch curves; epochs walk on through all 2.8M training scans
  n_val: 5000          # every epoch, inside the budget: small, it is time taken from training
  n_test: 20000
  n_eval_train: 10000
  precision: auto
  batch_size:          # more, smaller steps per minute where bf16 is not native (reports/ablation.md, fp32 rows)
    alexnet: 64
    vgg: 64
  schedule:
    warmup:            # the AlexNet-like net takes off sooner with a shorter warm-up (reports/ablation.md)
      alexnet: 0.1
      vgg: 0.3
  tuned_samples:       # scans the budgets buy on a CPU with native bf16
    alexnet: 460000
    vgg: 1020000
  reference_loss:      # test eq. (1) of this recipe at two budgets (the model cards hold the runs)
    alexnet: {samples: [141000, 460000], loss: [0.0930, 0.0879]}
    vgg: {samples: [304000, 1026000], loss: [0.0863, 0.0618]}
