# The deployable runtime bundle (DVC stage `package`, `python -m ellipsemap.stages.package`): a wheel
# of ellipsemap, the exported models with their cards, the runtime config, the deploy files
# and MANIFEST.json (sha256 of every file). What it holds runs on numpy, scipy and
# onnxruntime: no torch, Lightning or Hydra on the robot.
nets: [vgg.int8, vgg]  # exported models to ship: ${paths.exports}/<net>.onnx + <net>.json
default_net: null      # the model the service starts with; null: the first of `nets`: the int8 VGG, fine-tuned
                       # with quantisation in the loop (export.int8=qat): faster end to end for a little
                       # accuracy (its card's `check` beside the fp32 card's); the fp32 VGG ships beside it
runtime_config: null   # the runtime YAML copied into config/runtime/; null: <conf>/runtime
deploy: null           # install.sh, systemd unit, launch file, runbook; null: deploy/ of the checkout
out: dist              # written atomically: built beside it, then renamed
