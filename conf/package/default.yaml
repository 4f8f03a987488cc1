# The deployable runtime bundle (DVC stage `package`, `python -m ellipsemap.package`): a wheel
# of ellipsemap, the exported models with their cards, the runtime config, the deploy files
# and MANIFEST.json (sha256 of every file). What it holds runs on numpy, scipy and
# onnxruntime: no torch, Lightning or Hydra on the robot.
nets: [vgg, vgg.int8]  # exported models to ship: ${paths.exports}/<net>.onnx + <net>.json
default_net: null      # the model the service starts with; null: the first of `nets`: the fp32 VGG.
                       # The int8 one is 1.7x faster end to end (bench) but its 8-bit activations lose the millimetres the
                       # relative input carries: eq. (1) 0.10 -> 0.31 m (its card, `check`)
runtime_config: null   # the runtime YAML copied into config/runtime/; null: <conf>/runtime
deploy: null           # install.sh, systemd unit, launch file, runbook; null: deploy/ of the checkout
out: dist              # written atomically: built beside it, then renamed
