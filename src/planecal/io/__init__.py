"""File formats: importers, exporters and result loading (above the solvers).

* :func:`load` reads any file planecal reads: its own JSON files (by their ``format``) and the
  other tools' camera files (by content: OpenCV YAML/XML, Kalibr camchain, mrcal .cameramodel,
  COLMAP cameras.txt, ROS camera_info);
* :func:`load_camera` / :func:`load_rig` give a camera (``PATH`` or ``PATH:NAME``) or a rig
  (:class:`CameraRig`) from any of them;
* :func:`export` writes any of them (:data:`~planecal.io.writers.FORMATS`), every camera
  through one rule for parameters a format cannot hold (:mod:`planecal.io.forms`);
* :func:`rectify` rectifies two cameras of a rig (:mod:`planecal.models.maps`).

docs/file_formats.md describes every format: its fields, what maps to what, what is refused.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

# public name -> module that defines it; imported on first use (PEP 562), so that
# ``planecal.io.export_formats`` (the CLI's help) loads without the solvers
_LAZY = {
    "FORMATS": ".export_formats",
    "MAX_REFIT_RMS": ".forms",
    "CameraRig": ".rigs",
    "export": ".writers",
    "load": ".results",
    "load_camera": ".readers",
    "load_rig": ".readers",
    "rectify": ".rigs",
}

if TYPE_CHECKING:
    from .export_formats import FORMATS
    from .forms import MAX_REFIT_RMS
    from .readers import load_camera, load_rig
    from .results import load
    from .rigs import CameraRig, rectify
    from .writers import export

__all__ = ["FORMATS", "MAX_REFIT_RMS", "CameraRig", "export", "load", "load_camera", "load_rig", "rectify"]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'planecal.io' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
