"""Camera models: one registry of lens models, each a name plus a flat parameter vector.

See :mod:`planecal.models.base` for the contract and the checklist for adding a model;
:func:`available_models` lists what is registered. Conversions between models and into other
tools' models are explicit calls (:mod:`planecal.models.convert`).
"""

from . import opencv as _opencv  # noqa: F401  (registers the OpenCV models)
from . import photogrammetric as _photogrammetric  # noqa: F401
from . import radial_correction as _radial_correction  # noqa: F401
from . import radial_decentering as _radial_decentering  # noqa: F401
from . import wide as _wide  # noqa: F401  (registers kb4, ds, eucm, omni)
from .base import (
    INTRINSIC_NAMES,
    CameraModel,
    ForeignModel,
    available_models,
    chain,
    exact_form,
    foreign_models,
    get_model,
    model_for_terms,
    register_model,
)
from .camera import Camera, LineOfSight, PosedCamera
from .convert import ForeignForm, express_in, refit_camera, to_foreign
from .opencv import OPENCV_DIST_NAMES, OpenCVModel
from .photogrammetric import PhotogrammetricModel, from_paper_frame, to_paper_frame
from .radial_correction import RadialCorrectionModel, radial_correct, radial_distort
from .wide import EUCM, DoubleSphere, KannalaBrandt4, OmniRadtan, WideModel

__all__ = [
    "INTRINSIC_NAMES",
    "OPENCV_DIST_NAMES",
    "Camera",
    "CameraModel",
    "DoubleSphere",
    "EUCM",
    "KannalaBrandt4",
    "LineOfSight",
    "OmniRadtan",
    "WideModel",
    "ForeignForm",
    "ForeignModel",
    "OpenCVModel",
    "PhotogrammetricModel",
    "PosedCamera",
    "RadialCorrectionModel",
    "available_models",
    "chain",
    "exact_form",
    "express_in",
    "foreign_models",
    "from_paper_frame",
    "get_model",
    "model_for_terms",
    "radial_correct",
    "radial_distort",
    "refit_camera",
    "register_model",
    "to_foreign",
    "to_paper_frame",
]
