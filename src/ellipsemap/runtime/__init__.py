"""The torch-free runtime: ONNX detector, SituationAwareness, replay readers, ROS 2 node."""

from ellipsemap.runtime.detector import Detector, GeometryMismatch
from ellipsemap.runtime.situation_awareness import MapElement, SituationAwareness

__all__ = ["Detector", "GeometryMismatch", "MapElement", "SituationAwareness"]
