"""Replay of recorded LIDAR data through the runtime: ROS 1 / ROS 2 bags and CARMEN logs in,
the map over time out (JSON lines, a ROS 2 bag of MarkerArrays), a summary at the end.

    from ellipsemap.runtime import SituationAwareness
    from ellipsemap.runtime.replay import replay
    sa = SituationAwareness.with_classical("direct")          # or .from_model("exports/vgg.onnx")
    summary = replay("recording.bag", sa, out_jsonl="map.jsonl", out_bag="map_bag", max_scans=300)

Names are loaded on first use, so that importing this package needs neither ``rosbags``
nor ``rich``.
"""

import importlib

from ellipsemap.runtime.frames import ScanFrame
from ellipsemap.runtime.replay.types import ReadCounts, Recording, ReplayError

_LAZY = {
    "replay": "loop",
    "Summary": "loop",
    "open_recording": "loop",
    "print_summary": "loop",
    "detect_format": "loop",
    "CarmenLog": "carmen",
    "carmen_geometry": "carmen",
    "RosBag": "bag",
    "JsonlWriter": "writers",
    "MarkerBagWriter": "writers",
    "replay_main": "cli",
    "PoseTrack": "poses",
    "TfTree": "poses",
}

__all__ = ["ReadCounts", "Recording", "ReplayError", "ScanFrame", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        module = importlib.import_module(f"ellipsemap.runtime.replay.{_LAZY[name]}")
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
