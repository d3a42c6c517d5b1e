"""The export formats and what each holds (a table without imports, so that the CLI can list the
formats in its help without loading the solvers)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FORMATS", "ExportFormat", "formats_holding", "share_beyond_90", "through_pinhole"]


@dataclass(frozen=True)
class ExportFormat:
    """What an export format holds: ``camera`` (one), ``rig`` (a pair or all), and its description."""

    description: str
    camera: bool
    rig: bool
    rig_output: str = "file"  # "file" or "folder": what -o names for a rig


FORMATS = {
    "opencv": ExportFormat("OpenCV YAML/XML of one camera (camera_matrix, distortion_coefficients; cv2.FileStorage; "
                           ".xml for XML)", True, False),
    "opencv-fisheye": ExportFormat("cv2.fisheye YAML of one wide-angle camera (K, D = k1..k4 of kb4; other wide-angle "
                                   "models re-fitted)", True, False),
    "opencv-stereo": ExportFormat("OpenCV stereo YAML/XML of two rig cameras (K1 D1 K2 D2 R T E F, as "
                                  "cv2.stereoCalibrate; of two wide-angle cameras, D1 D2 = k1..k4 of kb4 for "
                                  "cv2.fisheye.stereoRectify)", False, True),
    "kalibr": ExportFormat("Kalibr camchain YAML of all rig cameras (T_cn_cnm1 in metres), or of one camera",
                           True, True),
    "mrcal": ExportFormat("mrcal .cameramodel of one camera; of a rig, a folder with NAME.cameramodel per camera",
                          True, True, "folder"),
    "colmap": ExportFormat("COLMAP cameras.txt of one camera or of all rig cameras (ids 1, 2, ...)", True, True),
    "ros": ExportFormat("ROS camera_info YAML of one camera; of a rig, a folder with NAME.yaml for each camera of "
                        "the rectified stereo pair (R, P)", True, True, "folder"),
    "json": ExportFormat("planecal's compact intrinsics JSON of one camera, or the whole rig result", True, True),
}


#: The camera-model registry's tool of each format that holds another tool's camera model
#: (:attr:`planecal.models.ForeignModel.tool`); ``json`` is planecal's own and holds every camera.
_TOOLS = {"opencv": ("opencv",), "opencv-fisheye": ("opencv-fisheye",), "opencv-stereo": ("opencv", "opencv-fisheye"),
          "kalibr": ("kalibr",), "mrcal": ("mrcal",), "colmap": ("colmap",), "ros": ("ros",)}


def through_pinhole(tool: str, name: str) -> bool:
    """True if ``tool``'s model ``name`` projects through the pinhole coordinates ``(x/z, y/z)``
    (``cv2.fisheye``'s ``theta = atan(r)``, COLMAP's ``OPENCV_FISHEYE``, Kalibr's ``pinhole-*``, ROS,
    every calib3d model), so that it cannot hold a ray at 90 degrees or more from the optical axis;
    Kalibr's ``omni``, ``ds`` and ``eucm`` models project through a sphere and can."""
    return not (tool == "kalibr" and name.split("-", 1)[0] in ("omni", "ds", "eucm"))


def share_beyond_90(camera, grid: int = 101) -> float:
    """:func:`planecal.models.convert.share_beyond_90` (the share of the image at 90 degrees or more)."""
    from ..models.convert import share_beyond_90 as share

    return share(camera, grid)


#: the largest re-fit RMS (px) an export accepts unless asked (:data:`planecal.io.forms.MAX_REFIT_RMS`,
#: which imports the models: this module does not)
_MAX_REFIT_RMS = 0.01


#: the formats of a rig that hold one stereo pair (``cameras="A,B"``; the two cameras of a two-camera rig)
_PAIRS = ("opencv-stereo", "ros")


def formats_holding(camera, *, rig: bool = False, exclude: tuple[str, ...] = (),
                    max_refit_rms: float = _MAX_REFIT_RMS) -> dict[str, str | None]:
    """The export formats that hold ``camera``'s model: format name -> the name of its exact form of
    the camera (``"kalibr": "ds-none"``), or None when the camera is re-fitted into a model of its
    family. Only the formats of a rig (``rig``) or of one camera, none of ``exclude``, in the order
    of :data:`FORMATS`; a camera whose image reaches 90 degrees from its axis
    (:func:`share_beyond_90`) only in the forms that hold such rays (:func:`through_pinhole`); a
    re-fitted camera only where the format would write it: its re-fit
    (:func:`planecal.models.to_foreign`) within ``max_refit_rms`` px and, in a form through the
    pinhole coordinates, no ray of the fitted camera at 90 degrees or more (an omni fisheye that
    every format but Kalibr re-fits to 1.25 px RMS was sent to three formats that refused it).

    ``camera`` may be a list of the cameras of a rig export: the formats that hold every one of
    them, each by the same tool's models (``opencv-stereo`` holds two calib3d or two ``cv2.fisheye``
    cameras, not one of each), the stereo formats (``opencv-stereo``, ``ros``) only for two cameras;
    the name lists the exact forms (``"kalibr": "pinhole-radtan, pinhole-equidistant"``), None if one
    is re-fitted.
    """
    cameras = list(camera) if isinstance(camera, list | tuple) else [camera]
    out: dict[str, str | None] = {}
    for fmt, tools in _TOOLS.items():
        info = FORMATS[fmt]
        if fmt in exclude or not (info.rig if rig else info.camera) or (fmt in _PAIRS and len(cameras) > 2):
            continue
        for tool in tools:
            held = [_held_by(c, tool, max_refit_rms, pinhole_view=fmt == "ros") for c in cameras]
            if all(h is not False for h in held):
                out[fmt] = None if None in held else ", ".join(dict.fromkeys(held))
                break
    return out


def _held_by(camera, tool: str, max_refit_rms: float, *, pinhole_view: bool = False) -> str | None | bool:
    """How ``tool``'s models hold ``camera`` (:func:`formats_holding`): the name of its exact form, None
    for a re-fit within ``max_refit_rms`` that keeps its rays where the form can hold them, else False.

    ``pinhole_view`` (ROS: a camera_info holds the projection P of a pinhole view of the undistorted
    image): a perspective form must also have one without black border (alpha 0), which a fitted
    distortion that folds before the image border does not (:func:`planecal.models.maps.new_camera_matrix`
    refuses it, and so does the ROS export).
    """
    from .._errors import InputError
    from ..models.base import exact_form
    from ..models.convert import to_foreign
    from ..models.maps import new_camera_matrix

    def viewable(cam, name: str) -> bool:
        if not pinhole_view or name == "equidistant":  # (ROS's fisheye: K / (1 + alpha), no rectangle)
            return True
        try:
            new_camera_matrix(cam, 0.0)
        except InputError:
            return False
        return True

    wide = share_beyond_90(camera) > 0.0
    hit = exact_form(camera.model, camera.params, tool)
    if hit is not None:
        if wide and through_pinhole(tool, hit[1].name):
            return False
        return hit[1].name if viewable(camera, hit[1].name) else False
    try:
        form = to_foreign(camera, tool)
    except InputError:  # (no model of the camera's kind)
        return False
    if form.fit_rms > max_refit_rms or (through_pinhole(tool, form.name) and share_beyond_90(form.camera) > 0.0):
        return False
    return None if viewable(form.camera, form.name) else False
