"""Semantic mapping: an error-state EKF per ellipse, association, life cycle, the map (numpy, scipy).

from ellipsemap.mapping import SemanticMap, MappingConfig
m = SemanticMap(MappingConfig.from_yaml("conf/runtime/mapping.yaml"))
m.step(stamp, detections, robot_pose=(x, y, yaw))     # detections (K, 5) in the sensor frame
m.predicted(stamp)                                     # list of Element, predicted to stamp
"""

from ellipsemap.mapping.association import Association, GlobalNearestNeighbour, associate
from ellipsemap.mapping.config import MappingConfig
from ellipsemap.mapping.element import Element
from ellipsemap.mapping.frames import Calibration
from ellipsemap.mapping.lifecycle import Confirmer, Deleter, OcclusionTest
from ellipsemap.mapping.semantic_map import SemanticMap, StepResult

__all__ = [
    "Association",
    "Calibration",
    "Confirmer",
    "Deleter",
    "Element",
    "GlobalNearestNeighbour",
    "MappingConfig",
    "OcclusionTest",
    "SemanticMap",
    "StepResult",
    "associate",
]
