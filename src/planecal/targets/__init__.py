"""Calibration targets and their detection in images.

* :class:`Target`, :func:`parse_target` — ``chessboard:9x6:30mm``, ``circles:10x8:2.5cm``,
  ``acircles:4x11:20mm``: board coordinates, point order, collinear rows and columns;
* :func:`detect` — one image -> :class:`Detection`;
* :func:`detect_images` — image files -> :class:`~planecal.observations.Observations`
  (:func:`scan_images` keeps every per-image result).
"""

from .detect import Detection, ImageScan, detect, detect_images, scan_images
from .target import KINDS, UNITS, Target, parse_target

__all__ = [
    "KINDS",
    "UNITS",
    "Detection",
    "ImageScan",
    "Target",
    "detect",
    "detect_images",
    "parse_target",
    "scan_images",
]
