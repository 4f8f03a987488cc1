# The one-pass detector (learn/scan_net.py): one net over the whole scan, every ellipse at once,
# trained on the multi-object scenes (`scenes` stage) by `python -m ellipsemap.stages.train_scan`.
# Hardware, precision, logging and resume come from `train` (conf/train/default.yaml); the rest is here.
net:
  channels: [16, 24, 32, 48, 64, 96]   # per U-Net level, from every beam down by 2 per level
  step_clip: 0.5                    # m: range steps to the neighbouring beams are clipped to this
  radius_init: 0.2                  # m: the radii an untrained net predicts
loss:
  objectness: 1.0        # weight of the per-return objectness cross-entropy
  objectness_objects: 1.0  # weight of the positives' cross-entropy averaged per object, then over objects
  aux_radii: 1.0         # weight of the mean |r - r*| of the radii (m), beside eq. (1)
grouping:                # votes to objects (src/ellipsemap/grouping.py), written into the model card; conf/runtime/grouping.yaml overrides it at run time
  threshold: 0.3         # objectness above which a return votes: low, so that a far or mostly hidden
                         # object's few returns still vote (min_votes, not the threshold, keeps
                         # stray ones out)
  radius: 1.3            # votes within this share of the seed vote's minor radius are one object
  min_reach: 0.04        # m: and at least this far
  min_votes: 3           # an object needs this many votes
  max_objects: 32        # objects per scan at most
  occlusion_beams: 1     # a nearer return within this many beams of an object's edge: it may be cut off
batch_size: 32           # scenes per step (per rank)
eval_batch_size: 256
lr: 2.0e-3               # Adam's peak lr
weight_decay: 0.0
schedule: {name: onecycle, warmup: 0.1, div_start: 25.0, div_final: 1.0e4}
# --- budget: whichever ends first; the profiles set it ---
max_time: null           # minutes
max_samples: null        # scenes seen in all ranks
max_epochs: -1
epoch_scenes: 10000      # scenes per epoch (a validation after each), walking on through the train split
n_train: null            # the first n train scenes (null = all)
n_val: 1000              # the first n val scenes, every epoch
n_test: null             # the first n test scenes, at the end (null = all)
