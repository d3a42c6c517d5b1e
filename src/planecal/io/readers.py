"""A camera or a rig from any file planecal reads: ``load_camera(spec)``, ``load_rig(spec)``.

``spec`` is a path, or ``PATH:NAME`` for one camera of a file of several (``rig.json:left``,
``camchain.yaml:cam0``, ``stereo.yml:right``, ``cameras.txt:2``). The file is read by
:func:`planecal.load` (by content: planecal's JSON files and the other tools' formats), so
every command and function that takes a camera file takes all of them.
"""

from __future__ import annotations

import os
from pathlib import Path

from .._errors import FileFormatError, InputError
from .._util import check_path
from ..geometry.pose import Pose
from ..models.camera import Camera, PosedCamera
from ..solvers.known_intrinsics import KnownIntrinsics, register_intrinsics_reader
from ..solvers.results import CalibrationResult
from ..solvers.rig import RigResult
from ..solvers.twoplane import TwoPlaneCamera
from .results import load, load_entry
from .rigs import CameraRig, as_camera_rig

__all__ = ["load_camera", "load_intrinsics", "load_rig", "load_measuring_camera", "load_measuring_cameras",
           "split_spec", "camera_of", "CAMERA_FILES"]

#: what a camera file may be (for messages)
CAMERA_FILES = ("a planecal result (camera.json, rig.json:NAME) or intrinsics file, an OpenCV YAML/XML, "
                "a Kalibr camchain (camchain.yaml:cam0), a mrcal .cameramodel, a COLMAP cameras.txt or a ROS "
                "camera_info")


def split_spec(spec: str | os.PathLike) -> tuple[Path, str | None]:
    """``(path, camera name or None)`` of ``PATH`` or ``PATH:NAME`` (an existing file wins: ``a:b.yml`` is a file)."""
    text = os.fspath(check_path(spec, "spec"))
    if Path(text).is_file() or ":" not in text:
        return Path(text), None
    path, name = text.rsplit(":", 1)
    if not name or not Path(path).is_file():
        return Path(text), None
    return Path(path), name


def _what(obj) -> str:
    names = {"Observations": "an observations file (detected image points, no calibration)",
             "RigObservations": "a rig observations file (detected image points, no calibration)",
             "TwoPlaneCamera": "a two-plane camera model (no intrinsic matrix or distortion)",
             "RadialCorrection": "a radial correction, not a camera calibration",
             "ImagePoints": "an image points file (planecal-image-points: the pixels planecal measure reads)",
             "Points3D": "a 3-D points file (planecal-points3d: what planecal measure writes)"}
    return names.get(type(obj).__name__, f"a {type(obj).__name__}")


def camera_of(obj, name: str | None, where: str) -> tuple[Camera, Pose | None, CameraRig | None]:
    """The camera ``name`` of a loaded object: ``(camera, cam_from_ref or None, rig or None)``.

    A rig (result or file) of several cameras needs ``name``; a single camera takes none.
    """
    if isinstance(obj, CalibrationResult | Camera):
        if name is not None:
            raise InputError(f"{where} holds one camera: there is no camera {name!r} to pick",
                             hint=f"drop ':{name}'")
        return (obj.camera if isinstance(obj, CalibrationResult) else obj), None, None
    if isinstance(obj, RigResult | CameraRig):
        rig = as_camera_rig(obj, where)
        if name is None:
            if len(rig.cameras) != 1:
                raise InputError(f"{where} holds {len(rig.cameras)} cameras ({', '.join(rig.cameras)})",
                                 hint=f"name one: {where}:{rig.camera_names[0]}")
            name = rig.camera_names[0]
        cam = rig.camera(name)
        return cam, (rig.pose(name) if rig.cam_from_ref is not None else None), rig
    raise InputError(f"{where} is {_what(obj)}: it holds no camera", hint=f"give {CAMERA_FILES}")


def load_camera(spec: str | os.PathLike) -> Camera:
    """The camera of a camera file, or of ``PATH:NAME`` for one camera of a rig file.

    Parameters
    ----------
    spec
        ``camera.json``, ``intrinsics.json``, ``camera.yml`` (OpenCV), ``left.cameramodel``,
        ``left.yaml`` (ROS), ``rig.json:left``, ``stereo.yml:right``, ``camchain.yaml:cam0``,
        ``cameras.txt:1`` (see :func:`planecal.load` for the formats).

    Raises
    ------
    FileFormatError, InputError
        The file is not a camera file, malformed (one line naming the problem), or of several
        cameras without ``:NAME``, or has no camera of that name.
    """
    path, name = split_spec(spec)
    return camera_of(load_entry(path, name), name, str(path))[0]


def load_intrinsics(spec: str | os.PathLike) -> KnownIntrinsics:
    """The camera of a camera file (as :func:`load_camera`) with the covariance of its parameters
    when the file carries one (planecal's camera and rig results do; OpenCV, Kalibr and the other
    tools' files do not).

    Used by ``calibrate_rig(intrinsics={name: file})`` and ``planecal calibrate-rig --intrinsics
    NAME=FILE`` (registered with the solvers on import).

    Raises
    ------
    FileFormatError, InputError
        As :func:`load_camera`.
    """
    path, name = split_spec(spec)
    obj = load_entry(path, name)
    cam = camera_of(obj, name, str(path))[0]
    source = os.fspath(spec)
    holder = obj if isinstance(obj, CalibrationResult) else None
    if isinstance(obj, RigResult):
        holder = obj.cameras[name if name is not None else next(iter(obj.cameras))]
    if holder is not None:
        known = KnownIntrinsics(cam, holder.covariance, list(holder.free_names), source)
        if known.covariance is not None and not known.covariance.any():  # an unrefined result: no covariance
            known = KnownIntrinsics(cam, source=source)
        return known
    return KnownIntrinsics(cam, source=source)


register_intrinsics_reader(load_intrinsics)


def load_rig(spec: str | os.PathLike) -> CameraRig:
    """The rig of a rig file: ``rig.json`` (planecal), an OpenCV stereo YAML/XML, a Kalibr camchain, cameras.txt.

    Raises
    ------
    InputError
        The file holds one camera or none (the message says what it holds).
    """
    path, name = split_spec(spec)
    if name is not None:
        raise InputError(f"{spec}: a rig is a whole file; ':{name}' picks one camera", hint=f"give {path}")
    obj = load(path)
    if isinstance(obj, RigResult | CameraRig):
        return as_camera_rig(obj, str(path))
    if isinstance(obj, CalibrationResult | Camera):
        raise InputError(f"{path} is a single camera, not a rig",
                         hint="give a rig file: planecal calibrate-rig's rig.json, an OpenCV stereo YAML or a Kalibr "
                         "camchain")
    raise FileFormatError(f"{path} is {_what(obj)}: it holds no rig",
                          hint="give a rig file: planecal calibrate-rig's rig.json, an OpenCV stereo YAML or a Kalibr "
                          "camchain")


def load_measuring_camera(spec: str | os.PathLike):
    """A camera with lines of sight in a world frame (:class:`~planecal.models.LineOfSight`).

    ``spec`` is ``FILE``, or ``FILE:NAME`` for one camera of a rig result. Accepted:
    ``planecal-twoplane`` (:class:`~planecal.solvers.twoplane.TwoPlaneCamera`);
    ``planecal-camera`` with ``cam_from_world`` (:class:`~planecal.models.PosedCamera`, or the
    C'M-matrix camera on corrected pixels,
    :class:`~planecal.solvers.radial_invariants.CorrectedPosedCamera`, when the result holds a
    radial correction); ``planecal-rig`` with ``:NAME`` (the camera in the rig's frame), and
    another tool's rig file with poses the same way (an OpenCV stereo YAML, ``stereo.yml:right``; a
    Kalibr camchain, ``camchain.yaml:cam1``; its translations in the file's unit).

    Raises
    ------
    FileFormatError, InputError
        A file of another kind, a camera without a world pose, a rig without ``:NAME`` or
        without that camera.
    """
    path, name = split_spec(spec)
    return _measuring_camera(load(path), path, name, spec)


def load_measuring_cameras(specs: list[str]) -> tuple[list, str | None]:
    """:func:`load_measuring_camera` of every spec (each file read once) and the length unit their
    files record for the world (a rig's board unit, the unit of a result's or a two-plane model's
    observations, another tool's rig file's), if they all record it; else None.

    Raises
    ------
    InputError
        Two files record different units (their lines of sight would not meet).
    """
    files: dict[str, object] = {}
    cams, units = [], {}
    for spec in specs:
        path, name = split_spec(spec)
        if path not in files:
            files[path] = load(path)
            units[path] = _world_unit(files[path])
        cams.append(_measuring_camera(files[path], path, name, spec))
    known = {u for u in units.values() if u is not None}
    if len(known) > 1:  # (lines of sight in mm and in cm meet nowhere: every point would be wrong)
        raise InputError("the cameras' worlds are in different length units ("
                         + ", ".join(f"{p}: {u}" for p, u in units.items() if u is not None) + ")",
                         hint="calibrate every camera with its board coordinates in one unit")
    return cams, (known.pop() if len(known) == 1 and None not in units.values() else None)


def _world_unit(obj) -> str | None:
    """The length unit a loaded camera file records for its world, or None."""
    if isinstance(getattr(obj, "units", None), str):  # another tool's rig file (a Kalibr camchain: metres)
        return obj.units
    options = getattr(obj, "options", None)
    u = options.get("units") if isinstance(options, dict) else None
    obs = getattr(obj, "observations", None)
    if u is None and obs is not None:
        u = getattr(obs, "units", None) if not hasattr(obs, "cameras") else \
            next((o.units for o in obs.cameras.values() if o.units), None)
    return u


#: what a loaded file is, in a message
_KIND_WORDS = {"CalibrationResult": "a single-camera result", "TwoPlaneCamera": "a two-plane model",
               "Camera": "a camera's intrinsics", "Observations": "observations", "RigObservations": "rig observations",
               "ImagePoints": "image points, the pixels to measure", "Points3D": "3-D points, measured",
               "RadialCorrection": "a radial correction, not a camera calibration"}


def _measuring_camera(obj, path: str, name: str | None, spec):
    kind = _KIND_WORDS.get(type(obj).__name__, f"a {type(obj).__name__}")
    if isinstance(obj, RigResult | CameraRig):  # (planecal's rig result, or another tool's: stereo.yml, camchain)
        if name is None:
            raise InputError(
                f"camera {path} is a rig of cameras {', '.join(obj.cameras)}",
                hint=f"name one of them: {path}:{next(iter(obj.cameras))}",
            )
        if isinstance(obj, RigResult):
            return obj.posed_camera(name)
        return PosedCamera(obj.camera(name), obj.pose(name))
    if name is not None:
        raise InputError(f"camera {spec}: ':{name}' selects a camera of a rig, but {path} is {kind}",
                         hint=f"give {path} without ':{name}'")
    if isinstance(obj, TwoPlaneCamera):
        return obj
    if isinstance(obj, CalibrationResult):
        from ..solvers.measure import posed_from_result

        return posed_from_result(obj, f"camera {path}", rig_form="rig.json:NAME")
    raise InputError(
        f"{path} is not a camera that can measure (it holds {kind})",
        hint="pass a planecal-twoplane model, a planecal-camera result with cam_from_world, or rig.json:NAME",
    )
