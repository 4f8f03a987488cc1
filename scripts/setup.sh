#!/usr/bin/env bash
# Set up .venv with everything ellipsemap needs on a CPU machine: the runtime, the learning
# half with the CPU build of torch (pinned in constraints/cpu.txt), DVC, rclpy as pip wheels (the
# ROS 2 node and its tests), and the test tools.
# On a GPU box, install with your CUDA torch instead: pip install -e ".[train,replay,ros2,dev]".
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install --quiet -c constraints/cpu.txt -e ".[train,replay,ros2,dev]"
.venv/bin/python -c "import torch, ellipsemap; print('ellipsemap', ellipsemap.__version__, '| torch', torch.__version__)"
