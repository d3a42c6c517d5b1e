"""Calibration targets and their detection in images.

* :class:`Target`, :func:`parse_target` — ``chessboard:9x6:30mm``, ``circles:10x8:2.5cm``,
  ``acircles:4x11:20mm``: board coordinates, point order, collinear rows and columns;
* :func:`detect` — one image -> :class:`Detection`;
* :func:`detect_images` — image files -> :class:`~planecal.observations.Observations`
  (:func:`scan_images` keeps every per-image result);
* :func:`read_observations` — an observations file checked against its own target
  (:func:`check_target_agreement`: its ``units`` and object points are the target's).
"""

from .detect import Detection, ImageScan, detect, detect_images, scan_images
from .observed import check_target_agreement, read_observations
from .target import KINDS, UNITS, Target, parse_target

__all__ = [
    "KINDS",
    "UNITS",
    "Detection",
    "ImageScan",
    "Target",
    "check_target_agreement",
    "detect",
    "detect_images",
    "parse_target",
    "read_observations",
    "scan_images",
]
