"""planecal: geometric camera calibration from planar targets.

Public API (everything documented in docs/):

* data: :class:`Observations`, :class:`RigObservations`, :class:`View`;
* single camera: :func:`calibrate` -> :class:`CalibrationResult`;
* camera models: :class:`Camera`, :func:`get_model`, :func:`available_models`;
* geometry: :class:`Pose` and the rotation helpers in :mod:`planecal.geometry`;
* files: :func:`load` reads any planecal file or another tool's camera file (OpenCV, Kalibr,
  mrcal, COLMAP, ROS), :func:`load_camera` a camera from any of them (``PATH:NAME`` for one
  camera of a rig);
* images: :func:`undistort_map` and :func:`rectify` (maps for every camera model);
* diagnostics: :func:`projection_uncertainty` (docs/report.md);
* errors: :class:`PlanecalError` and its subclasses.

Conventions (pixel centres, frames, rotations, distortion): see :mod:`planecal.geometry`
and docs/conventions.md.
"""

from ._errors import (
    ConvergenceError,
    CriticalMotionError,
    DegenerateGeometryError,
    DetectionError,
    FileFormatError,
    InputError,
    OutputExistsError,
    PlanecalError,
)
from ._perf import tune_allocator as _tune_allocator
from ._version import __version__
from .geometry import Pose
from .io import load, load_camera, rectify
from .models import Camera, available_models, get_model
from .models.maps import undistort_map
from .observations import Observations, RigObservations, View, load_observations
from .report.uncertainty import projection_uncertainty
from .solvers.measure import Measurement, measure
from .solvers.results import CalibrationResult
from .solvers.rig import RigResult, calibrate_rig
from .solvers.single import calibrate
from .solvers.twoplane import TwoPlaneCamera, TwoPlaneResult, calibrate_twoplane
from .targets import Target, detect_images, parse_target

_tune_allocator()

__all__ = [
    "CalibrationResult",
    "Camera",
    "ConvergenceError",
    "CriticalMotionError",
    "DegenerateGeometryError",
    "DetectionError",
    "FileFormatError",
    "InputError",
    "Observations",
    "OutputExistsError",
    "PlanecalError",
    "Pose",
    "RigObservations",
    "View",
    "available_models",
    "calibrate",
    "get_model",
    "load_observations",
    "Measurement",
    "Target",
    "detect_images",
    "parse_target",
    "TwoPlaneCamera",
    "TwoPlaneResult",
    "__version__",
    "calibrate_twoplane",
    "RigResult",
    "calibrate_rig",
    "load",
    "load_camera",
    "measure",
    "rectify",
    "undistort_map",
    "projection_uncertainty",
]
