"""``python -m ellipsemap.runtime.ros --ros-args -p key:=value ...``: the ROS 2 node."""

import sys

from ellipsemap.runtime.ros.node import node_main

sys.exit(node_main(sys.argv))
