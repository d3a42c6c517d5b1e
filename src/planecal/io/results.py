"""Read any planecal file back: ``planecal.load(path)`` dispatches on the ``format`` field."""

from __future__ import annotations

import os

from .._errors import FileFormatError
from .._util import read_json
from ..models.camera import Camera
from ..observations import FORMAT as OBS_FORMAT
from ..observations import RIG_FORMAT as RIG_OBS_FORMAT
from ..observations import Observations, RigObservations
from ..solvers.radial_invariants import RADIAL_FORMAT, RadialCorrection
from ..solvers.results import CAMERA_FORMAT, CalibrationResult
from ..solvers.rig import RIG_FORMAT, RigResult
from ..solvers.twoplane import TWOPLANE_FORMAT, TwoPlaneCamera
from .opencv import INTRINSICS_FORMAT

__all__ = ["load", "known_formats"]

_LOADERS = {
    CAMERA_FORMAT: lambda d, p: CalibrationResult.from_dict(d, str(p)),
    RIG_FORMAT: lambda d, p: RigResult.from_dict(d, str(p)),
    TWOPLANE_FORMAT: lambda d, p: TwoPlaneCamera.from_dict(d),
    RADIAL_FORMAT: lambda d, p: RadialCorrection.from_dict(d),
    INTRINSICS_FORMAT: lambda d, p: Camera.from_dict(d),
    OBS_FORMAT: lambda d, p: Observations.load(p),
    RIG_OBS_FORMAT: lambda d, p: RigObservations.load(p),
}


def known_formats() -> list[str]:
    """The ``format`` values :func:`load` understands."""
    return sorted(_LOADERS)


def load(path: str | os.PathLike):
    """Read a planecal file and return the matching object.

    ``planecal-camera`` -> :class:`~planecal.CalibrationResult`, ``planecal-rig`` ->
    :class:`~planecal.solvers.rig.RigResult`, ``planecal-twoplane`` ->
    :class:`~planecal.TwoPlaneCamera`, ``planecal-radial-correction`` ->
    :class:`~planecal.solvers.radial_invariants.RadialCorrection`, ``planecal-intrinsics`` ->
    :class:`~planecal.Camera`, observations files -> :class:`~planecal.Observations` /
    :class:`~planecal.RigObservations`.

    Raises
    ------
    FileFormatError
        Not a planecal file, or a malformed one; the message names the formats understood.
    """
    d = read_json(path)
    fmt = d.get("format")
    if fmt not in _LOADERS:
        raise FileFormatError(f"{path}: unknown format {fmt!r}", hint=f"planecal reads: {', '.join(known_formats())}")
    return _LOADERS[fmt](d, path)
