"""The point files of 3-D measurement: ``planecal-image-points`` (input) and ``planecal-points3d``.

``planecal-image-points`` (version 1) holds corresponding pixels of two or more cameras::

    {"format": "planecal-image-points", "version": 1,
     "points": [[[u, v], ...],        # camera 1, N points
                [[u, v], ...]],       # camera 2, the same N points in the same order
     "ids": [0, 1, ...]}              # optional: N labels

``null`` in place of ``[u, v]`` marks a point the camera does not see; a coordinate must be a
finite JSON number. ``planecal-points3d`` (version 1) holds a :class:`~planecal.Measurement`:
``points`` (N x 3 in the world frame of the cameras, ``null`` where not measured), ``distance``,
``valid``, ``n_rays``, ``reason``, ``angle_deg``, the ``cameras`` it came from and the ``ids``.
docs/file_formats.md describes both. :func:`planecal.load` reads both (:class:`ImagePoints`,
:class:`Points3D`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from .._errors import FileFormatError, InputError
from .._util import read_json, same_version, write_json, wrong_format
from ..solvers.measure import Measurement

__all__ = [
    "IMAGE_POINTS_FORMAT",
    "POINTS3D_FORMAT",
    "ImagePoints",
    "Points3D",
    "read_image_points",
    "write_image_points",
    "read_points3d",
    "write_points3d",
]

IMAGE_POINTS_FORMAT = "planecal-image-points"
POINTS3D_FORMAT = "planecal-points3d"
_VERSION = 1


def _check_header(d: dict, fmt: str, where: str, hint: str | None = None) -> None:
    if d.get("format") != fmt:
        raise wrong_format(where, d.get("format"), fmt, hint=hint)
    if not same_version(d.get("version"), _VERSION):
        raise FileFormatError(f"{where}: unsupported {fmt} version {d.get('version')!r}")


@dataclass
class ImagePoints:
    """Corresponding pixels of several cameras (a ``planecal-image-points`` file).

    Attributes
    ----------
    points
        Per camera an (N, 2) array of pixels, NaN where the camera does not see the point.
    ids
        N labels of the points, or None.
    """

    points: list[np.ndarray]
    ids: list | None = None

    def to_dict(self) -> dict:
        pts = [[None if not np.all(np.isfinite(uv)) else [float(uv[0]), float(uv[1])] for uv in np.asarray(p)]
               for p in self.points]
        d = {"format": IMAGE_POINTS_FORMAT, "version": _VERSION, "points": pts}
        if self.ids is not None:
            d["ids"] = list(self.ids)
        return d

    @classmethod
    def from_dict(cls, d: dict, where: str = "image points", n_cameras: int | None = None) -> ImagePoints:
        """Validate a parsed file; ``n_cameras`` (if given) is the number of cameras it must hold."""
        _check_header(d, IMAGE_POINTS_FORMAT, where, hint='write {"format": "planecal-image-points", "version": 1, '
                      '"points": [[[u, v], ...] per camera]}')
        pts = d.get("points")
        if not isinstance(pts, list) or not all(isinstance(p, list) for p in pts):
            raise FileFormatError(f"{where}: 'points' must be a list with one list of [u, v] per camera")
        if n_cameras is not None and len(pts) != n_cameras:
            raise InputError(f"{where} holds image points of {len(pts)} camera(s) but {n_cameras} cameras were given",
                             hint="pass one camera per list of points, in the same order")
        counts = [len(p) for p in pts]
        if len(set(counts)) > 1:
            raise InputError(
                f"{where}: the cameras have different numbers of points ({', '.join(map(str, counts))}): "
                "point k of every camera must be the same world point",
                hint="use null for a point a camera does not see",
            )
        out = []
        for c, p in enumerate(pts):
            arr = np.full((len(p), 2), np.nan)
            for k, uv in enumerate(p):  # validation names the camera and the point of a bad entry
                if uv is None:
                    continue
                if not (isinstance(uv, list) and len(uv) == 2):
                    raise FileFormatError(f"{where}: camera {c + 1}, point {k}: expected [u, v] or null, got {uv!r}")
                if not all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in uv):
                    raise FileFormatError(
                        f"{where}: camera {c + 1}, point {k}: expected two finite numbers [u, v], got {uv!r}",
                        hint="write null (not NaN) for a point the camera does not see",
                    )
                arr[k] = uv
            out.append(arr)
        if not counts or counts[0] == 0:
            raise InputError(f"{where}: no image points")
        ids = d.get("ids")
        if ids is not None and (not isinstance(ids, list) or len(ids) != counts[0]):
            raise FileFormatError(f"{where}: 'ids' must be a list of {counts[0]} labels")
        return cls(out, ids)


def read_image_points(path: str | os.PathLike, n_cameras: int | None = None) -> tuple[list[np.ndarray], list | None]:
    """Per camera (N, 2) pixels (NaN = not seen) and the optional ids of a ``planecal-image-points`` file.

    Raises
    ------
    FileFormatError
        Not such a file, or an entry that is not ``[u, v]`` of finite numbers or ``null``
        (the message names the camera and the point).
    InputError
        ``n_cameras`` given and different from the file's, cameras with different numbers of
        points, or no points.
    """
    ip = ImagePoints.from_dict(read_json(path), str(path), n_cameras)
    return ip.points, ip.ids


def write_image_points(path: str | os.PathLike, points, ids=None, *, force: bool = False) -> None:
    """Write per-camera (N, 2) pixels (NaN rows become ``null``) as a ``planecal-image-points`` file."""
    pts = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in points]
    write_json(path, ImagePoints(pts, None if ids is None else list(ids)).to_dict(), force=force)


def _num(x) -> float | None:
    return float(x) if np.isfinite(x) else None


@dataclass
class Points3D:
    """A ``planecal-points3d`` file: a measurement, the cameras it came from, the points' labels.

    Attributes
    ----------
    measurement
        The triangulated points (NaN where not measured).
    cameras
        The camera specifications (``FILE`` or ``FILE:NAME``) in the order of the pixels.
    ids
        N labels of the points, or None.
    """

    measurement: Measurement
    cameras: list[str]
    ids: list | None = None
    units: str | None = None

    def to_dict(self) -> dict:
        m = self.measurement
        n = len(m.points)
        angle = m.angle_deg if m.angle_deg is not None else np.full(n, np.nan)
        d = {
            "format": POINTS3D_FORMAT,
            "version": _VERSION,
            "cameras": list(self.cameras),
            "units": self.units,  # the world unit of the cameras; null when their files do not record it
            "points": [p.tolist() if ok else None for p, ok in zip(m.points, m.valid)],
            "distance": [float(x) if ok else None for x, ok in zip(m.distance, m.valid)],
            "valid": np.asarray(m.valid, dtype=bool).tolist(),
            "n_rays": np.asarray(m.n_rays).astype(int).tolist(),
            "reason": list(m.reason) if m.reason is not None else [""] * n,
            "angle_deg": [_num(x) for x in angle],
        }
        if self.ids is not None:
            d["ids"] = list(self.ids)
        return d

    @classmethod
    def from_dict(cls, d: dict, where: str = "points") -> Points3D:
        _check_header(d, POINTS3D_FORMAT, where)
        try:
            valid = np.array([bool(v) for v in d["valid"]], dtype=bool)
            n = len(valid)
            pts = np.array([[np.nan] * 3 if p is None else [float(x) for x in p] for p in d["points"]],
                           dtype=np.float64).reshape(-1, 3)
            dist = np.array([np.nan if x is None else float(x) for x in d["distance"]], dtype=np.float64)
            n_rays = np.array([int(x) for x in d["n_rays"]], dtype=np.int64)
            angle = np.array([np.nan if x is None else float(x) for x in d.get("angle_deg", [None] * n)])
            reason = [str(r) for r in d.get("reason", [""] * n)]
            cameras = [str(c) for c in d.get("cameras", [])]
        except (KeyError, TypeError, ValueError) as exc:
            raise FileFormatError(f"{where}: malformed {POINTS3D_FORMAT} file ({exc})") from None
        if not (len(pts) == len(dist) == len(n_rays) == len(angle) == len(reason) == n):
            raise FileFormatError(f"{where}: the per-point lists of the {POINTS3D_FORMAT} file differ in length")
        ids = d.get("ids")
        if ids is not None and (not isinstance(ids, list) or len(ids) != n):
            raise FileFormatError(f"{where}: 'ids' must be a list of {n} labels")
        units = d.get("units")
        return cls(Measurement(pts, dist, valid, n_rays, angle, reason), cameras, ids,
                   units if isinstance(units, str) else None)


def read_points3d(path: str | os.PathLike) -> Points3D:
    """Read a ``planecal-points3d`` file (FileFormatError naming the problem if malformed)."""
    return Points3D.from_dict(read_json(path), str(path))


def write_points3d(path: str | os.PathLike, measurement: Measurement, cameras, ids=None, *,
                   units: str | None = None, force: bool = False) -> None:
    """Write a measurement as a ``planecal-points3d`` file (atomically; refuses to overwrite unless ``force``);
    ``units``: the world unit of the cameras (``"mm"``), None if unknown."""
    write_json(path, Points3D(measurement, [str(c) for c in cameras], None if ids is None else list(ids),
                              units).to_dict(), force=force)
