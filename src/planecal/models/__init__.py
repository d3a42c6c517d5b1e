"""Camera models: one registry of lens models, each a name plus a flat parameter vector.

See :mod:`planecal.models.base` for the contract. Registered: ``pinhole``, ``opencv5``,
``opencv8``, ``opencv12`` (OpenCV Brown-Conrady, forward), ``photogrammetric``
(Zhang Yong-jun eq. 17, correction in pixels), ``radial_correction`` (Wei & Ma / Tsai radial
correction about the principal point) and ``radial_decentering`` (the same with Wei & Ma's
decentering terms).
"""

from . import opencv as _opencv  # noqa: F401  (registers the OpenCV models)
from . import photogrammetric as _photogrammetric  # noqa: F401
from . import radial_correction as _radial_correction  # noqa: F401
from . import radial_decentering as _radial_decentering  # noqa: F401
from .base import INTRINSIC_NAMES, CameraModel, available_models, get_model, register_model
from .camera import Camera, PosedCamera
from .convert import refit_camera
from .opencv import OPENCV_DIST_NAMES, OpenCVModel
from .photogrammetric import PhotogrammetricModel, from_paper_frame, to_paper_frame
from .radial_correction import RadialCorrectionModel, radial_correct, radial_distort

__all__ = [
    "INTRINSIC_NAMES",
    "OPENCV_DIST_NAMES",
    "Camera",
    "CameraModel",
    "OpenCVModel",
    "PhotogrammetricModel",
    "PosedCamera",
    "RadialCorrectionModel",
    "available_models",
    "from_paper_frame",
    "get_model",
    "radial_correct",
    "radial_distort",
    "refit_camera",
    "register_model",
    "to_paper_frame",
]
