"""ellipsemap: semantic situation awareness of ellipse shapes from a 2D LIDAR."""

__version__ = "0.1.0"
