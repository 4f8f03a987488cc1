"""The scan front end (docs/paper.md Fig. 3, components 1-3): range limiter, horizontal
projection, segmentation into one object per cluster."""

from ellipsemap.perception.front_end import FrontEnd, FrontEndConfig
from ellipsemap.perception.projection import HorizontalProjection
from ellipsemap.perception.range_limiter import ArenaFilter, RangeLimiter
from ellipsemap.perception.segmentation import AdaptiveBreakpointSegmenter, Segment

__all__ = [
    "FrontEnd",
    "FrontEndConfig",
    "HorizontalProjection",
    "RangeLimiter",
    "ArenaFilter",
    "AdaptiveBreakpointSegmenter",
    "Segment",
]
