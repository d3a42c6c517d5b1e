"""A calibrated rig as the exchange formats hold it: named cameras and their poses.

:class:`CameraRig` is what every rig format reads into and writes from (OpenCV stereo YAML,
Kalibr camchain, COLMAP cameras.txt, planecal-rig): a planecal rig result is reduced to it by
:func:`as_camera_rig`, so an exporter serves a result and a file read from another tool alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .._errors import InputError
from ..geometry.pose import Pose
from ..models.camera import Camera
from ..models.maps import StereoRectification, rectify_pair
from ..solvers.rig import RigResult

__all__ = ["CameraRig", "as_camera_rig", "rectify"]


@dataclass
class CameraRig:
    """Named cameras with their poses in a common rig frame.

    Attributes
    ----------
    cameras
        Camera name -> :class:`~planecal.Camera`, in the file's order.
    cam_from_ref
        Camera name -> pose ``X_cam = R X_ref + t`` (translation in ``units``), or None when the
        file holds no poses (COLMAP's cameras.txt).
    reference
        The camera whose frame is the rig frame (its pose is the identity).
    units
        Unit of the translations (``"mm"``, ``"m"``, ...), None when unknown.
    source
        Where the rig was read from (for messages).
    rms
        The calibration's reprojection RMS in pixels, if the file records it.
    """

    cameras: dict[str, Camera]
    cam_from_ref: dict[str, Pose] | None
    reference: str
    units: str | None = None
    source: str = "rig"
    rms: float | None = None
    extra: dict = field(default_factory=dict)

    @property
    def camera_names(self) -> list[str]:
        """The cameras' names, in the rig's order (the first is the reference)."""
        return list(self.cameras)

    def camera(self, name: str) -> Camera:
        """The camera ``name`` (:class:`InputError` naming the rig's cameras if there is none)."""
        if name not in self.cameras:
            raise InputError(f"no camera {name!r} in {self.source} (cameras: {', '.join(self.cameras)})",
                             hint=f"name one of {', '.join(self.cameras)}")
        return self.cameras[name]

    def pose(self, name: str) -> Pose:
        """``cam_from_ref`` of camera ``name``."""
        self.camera(name)
        if self.cam_from_ref is None:
            raise InputError(f"{self.source} holds no camera poses, only intrinsics",
                             hint="read the rig from a file with relative poses (planecal-rig, an OpenCV stereo "
                             "YAML with R and T, a Kalibr camchain with T_cn_cnm1)")
        return self.cam_from_ref[name]

    def relative_pose(self, a: str, b: str) -> Pose:
        """``a_from_b``: ``X_a = R X_b + t`` (OpenCV's stereo ``R, T`` are ``relative_pose(second, first)``)."""
        return self.pose(a) @ self.pose(b).inverse()


def as_camera_rig(rig, where: str = "rig") -> CameraRig:
    """A :class:`CameraRig` from a :class:`~planecal.solvers.rig.RigResult` or a CameraRig."""
    if isinstance(rig, CameraRig):
        return rig
    if isinstance(rig, RigResult):
        names = [rig.reference] + [n for n in rig.camera_names if n != rig.reference]
        return CameraRig({n: rig.cameras[n].camera for n in names}, {n: rig.cam_from_ref[n] for n in names},
                         rig.reference, rig.options.get("units"), where, float(rig.rms))
    raise InputError(f"{where} is a {type(rig).__name__}, not a rig",
                     hint="pass a rig result (planecal.calibrate_rig, planecal.load('rig.json')) or a rig file "
                     "read by planecal.io.load_rig")


def rectify(rig: RigResult | CameraRig, a: str, b: str, *, alpha: float | None = None,
            size: tuple[int, int] | None = None) -> StereoRectification:
    """Rectify the cameras ``a`` and ``b`` of a rig (:func:`planecal.models.maps.rectify_pair`).

    Parameters
    ----------
    rig
        A rig result (:func:`planecal.calibrate_rig`, ``planecal.load("rig.json")``) or a
        :class:`CameraRig` (:func:`planecal.io.load_rig` of an OpenCV stereo YAML, a Kalibr
        camchain ...).
    a, b
        The two cameras; ``a``'s rectified frame is the stereo frame (``P1``).
    alpha, size
        See :func:`~planecal.models.maps.rectify_pair`.

    Returns
    -------
    StereoRectification
        ``R1, R2, P1, P2, Q`` (as ``cv2.stereoRectify``) and ``.map(name).apply(image)``.

    Examples
    --------
    >>> rect = planecal.rectify(planecal.load("rig.json"), "left", "right")   # doctest: +SKIP
    >>> left_rectified = rect.map("left").apply(cv2.imread("left01.jpg"))     # doctest: +SKIP
    """
    r = as_camera_rig(rig)
    if a == b:
        raise InputError(f"rectify needs two different cameras, got {a!r} twice",
                         hint=f"name two of the rig's cameras ({', '.join(r.camera_names)})")
    return rectify_pair(r.camera(a), r.camera(b), r.relative_pose(b, a), alpha=alpha, size=size, names=(a, b))
