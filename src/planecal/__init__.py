"""planecal: geometric camera calibration from planar targets.

Public API (``__all__``; every name documented in docs/, most in docs/user_guide.md, "Python",
and the pages of the methods; ``tests/test_init.py`` checks that each is named there):

* data: :class:`Observations`, :class:`RigObservations`, :class:`View`,
  :func:`load_observations`;
* targets: :class:`Target`, :func:`parse_target`, :func:`detect_images`;
* single camera: :func:`calibrate` -> :class:`CalibrationResult`;
* rigs: :func:`calibrate_rig` -> :class:`RigResult`;
* the two-plane model (Wei & Ma 1994): :func:`calibrate_twoplane` -> :class:`TwoPlaneResult`,
  :class:`TwoPlaneCamera`;
* 3-D measurement: :func:`measure` -> :class:`Measurement` (intersects lines of sight);
* camera models: :class:`Camera`, :func:`get_model`, :func:`available_models`;
* geometry: :class:`Pose` and the rotation helpers in :mod:`planecal.geometry`;
* files: :func:`load` reads any planecal file or another tool's camera file (OpenCV, Kalibr,
  mrcal, COLMAP, ROS), :func:`load_camera` a camera from any of them (``PATH:NAME`` for one
  camera of a rig);
* images: :func:`undistort_map` and :func:`rectify` (maps for every camera model);
* diagnostics: :func:`projection_uncertainty` (docs/report.md);
* errors: :class:`PlanecalError` and its subclasses :class:`InputError`,
  :class:`FileFormatError`, :class:`OutputExistsError`, :class:`DetectionError`,
  :class:`ConvergenceError`, :class:`DegenerateGeometryError`, :class:`CriticalMotionError`
  (what each means and the command line's exit code, 2 or 3: docs/user_guide.md, "Errors");
* performance: :func:`tune_allocator` raises glibc's malloc thresholds for the calling process
  (importing planecal changes nothing in the host process; the ``planecal`` command calls it);
* :data:`__version__`.

Conventions (pixel centres, frames, rotations, distortion): see :mod:`planecal.geometry`
and docs/conventions.md. Every public function and method carries type hints and a docstring that
names the shapes of its arrays (``tests/test_api_docs.py`` keeps them so), e.g. ``help(planecal.calibrate)``.

The names are imported on first use (PEP 562 module ``__getattr__``): ``import planecal`` itself
loads only the errors and the version, so that the command line starts in a fraction of a second
(``planecal --help`` needs neither numpy nor scipy); ``planecal.calibrate`` or
``from planecal import calibrate`` imports the solver then.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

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
from ._version import __version__

# public name -> module that defines it
_LAZY = {
    "Pose": ".geometry",
    "load": ".io",
    "load_camera": ".io",
    "rectify": ".io",
    "Camera": ".models",
    "available_models": ".models",
    "get_model": ".models",
    "undistort_map": ".models.maps",
    "Observations": ".observations",
    "RigObservations": ".observations",
    "View": ".observations",
    "load_observations": ".targets.observed",  # (checked against the file's target)
    "Measurement": ".solvers.measure",
    "measure": ".solvers.measure",
    "CalibrationResult": ".solvers.results",
    "RigResult": ".solvers.rig",
    "calibrate_rig": ".solvers.rig",
    "calibrate": ".solvers.single",
    "TwoPlaneCamera": ".solvers.twoplane",
    "TwoPlaneResult": ".solvers.twoplane",
    "calibrate_twoplane": ".solvers.twoplane",
    "projection_uncertainty": ".report.uncertainty",
    "tune_allocator": "._perf",
    "Target": ".targets",
    "detect_images": ".targets",
    "parse_target": ".targets",
}

if TYPE_CHECKING:  # for type checkers and IDEs: the same names, eagerly
    from ._perf import tune_allocator
    from .geometry import Pose
    from .io import load, load_camera, rectify
    from .models import Camera, available_models, get_model
    from .models.maps import undistort_map
    from .observations import Observations, RigObservations, View
    from .report.uncertainty import projection_uncertainty
    from .solvers.measure import Measurement, measure
    from .solvers.results import CalibrationResult
    from .solvers.rig import RigResult, calibrate_rig
    from .solvers.single import calibrate
    from .solvers.twoplane import TwoPlaneCamera, TwoPlaneResult, calibrate_twoplane
    from .targets import Target, detect_images, parse_target
    from .targets.observed import load_observations


#: the subpackages, reachable as attributes (``planecal.models.available_models()``) without an import
#: of their own, as every subpackage is after ``import planecal.X``
_SUBPACKAGES = ("cli", "geometry", "io", "models", "optim", "report", "sim", "solvers", "targets", "observations",
                "sources")


def __getattr__(name: str):
    if name in _SUBPACKAGES:
        return importlib.import_module(f".{name}", __name__)  # (the import binds it in this module)
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'planecal' has no attribute {name!r}")
    if name == "calibrate_rig":  # its intrinsics= takes camera files: their readers live in planecal.io
        importlib.import_module(".io.readers", __name__)
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    # the public names and the subpackages (what completion should offer), not this module's own imports
    return sorted(set(__all__) | set(_SUBPACKAGES) | {n for n in globals() if n.startswith("__")})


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
    "tune_allocator",
]
