"""Read any planecal file back: ``planecal.load(path)`` dispatches on the ``format`` field."""

from __future__ import annotations

import os

from .._errors import FileFormatError
from ..models.camera import Camera
from ..observations import FORMAT as OBS_FORMAT
from ..observations import RIG_FORMAT, Observations, RigObservations, _read_json
from ..solvers.results import CAMERA_FORMAT, CalibrationResult
from .opencv import INTRINSICS_FORMAT

__all__ = ["load", "known_formats"]


def _loaders() -> dict:
    loaders = {
        CAMERA_FORMAT: lambda d, p: CalibrationResult.from_dict(d, str(p)),
        INTRINSICS_FORMAT: lambda d, p: Camera.from_dict(d),
        OBS_FORMAT: lambda d, p: Observations.load(p),
        RIG_FORMAT: lambda d, p: RigObservations.load(p),
    }
    # optional solvers register their formats here (imported lazily: they are large)
    try:
        from ..solvers.rig import RIG_RESULT_FORMAT, RigResult

        loaders[RIG_RESULT_FORMAT] = lambda d, p: RigResult.from_dict(d, str(p))
    except ImportError:
        pass
    try:
        from ..solvers.twoplane import TWOPLANE_FORMAT, TwoPlaneCamera

        loaders[TWOPLANE_FORMAT] = lambda d, p: TwoPlaneCamera.from_dict(d)
    except ImportError:
        pass
    try:
        from ..solvers.radial_invariants import RADIAL_FORMAT, RadialCorrection

        loaders[RADIAL_FORMAT] = lambda d, p: RadialCorrection.from_dict(d)
    except ImportError:
        pass
    return loaders


def known_formats() -> list[str]:
    """The ``format`` values :func:`load` understands."""
    return sorted(_loaders())


def load(path: str | os.PathLike):
    """Read a planecal file (camera result, rig result, two-plane model, radial correction,
    intrinsics, observations) and return the matching object.

    Raises
    ------
    FileFormatError
        Not a planecal file, or a malformed one; the message names the format expected.
    """
    d = _read_json(path)
    fmt = d.get("format")
    loaders = _loaders()
    if fmt not in loaders:
        raise FileFormatError(
            f"{path}: unknown format {fmt!r}", hint=f"planecal reads: {', '.join(sorted(loaders))}"
        )
    return loaders[fmt](d, path)
