"""The torch-free runtime: ONNX detector, SituationAwareness, replay readers, ROS 2 node."""

from ellipsemap.runtime.detector import Detector, GeometryMismatch

__all__ = ["Detector", "GeometryMismatch"]
