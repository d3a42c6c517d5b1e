"""The export formats and what each holds (a table without imports, so that the CLI can list the
formats in its help without loading the solvers)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FORMATS", "ExportFormat"]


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
                                  "cv2.stereoCalibrate)", False, True),
    "kalibr": ExportFormat("Kalibr camchain YAML of all rig cameras (T_cn_cnm1 in metres), or of one camera",
                           True, True),
    "mrcal": ExportFormat("mrcal .cameramodel of one camera; of a rig, a folder with NAME.cameramodel per camera",
                          True, True, "folder"),
    "colmap": ExportFormat("COLMAP cameras.txt of one camera or of all rig cameras (ids 1, 2, ...)", True, True),
    "ros": ExportFormat("ROS camera_info YAML of one camera; of a rig, a folder with NAME.yaml for each camera of "
                        "the rectified stereo pair (R, P)", True, True, "folder"),
    "json": ExportFormat("planecal's compact intrinsics JSON of one camera, or the whole rig result", True, True),
}
