# Finished training runs for benchmarks/scaling.py: the train stage's test eq. (1) on the first test scans
# (20,000; 10,000 for a pipeline run since the laptop profile's n_test is 10,000) against scans seen. A run is a metrics file
# (read at run time) or numbers recorded from one; `recipe` groups the runs a line is fitted through.
# All on the laptop profile's data and split.
target_loss: 0.01408     # the paper's VGG-like test loss (the paper's Table IV)
runs:
  # the laptop recipe: batch 64, VGG-like peak lr 5e-4, both nets' gradients clipped at norm 1
  - {net: vgg, recipe: "batch 64, clipped", label: "pipeline (this checkout)", metrics: metrics/train_vgg.json}
  - {net: vgg, recipe: "batch 64, clipped", label: "pipeline 22.5 min", precision: 32-true, samples: 343168, loss: 0.0587}
  - {net: vgg, recipe: "batch 64, clipped", label: "ablation 7 min, seed 0", precision: 32-true, samples: 73664, loss: 0.0934}
  - {net: vgg, recipe: "batch 64, clipped", label: "ablation 7 min, seed 1", precision: 32-true, samples: 75456, loss: 0.0814}
  - {net: alexnet, recipe: "batch 64, clipped", label: "pipeline (this checkout)", metrics: metrics/train_alexnet.json}
  - {net: alexnet, recipe: "batch 64, clipped", label: "pipeline 11 min", precision: 32-true, samples: 89536, loss: 0.0734}
  - {net: alexnet, recipe: "batch 64, clipped", label: "pipeline 17.5 min", precision: 32-true, samples: 149632, loss: 0.0683}
  - {net: alexnet, recipe: "batch 64, clipped", label: "ablation 7 min, seed 0", precision: 32-true, samples: 29440, loss: 0.0985}
  - {net: alexnet, recipe: "batch 64, clipped", label: "ablation 7 min, seed 1", precision: 32-true, samples: 31616, loss: 0.1040}
  - {net: alexnet, recipe: "batch 64, clipped", label: "ablation 7 min, seed 2", precision: 32-true, samples: 34368, loss: 0.0974}
  # batch 64; warm-up 0.1 (AlexNet-like) / 0.3 (VGG-like): the laptop recipe
  - {net: vgg, recipe: batch 64, label: "ablation 7 min, 1 thread", metrics: models/ablation/fp32_batch64/metrics/train_vgg.json}
  - {net: vgg, recipe: batch 64, label: "pipeline fp32, AVX2 CPU", precision: 32-true, samples: 392896, loss: 0.0813}
  - {net: vgg, recipe: "batch 64, lr 5e-4", label: "pipeline fp32, unclipped", precision: 32-true, samples: 276672, loss: 0.0836}
  - {net: vgg, recipe: "batch 64, lr 5e-4", label: "ablation 7 min, 1 thread, shared", metrics: models/ablation/fp32_batch64_lr5e-4/metrics/train_vgg.json}
  - {net: alexnet, recipe: batch 64, label: "ablation 7 min, 1 thread", metrics: models/ablation/alexnet_fp32_batch64_warmup0.1/metrics/train_alexnet.json}
  - {net: alexnet, recipe: batch 64, label: "pipeline fp32, AVX2 CPU", precision: 32-true, samples: 145984, loss: 0.0871}
  - {net: alexnet, recipe: batch 64, label: "pipeline fp32, unclipped", precision: 32-true, samples: 113344, loss: 0.0919}
  # batch 128, warm-up 0.3: the recipe before, recorded from its runs
  - {net: vgg, recipe: batch 128, label: "ablation 7 min, 1 thread", precision: 32-true, samples: 65792, loss: 0.1948}
  - {net: vgg, recipe: batch 128, label: "pipeline fp32, AVX2 CPU", precision: 32-true, samples: 304000, loss: 0.0863}
  - {net: vgg, recipe: batch 128, label: "pipeline fp32, AVX2 CPU, shared", precision: 32-true, samples: 248320, loss: 0.1199}
  - {net: vgg, recipe: batch 128, label: "pipeline bf16, AMX CPU", precision: bf16-mixed, samples: 1026000, loss: 0.0618}
  - {net: alexnet, recipe: batch 128, label: "ablation 7 min, 1 thread", precision: 32-true, samples: 31872, loss: 0.1594}
  - {net: alexnet, recipe: batch 128, label: "pipeline fp32, AVX2 CPU", precision: 32-true, samples: 141000, loss: 0.0930}
  - {net: alexnet, recipe: batch 128, label: "pipeline fp32, AVX2 CPU, shared", precision: 32-true, samples: 101248, loss: 0.0913}
  - {net: alexnet, recipe: batch 128, label: "pipeline bf16, AMX CPU", precision: bf16-mixed, samples: 460000, loss: 0.0879}
