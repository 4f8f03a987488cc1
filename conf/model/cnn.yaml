# The paper's 1D CNNs, one config for both (recipes in src/ellipsemap/learn/models.py): `name` picks the
# net, everything else is shared. DVC's train@<net> stage sets model.name; on a command line,
# `model.name=alexnet`. learn/fit.py ModelConfig checks this node (every key is needed: no default in
# the code); learn/module.py build_net instantiates the net from it, less the input keys at the end.
_target_: ellipsemap.learn.models.build_model
name: vgg            # vgg: the vgg-like net (1846505 trainable parameters at 1081 beams) | alexnet: the
                     # alexnet-like net (1814105)
n_beams: ${sensor.n_beams}
angle_min_deg: ${sensor.angle_min_deg}          # the beams' bearings (the segment frame's anchor)
angle_increment_deg: ${sensor.angle_increment_deg}
# paper: ReLU on rx, ry (the paper's head) | log_radii: rx, ry = exp(output), same parameters |
# log_shape: the last three outputs are the log of the ellipse's shape matrix, (mean log radius,
# anisotropy at the doubled angle 2 psi), same parameters: no jump of psi at +-90 deg, so no
# singularity there (needs train.loss=symmetric; learn/models.py). The default: it removes the psi error
# at psi = +-90 deg without costing eq. (1) (reports/ablation.md, the *_shape rows).
head: log_shape
# default: PyTorch's | kaiming: Kaiming-normal weights, zero biases | glorot: Keras' default.
# The paper-faithful setup is head=paper init=glorot. kaiming: with PyTorch's default init the 12-layer
# VGG net does not learn the shape on a CPU budget (reports/ablation.md, init_default).
init: kaiming
# world: the third output is psi (the paper's) | bearing: psi relative to the bearing of the
# predicted centre, psi = out + atan2(ty, tx) (no parameters; see learn/models.py).
psi_frame: world
# sensor: the outputs are the ellipse in the sensor frame (the paper's) | segment: offsets from the
# nearest return and mean bearing of the scan's returns (no parameters; see learn/models.py): the net
# regresses local quantities, which is what makes the shape learnable on a CPU budget (with
# normalization=relative) | centred: segment, with the input rolled so the segment sits on the
# middle beam (weights shared by every bearing) | scaled: segment, with every length (the input's
# depth, the outputs' offsets and radii) in units of a tenth of the nearest range, with
# normalization=scaled. The default, scaled: a scan of an object k times larger and k times
# farther is the same input, so the net need not infer the range to turn beams into metres
# (reports/ablation.md compares the frames). The paper-faithful setup is head=paper init=glorot
# frame=sensor normalization=global.
frame: scaled
# none: the paper's layers | batch: batch normalisation after every conv while training, folded
# into the convs when the net is loaded for export or evaluation (learn/models.py fold_batchnorm):
# the shipped net is the paper's either way
norm: none

# --- the input: fitted on the training scans (learn/normalization.py), applied inside the graph ---
normalization: scaled    # global (one scalar min-max, ranges / ~10 m, the paper's) | per_beam; fitted on the
                         # train scans | relative: the depth behind the scan's nearest return (needs
                         # frame=segment or centred): bf16's 8 significant bits: 2 cm steps at 4 m absolute |
                         # scaled: that depth over a tenth of the nearest range (needs frame=scaled)
relative: {offset: 0.1, span: 1.0}   # relative input = (depth + offset) / span, a miss 0 (depth in m, or
                                     # in tenths of the nearest range when scaled)
miss: zero               # what a miss (NaN) is before the min-max: zero (the paper's) | far (range_max)
