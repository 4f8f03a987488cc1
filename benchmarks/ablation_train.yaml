# The training ablation (benchmarks/ablation_train.py): which choices make the shape learnable. Every
# row trains one net for the same wall-clock budget on the same data, from the laptop profile, with
# `base` and then its own overrides on top of conf/ (Hydra syntax). `base` is the sensor-frame recipe
# (absolute input, no segment frame) that the frame rows change; `recipe` is that recipe alone; the
# paper row is the paper's recipe.
net: vgg
minutes: 7            # training budget per row (the schedule spans it)
parallel: 2           # rows trained at once, each on `threads` cores
threads: 1
n_breakdown: 5000     # test scans of the per-parameter breakdown (median errors)
base: [model.frame=sensor, model.normalization=global, train.loss=symmetric, model.head=log_radii]   # the loss and the head
                      # pinned, so the rows stay comparable whatever conf/'s defaults are (the log_shape rows
                      # override the head)
rows:
  paper: [model.init=default, model.head=paper, train.loss=eq1, train.aux.radii=0,
          train.aux.orientation=0, train.schedule.name=constant, train.lr=1e-4]
  recipe: []
  init_default: [model.init=default]
  head_paper: [model.head=paper]
  loss_eq1: [train.loss=eq1]
  no_aux: [train.aux.radii=0, train.aux.orientation=0]
  lr_3e-4: [train.lr=3e-4]
  miss_far: [model.miss=far]
  psi_bearing: [model.psi_frame=bearing]
  segment: [model.frame=segment]
  segment_relative: [model.frame=segment, model.normalization=relative]
  fp32: [train.precision=32-true]
  segment_relative_eq1: [model.frame=segment, model.normalization=relative, train.loss=eq1]
  segment_relative_lr3e-4: [model.frame=segment, model.normalization=relative, train.lr=3e-4]
  # on top of segment_relative (the segment frame with the relative input): its lr, warm-up, batch, aux weight
  sr_orientation3: [model.frame=segment, model.normalization=relative, train.aux.orientation=3.0]
  sr_warmup0.05: [model.frame=segment, model.normalization=relative, train.schedule.warmup=0.05]
  sr_batch256: [model.frame=segment, model.normalization=relative, train.batch_size=256, train.lr=1.4e-3]
  sr_lr2e-3: [model.frame=segment, model.normalization=relative, train.lr=2e-3]
  centred: [model.frame=centred, model.normalization=relative]
  centred_eq1: [model.frame=centred, model.normalization=relative, train.loss=eq1]
  # the scaled frame: lengths in units of a tenth of the nearest range, in (the relative depth) and out
  scaled: [model.frame=scaled, model.normalization=scaled]
  scaled_eq1: [model.frame=scaled, model.normalization=scaled, train.loss=eq1]
  alexnet_sr_eq1: {net: alexnet, overrides: [model.frame=segment, model.normalization=relative, train.loss=eq1]}
  alexnet_scaled_eq1: {net: alexnet, overrides: [model.frame=scaled, model.normalization=scaled, train.loss=eq1]}
  # the log-shape head (no psi jump at +-90 deg, learn/models.py) with the symmetric loss it needs
  scaled_shape: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric]
  alexnet_scaled_shape: {net: alexnet, overrides: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric]}
  # fp32 (a CPU without native bf16), on top of the default recipe (scaled frame, log-shape head,
  # symmetric loss): what buys accuracy per minute where bf16 is not native
  fp32_recipe: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true]
  fp32_batch64: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64]
  fp32_batch64_lr2e-3: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, train.lr=2e-3]
  fp32_warmup0.1: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.schedule.warmup=0.1]
  alexnet_fp32_recipe: {net: alexnet, overrides: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true]}
  alexnet_fp32_batch64: {net: alexnet, overrides: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64]}
  fp32_batch32: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=32]
  fp32_batch64_bn: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, model.norm=batch]
  fp32_batch64_bn_lr3e-3: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, model.norm=batch, train.lr=3e-3]
  alexnet_fp32_batch64_bn: {net: alexnet, overrides: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, model.norm=batch]}
  fp32_batch64_warmup0.1: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, train.schedule.warmup=0.1]
  fp32_batch64_bn_warmup0.1: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, model.norm=batch, train.schedule.warmup=0.1]
  alexnet_fp32_batch64_warmup0.1: {net: alexnet, overrides: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, train.schedule.warmup=0.1]}
  fp32_batch64_lr5e-4: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, train.lr=5e-4]
  fp32_batch64_lr7e-4: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, train.lr=7e-4]
  # the AlexNet-like net's laptop fp32 recipe (batch 64, warm-up 0.1, lr 1e-3) over seeds, with and without
  # clipping the gradient's norm: is the recipe robust, and does clipping make it so
  alexnet_fp32_laptop: {net: alexnet, overrides: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, train.schedule.warmup=0.1]}
  alexnet_fp32_laptop_seed1: {net: alexnet, overrides: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, train.schedule.warmup=0.1, seed=1]}
  alexnet_fp32_laptop_seed2: {net: alexnet, overrides: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, train.schedule.warmup=0.1, seed=2]}
  alexnet_fp32_laptop_clip1: {net: alexnet, overrides: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, train.schedule.warmup=0.1, train.gradient_clip_val=1.0]}
  alexnet_fp32_laptop_clip1_seed1: {net: alexnet, overrides: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, train.schedule.warmup=0.1, train.gradient_clip_val=1.0, seed=1]}
  alexnet_fp32_laptop_clip1_seed2: {net: alexnet, overrides: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, train.schedule.warmup=0.1, train.gradient_clip_val=1.0, seed=2]}
  # the VGG-like net's laptop fp32 recipe (batch 64, lr 5e-4, warm-up 0.3) over two seeds, with and without
  # clipping the gradient's norm, as for the AlexNet-like net
  vgg_fp32_laptop: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64]
  vgg_fp32_laptop_seed1: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, seed=1]
  vgg_fp32_laptop_clip1: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, train.gradient_clip_val=1.0]
  vgg_fp32_laptop_clip1_seed1: [model.frame=scaled, model.normalization=scaled, model.head=log_shape, train.loss=symmetric, train.precision=32-true, train.batch_size=64, train.gradient_clip_val=1.0, seed=1]
