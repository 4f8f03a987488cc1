# Training of one net (python -m ellipsemap.stages.train model.name=vgg ...; DVC stage train@<net>).
# Profiles set the budget and the sizes; everything else is the recipe.
# Defaults are the recipe that learns the shape best on the laptop budget (reports/ablation.md): the symmetric
# eq. (1) loss plus auxiliary radii and orientation losses, Adam with a one-cycle lr over the budget, bf16
# where it is native; the scaled input and frame are the model's (conf/model/cnn.yaml).
# The paper-faithful recipe is loss=eq1 aux.radii=0 aux.orientation=0 schedule.name=constant
# lr=1e-4 (with model.head=paper model.init=glorot model.frame=sensor model.normalization=global).
# learn/fit.py reads every key here as it is (no default in the code): a missing one is an error.

# --- optimisation ---
batch_size: 128          # per rank; a number or per net {alexnet: n, vgg: n}
lr: 1.0e-3               # Adam; the peak lr of a schedule
weight_decay: 0.0
gradient_clip_val: null  # clip the gradient's global norm to this before each step (Lightning's); null = off;
                         # a number or per net {alexnet: x, vgg: y}
schedule:
  name: onecycle         # constant | onecycle | cosine, over the budget (time or steps, see learn/schedule.py)
  warmup: 0.3            # fraction of the budget spent warming up (a number or per net)
  div_start: 25.0        # lr starts at lr / div_start (onecycle, cosine)
  div_final: 1.0e4       # and ends at lr / div_final
loss: symmetric          # eq1 (the paper's) | symmetric (eq. 1 up to psi + pi, the detector's ambiguity).
                         # model.head=log_shape needs symmetric (its psi is the segment's, not the labels'
                         # canonical range); eq1 puts the psi jump back at +-90 deg
aux:                     # weights of auxiliary losses added to `loss` (0 = off), both in metres:
  radii: 1.0             #   mean |r - r*| of rx, ry
  orientation: 1.0       #   (rx* - ry*) |sin(psi - psi*)|, the doubled-angle (cos 2psi, sin 2psi) error
precision: auto          # auto (bf16-mixed where bf16 is native: AMX / AVX512_BF16 CPUs, bf16 GPUs; else
                         # fp32 on a CPU, 16-mixed on a GPU: learn/precision.py) | Lightning's 32-true |
                         # bf16-mixed | 16-mixed

# --- budget: whichever ends first; max_time in minutes, a number or per net {alexnet: m, vgg: m} ---
max_epochs: 200
max_steps: -1            # -1 = no limit
max_time: null           # null = no limit
max_samples: null        # scans seen in all ranks (null = no limit): the budget that means the same anywhere
tuned_samples: null      # scans the profile's time budget was tuned to buy, a number or per net (null = no check)
budget_warning: 0.5      # warn at once when a time budget is on course for less than this share of tuned_samples
reference_loss: null     # {samples: [...], loss: [...]} test eq. (1) of finished runs at those scans seen, a node
                         # or per net: the warning's expected cost (log-linear between the points)

# --- data (what the net sees of a scan is the model's: model.normalization, model.miss, model.relative) ---
n_train: null            # the first n scans of the train split are the training set (null = all)
epoch_scans: null        # scans per epoch, walking on through the training set (null = all of it)
n_val: null              # the first n val scans, evaluated every epoch and at the end (null = all)
n_test: null             # the first n test scans, evaluated at the end (null = all)
n_eval_train: 100000     # the first n training scans evaluated at the end (train metrics on a subsample)
eval_batch_size: 1024
num_workers: 0           # DataLoader worker processes (0 = in the main process; a batch is one gather)

# --- hardware (Lightning's Trainer) ---
accelerator: auto        # cpu | gpu | auto
devices: auto            # a count, a list, or auto
strategy: auto           # auto | ddp | ...
num_nodes: 1             # machines (DDP across nodes: torchrun or SLURM starts the command on each)
threads: null            # torch intra-op threads (null = torch's default, one per core)
compile: false           # torch.compile the net for training steps (a bool or per net); eager where the
                         # compiler cannot run (learn/module.py); benchmarks/bench_fp32.py measures it

# --- checkpoints, logs ---
monitor: val/loss        # best.ckpt minimises this (eq. 1 on val)
checkpoint_every_steps: null   # also write last.ckpt every n steps (null = after every epoch)
resume: true             # continue from models/<net>/last.ckpt when it is from the same config
log_every_steps: 50
progress_bar: 10          # Lightning's TQDM bar, refreshed every n steps (0 / false = none)
